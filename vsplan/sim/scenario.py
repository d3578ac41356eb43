"""Scenario files (format 1): what a closed-loop simulation runs, validated with one-line errors.

A scenario names the target (the paper's dice or explicit points), the true initial and desired
camera poses, obstacles, the true and estimated intrinsics, image noise, planner options, the
robot (arm or free camera), the controller and the duration. All poses and points are in the world
frame W (table top z = 0, z up, meters). The schema is documented in docs/simulation.md; every key
except `format` has a default, and `scene: fig1` (or `fig3`) starts from the known-answer scenes of
vsplan.examples, whose values the other keys override.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from pydrake.math import RigidTransform

from vsplan.errors import VsplanError
from vsplan.examples import (
    DOT_RADIUS_M,
    Die,
    Sphere,
    fig1_scene,
    fig3_scene,
    paper_dice,
)
from vsplan.fileformat import check_format, read_mapping, shipped_files
from vsplan.problem import planner_options
from vsplan.scene_problem import VIEWING_SETTINGS
from vsplan.sim.arm import ArmConfig
from vsplan.sim.specs import (  # noqa: F401 (the specs are importable from here too)
    FORMAT,
    CameraSpec,
    CamerasSpec,
    ControllerSpec,
    ObstacleSpec,
    PoseSpec,
    RobotSpec,
    Scenario,
    SuccessSpec,
    TargetSpec,
    checked_array,
    typed_spec,
)
from vsplan.sim.station import Disc, StationConfig, backing_radii

SCENES = {"fig1": fig1_scene, "fig3": fig3_scene}
REFERENCES = ("plan", "straight_line", "goal")
MODES = ("arm", "free")


def scenario_from_dict(data: Any, name: str = "scenario") -> Scenario:
    """Validates a scenario dictionary (as read from YAML).

    Raises:
        VsplanError: with a one-line message naming the offending key.
    """
    if not isinstance(data, dict):
        raise VsplanError("a scenario must be a mapping of keys (format, target, cameras, ...)")
    check_format(data, FORMAT, "scenario")
    scenario = typed_spec(Scenario, {"name": name, **data}, "")
    planner_options(scenario.planner)  # planner keys checked now, not after teaching
    resolve(scenario)  # checks shapes and values now, before anything is simulated
    return scenario


def load_scenario(path: str | Path) -> Scenario:
    """Reads and validates a scenario YAML file; a bare name loads a shipped scenario.

    Raises:
        VsplanError: one line naming the file and the offending key.
    """
    path = Path(path)
    shipped = shipped_scenarios()
    if not path.exists() and path.suffix == "":
        if path.name not in shipped:
            raise VsplanError(f"no scenario file or shipped scenario named '{path}' "
                              f"(shipped: {', '.join(shipped)})")
        path = Path(shipped[path.name])
    data = read_mapping(path, "scenario")
    try:
        return scenario_from_dict(data, name=path.stem)
    except VsplanError as error:
        raise VsplanError(f"{path}: {error}") from None


def shipped_scenarios() -> dict[str, str]:
    """Name -> path of the scenario files shipped in vsplan/data/scenarios."""
    return shipped_files("data/scenarios")


@dataclass
class ResolvedScenario:
    """A scenario turned into arrays and poses (all in W unless said otherwise).

    Attributes:
        spec: the validated Scenario.
        points_W: (n, 3) true object points, meters.
        dice: dice to draw (arm mode).
        discs_W: (n_discs, 3) explicit points drawn as discs, with `disc_normal` and radius.
        X_WC_initial, X_WC_desired: true camera poses.
        obstacles_W: sphere obstacles.
        K, K_hat: (3, 3) true and estimated intrinsics.
        image_size: (width, height).
        scale_points: (i, j) or None.
        planner: planner options for the problem file.
    """

    spec: Scenario
    points_W: np.ndarray
    dice: list[Die]
    discs_W: np.ndarray
    X_WC_initial: RigidTransform
    X_WC_desired: RigidTransform
    obstacles_W: list[Sphere]
    K: np.ndarray
    K_hat: np.ndarray
    image_size: tuple[int, int]
    scale_points: tuple[int, int] | None
    planner: dict


def _intrinsics(value: Any, path: str) -> np.ndarray:
    K = checked_array(value, (3, 3), path)
    if K[0, 0] <= 0 or K[1, 1] <= 0 or np.any(K[2] != [0.0, 0.0, 1.0]) or K[1, 0] != 0:
        raise VsplanError(f"'{path}' must be upper triangular with positive focal lengths and last row 0 0 1")
    return K


def resolve(scenario: Scenario) -> ResolvedScenario:
    """Turns a validated scenario into arrays and poses, applying `scene` defaults.

    Raises:
        VsplanError: for wrong shapes or values (one line, naming the key).
    """
    s = scenario
    if s.scene and s.scene not in SCENES:
        raise VsplanError(f"unknown scene '{s.scene}' in 'scene' (expected one of {', '.join(SCENES)})")
    base = SCENES[s.scene]() if s.scene else None
    dice, discs, points = _target(s, base)
    X_ini = (s.cameras.initial.X_WC("cameras.initial") if s.cameras.initial
             else (base.X_WC_initial if base else None))
    X_des = (s.cameras.desired.X_WC("cameras.desired") if s.cameras.desired
             else (base.X_WC_desired if base else None))
    if X_ini is None or X_des is None:
        raise VsplanError("'cameras.initial' and 'cameras.desired' are required without 'scene'")
    if s.obstacles is None:
        obstacles = list(base.obstacles_W) if base else []
    else:
        obstacles = [_obstacle(o, i) for i, o in enumerate(s.obstacles)]
    K = _intrinsics(s.camera.K, "camera.K")
    K_hat = _intrinsics(s.camera.K_hat, "camera.K_hat") if s.camera.K_hat is not None else K.copy()
    size = checked_array(s.camera.image_size, (2,), "camera.image_size")
    if np.any(size < 16) or np.any(size != np.round(size)):
        raise VsplanError("'camera.image_size' must be two integers (width, height) of at least 16")
    _check_values(s)
    scale = _scale(s.target.scale_points if s.target else [0, 1], len(points))
    planner = {**(base.planner if base else {}), **s.planner}
    return ResolvedScenario(s, points, dice, discs, X_ini, X_des, obstacles, K, K_hat,
                            (int(size[0]), int(size[1])), scale, planner)


def _target(s: Scenario, base) -> tuple[list[Die], np.ndarray, np.ndarray]:
    if s.target is None:
        if base is None:
            raise VsplanError("'target' is required without 'scene'")
        return paper_dice(), np.zeros((0, 3)), np.array(base.points_W, float)
    t = s.target
    if t.dice not in ("", "paper"):
        raise VsplanError(f"unknown dice set '{t.dice}' in 'target.dice' (expected 'paper')")
    dice = paper_dice() if t.dice == "paper" else []
    discs = checked_array(t.points, (-1, 3), "target.points") if t.points else np.zeros((0, 3))
    checked_array(t.normal, (3,), "target.normal")
    if t.disc_radius <= 0:
        raise VsplanError("'target.disc_radius' must be positive")
    if s.robot.mode == "arm":  # only rendered markers can overlap
        try:
            backing_radii(discs, t.disc_radius)
        except VsplanError as error:
            raise VsplanError(f"'target.points': {error}") from None
    points = np.vstack([d.dot_centers_W() for d in dice] + [discs])
    if len(points) < 4:
        raise VsplanError(f"the target needs at least 4 points (got {len(points)})")
    return dice, discs, points


def _obstacle(o: ObstacleSpec, i: int) -> Sphere:
    center = checked_array(o.center, (3,), f"obstacles[{i}].center")
    if o.radius <= 0:
        raise VsplanError(f"'obstacles[{i}].radius' must be positive")
    return Sphere(tuple(center), float(o.radius))


def _scale(indices: list[int], n: int) -> tuple[int, int] | None:
    if not indices:
        return None
    in_range = all(isinstance(i, int) and not isinstance(i, bool) and 0 <= i < n for i in indices)
    if len(indices) != 2 or not in_range or indices[0] == indices[1]:
        raise VsplanError(f"'target.scale_points' must be two distinct point indices in [0, {n})")
    return int(indices[0]), int(indices[1])


def _check_values(s: Scenario) -> None:
    checks = [
        (s.robot.mode in MODES, f"unknown mode '{s.robot.mode}' in 'robot.mode' (expected arm or free)"),
        (s.controller.reference in REFERENCES, f"unknown reference '{s.controller.reference}' in "
                                               f"'controller.reference' (expected {', '.join(REFERENCES)})"),
        (s.controller.interaction in ("", "reference", "current", "mean"),
         f"unknown interaction '{s.controller.interaction}' in 'controller.interaction'"),
        (s.target is None or s.target.viewing_angle in VIEWING_SETTINGS,
         (f"unknown viewing_angle '{s.target and s.target.viewing_angle}' in 'target.viewing_angle' "
          f"(expected {', '.join(VIEWING_SETTINGS)})")),
        (s.duration_s > 0, "'duration_s' must be positive"),
        (s.camera.frame_rate_hz > 0, "'camera.frame_rate_hz' must be positive"),
        (s.camera.noise_px >= 0, "'camera.noise_px' must be non-negative"),
        (s.camera.measurement_noise_px >= 0, "'camera.measurement_noise_px' must be non-negative"),
        (s.controller.gain > 0, "'controller.gain' must be positive"),
        (s.controller.max_linear_speed > 0, "'controller.max_linear_speed' must be positive"),
        (s.controller.max_angular_speed > 0, "'controller.max_angular_speed' must be positive"),
        (s.controller.tracking_time_s >= 0, "'controller.tracking_time_s' must be non-negative"),
        (s.robot.time_step > 0, "'robot.time_step' must be positive"),
        (s.robot.diff_ik_period_s > 0, "'robot.diff_ik_period_s' must be positive"),
        (len(s.robot.q_seed) in (0, 6), "'robot.q_seed' must be 6 joint angles or empty"),
    ]
    checked_array(s.robot.base_position, (3,), "robot.base_position")
    for ok, message in checks:
        if not ok:
            raise VsplanError(message)


def make_station_config(r: ResolvedScenario) -> StationConfig:
    """The StationConfig (arm, dice, discs, obstacles, true K) of a resolved scenario."""
    robot = r.spec.robot
    arm = ArmConfig(list(robot.base_position), robot.base_yaw_deg, robot.time_step, robot.kp,
                    robot.kd, list(robot.q_seed) or None)
    target = r.spec.target
    normal = tuple(target.normal) if target else (0.0, 0.0, 1.0)
    radius = target.disc_radius if target else DOT_RADIUS_M
    discs = [Disc(tuple(c), normal, radius) for c in r.discs_W]
    return StationConfig(K=r.K, image_size=r.image_size, arm=arm, dice=r.dice, discs=discs,
                         obstacles_W=r.obstacles_W)
