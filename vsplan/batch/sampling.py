"""Scenario generation for batch runs: a pure function of (config, run index).

Run i draws parameter j (config.PARAMETERS[j]) from
`numpy.random.default_rng(SeedSequence(config.seed, spawn_key=(i, j)))` and its noise seed from
the stream (i, NOISE_SEED_STREAM). So a run does not depend on the order in which runs are
scheduled, on which runs were done before, on the number of runs N, or on the other parameters.
`levels` parameters are not random: run i takes cell i mod (product of the level counts) of their
full factorial, the first parameter varying slowest, so every cell gets N / cells runs.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.common.eigen_geometry import AngleAxis
from pydrake.math import RigidTransform, RotationMatrix

from vsplan.batch.config import PARAMETERS, BatchConfig
from vsplan.examples import K_HAT_PAPER, K_PAPER

#: Stream of the scenario's noise seed (camera.seed); after the parameter streams.
NOISE_SEED_STREAM = 1000
#: The calibration error of the paper: eq. 38 minus eq. 37 (pixels).
PAPER_K_ERROR = K_HAT_PAPER - K_PAPER


@dataclass(frozen=True)
class Run:
    """One batch run: its index, what was sampled, and the scenario (format-1 mapping) to run.

    Attributes:
        index: run id, in [0, N).
        parameters: sampled values by parameter name (None: the base's value was kept), plus
            `noise_seed` and the resulting K_hat entries `K_hat_fx`, `K_hat_fy`, `K_hat_cx`,
            `K_hat_cy` (pixels) and `noise_px_used` (the noise half-width of the scenario).
        scenario: the scenario mapping for vsplan.sim.simulation (docs/simulation.md).
    """

    index: int
    parameters: dict
    scenario: dict


def stream(seed: int, index: int, j: int) -> np.random.Generator:
    """The random generator of run `index`, stream `j`."""
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(index, j)))


def level_cell(config: BatchConfig, index: int) -> dict[str, float]:
    """The `levels` values of run `index`: cell index mod cells of the full factorial."""
    levelled = [(k, s["levels"]) for k, s in config.sample.items() if isinstance(s, dict) and "levels" in s]
    out, rest = {}, index
    for key, values in reversed(levelled):  # the last parameter varies fastest
        out[key] = values[rest % len(values)]
        rest //= len(values)
    return out


def sample_value(spec, rng: np.random.Generator, level: float | None) -> float | None:
    """One draw of a distribution spec (see config._distribution)."""
    if spec is None or isinstance(spec, float):
        return spec
    kind, values = next(iter(spec.items()))
    if kind == "levels":
        return level
    if kind == "choice":
        return float(values[rng.integers(len(values))])
    return float(rng.uniform(values[0], values[1]))


def make_run(config: BatchConfig, index: int) -> Run:
    """The scenario of run `index` (pure and deterministic).

    Raises:
        VsplanError: only for a base scenario that cannot be resolved (validated on load).
    """
    from vsplan.sim.scenario import resolve, scenario_from_dict

    scenario = config.merged_base()
    levels = level_cell(config, index)
    rngs = {key: stream(config.seed, index, j) for j, key in enumerate(PARAMETERS)}
    values = {key: sample_value(config.sample[key], rngs[key], levels.get(key)) for key in PARAMETERS}
    noise_seed = int(stream(config.seed, index, NOISE_SEED_STREAM).integers(2**31 - 1))
    base = resolve(scenario_from_dict(scenario, name=scenario.get("name", "scenario")))
    camera = dict(scenario.get("camera") or {})
    camera["seed"] = noise_seed
    if values["noise_px"] is not None:
        camera["noise_px"] = values["noise_px"]
    K_hat = _K_hat(base.K, base.K_hat, values, rngs)
    camera["K_hat"] = K_hat.tolist()
    scenario["camera"] = camera
    scenario["name"] = f"{config.name}-{index:05d}"
    if values["initial_position_m"] or values["initial_rotation_deg"]:
        X = _perturb_pose(base.X_WC_initial, values["initial_position_m"], values["initial_rotation_deg"],
                          rngs["initial_position_m"], rngs["initial_rotation_deg"])
        scenario["cameras"] = {**(scenario.get("cameras") or {}), "initial": look_at_spec(X)}
    if values["points_m"]:
        scenario["target"] = _perturbed_target(scenario, base, values["points_m"], rngs["points_m"])
    if base.obstacles_W and (values["obstacle_position_m"] or values["obstacle_radius_m"] is not None):
        scenario["obstacles"] = _perturbed_obstacles(base.obstacles_W, values["obstacle_position_m"],
                                                     values["obstacle_radius_m"], rngs["obstacle_position_m"])
    parameters = {**values, "noise_seed": noise_seed,
                  "noise_px_used": float(camera.get("noise_px", 0.0)),
                  "K_hat_fx": float(K_hat[0, 0]), "K_hat_fy": float(K_hat[1, 1]),
                  "K_hat_cx": float(K_hat[0, 2]), "K_hat_cy": float(K_hat[1, 2])}
    return Run(index, parameters, scenario)


def _K_hat(K: np.ndarray, K_hat_base: np.ndarray, values: dict, rngs: dict) -> np.ndarray:
    """K_hat = K + c (eq. 38 - eq. 37) for calibration_error c (else the base's K_hat), then
    focal lengths times (1 + U(-e, e)) and principal point + U(-p, p) pixels."""
    c = values["calibration_error"]
    K_hat = K + c * PAPER_K_ERROR if c is not None else K_hat_base.copy()
    e, p = values["focal_error"], values["principal_error_px"]
    if e:
        f = 1.0 + rngs["focal_error"].uniform(-e, e, 2)
        K_hat[0, 0], K_hat[1, 1] = K_hat[0, 0] * f[0], K_hat[1, 1] * f[1]
    if p:
        K_hat[:2, 2] += rngs["principal_error_px"].uniform(-p, p, 2)
    return K_hat


def _perturb_pose(X: RigidTransform, position_m: float, rotation_deg: float,
                  rng_position: np.random.Generator, rng_rotation: np.random.Generator) -> RigidTransform:
    """X moved by U(-d, d) per axis (W) and turned by U(-r, r) degrees about a random axis."""
    t = X.translation() + rng_position.uniform(-position_m, position_m, 3)
    axis = rng_rotation.normal(size=3)
    angle = np.deg2rad(rng_rotation.uniform(-rotation_deg, rotation_deg))
    turn = RotationMatrix(AngleAxis(angle, axis / np.linalg.norm(axis)))
    return RigidTransform(turn.multiply(X.rotation()), t)


def look_at_spec(X_WC: RigidTransform) -> dict:
    """A scenario look-at pose {position, target, up, roll_deg} that reproduces X_WC exactly:
    target one meter along the optical axis, up = the image's up direction (-y), no roll."""
    R, t = X_WC.rotation().matrix(), X_WC.translation()
    return {"position": t.tolist(), "target": (t + R[:, 2]).tolist(), "up": (-R[:, 1]).tolist(),
            "roll_deg": 0.0}


def _perturbed_target(scenario: dict, base, points_m: float, rng: np.random.Generator) -> dict:
    """Explicit object points: the base's points moved by U(-d, d) per axis (W, meters)."""
    points = base.points_W + rng.uniform(-points_m, points_m, base.points_W.shape)
    target = dict(scenario.get("target") or {})
    target.update({"dice": "", "points": points.tolist()})
    if base.scale_points is None:
        target["scale_points"] = []
    else:
        target["scale_points"] = list(base.scale_points)
    return target


def _perturbed_obstacles(obstacles, position_m: float, radius_m: float | None,
                         rng: np.random.Generator) -> list[dict]:
    out = []
    for sphere in obstacles:
        center = np.array(sphere.center) + rng.uniform(-position_m, position_m, 3)
        out.append({"center": center.tolist(), "radius": sphere.radius if radius_m is None else radius_m})
    return out
