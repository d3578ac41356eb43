"""From a known scene and two measured views to a problem dictionary: the one builder shared by
the known-answer scenes (vsplan.examples.Scene.to_problem), the simulator
(vsplan.sim.simulation.make_problem) and the batch runner.

The planner sees only F_des, the frame of the desired camera: obstacles are moved there from the
world W, workspace half-spaces are expected there already. Obstacles and workspaces are in
meters, so they need a metric problem: without a CAD scale (two object points of known distance)
the plan is in the normalized unit ||t_ini|| = 1 (docs/formats.md), and writing meters into it
would silently mean something else. The builder refuses that case with a one-line VsplanError.
"""

from __future__ import annotations

from typing import Any, Sequence

import numpy as np
from pydrake.math import RigidTransform

from vsplan.errors import VsplanError

#: Format of the problem files written (docs/formats.md).
PROBLEM_FORMAT = 1
#: A scenario's `target.viewing_angle`: give the planner the points' normals with the model
#: (`auto`), always (`on`: without a model, in F_des from the true geometry) or never (`off`).
VIEWING_SETTINGS = ("auto", "on", "off")


def scale_entry(points_W: np.ndarray, pair: tuple[int, int]) -> dict:
    """The problem file's `scale`: the true distance between two object points (the CAD case)."""
    i, j = pair
    return {"points": [int(i), int(j)], "distance": float(np.linalg.norm(points_W[i] - points_W[j]))}


def add_view_noise(p_initial_px: np.ndarray, p_desired_px: np.ndarray, noise_px: float,
                   seed: int, desired_first: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """Both views plus uniform noise in [-noise_px, noise_px] on every coordinate, pixels.

    Args:
        p_initial_px, p_desired_px: (n, 2) image points, pixels.
        noise_px: half-width of the noise, pixels (0: the points are returned as they are).
        seed: seed of numpy's default generator.
        desired_first: draw the desired view's noise first (the teaching order, paper §1, used
            by the simulator); the known-answer scenes draw the initial view's first.

    Returns:
        (p_initial, p_desired) with noise, pixels.
    """
    if noise_px <= 0:
        return np.asarray(p_initial_px, float), np.asarray(p_desired_px, float)
    rng = np.random.default_rng(seed)
    views = [np.asarray(p_initial_px, float), np.asarray(p_desired_px, float)]
    order = (1, 0) if desired_first else (0, 1)
    for k in order:
        views[k] = views[k] + rng.uniform(-noise_px, noise_px, views[k].shape)
    return views[0], views[1]


def problem_from_views(points_W: np.ndarray, X_WC_desired: RigidTransform,
                       p_initial_px: np.ndarray, p_desired_px: np.ndarray, K_hat: np.ndarray,
                       image_size: Sequence[int], *, obstacles_W: Sequence = (),
                       workspace_D: Sequence[dict] = (),
                       scale_points: tuple[int, int] | None = None,
                       planner: dict | None = None, name: str | None = None,
                       noise_px: float | None = None, model: bool = False,
                       calibration_uncertainty: dict | None = None,
                       normals_W: np.ndarray | None = None, max_view_deg: float | None = None,
                       measurement_noise_px: float = 0.0) -> dict:
    """A problem dictionary (the problem-file schema, docs/formats.md) as the planner receives it.

    Args:
        points_W: (n, 3) true object points in W, meters (only for the scale's distance).
        X_WC_desired: true desired camera pose in W (F_des is its frame).
        p_initial_px, p_desired_px: (n, 2) measured image points of both views, pixels.
        K_hat: (3, 3) intrinsics given to the planner, pixels.
        image_size: (width, height), pixels.
        obstacles_W: spheres (objects with `center` in W and `radius`, meters).
        workspace_D: half-spaces {direction, origin, distance} in F_des, meters (verbatim).
        scale_points: indices (i, j) of two points of known distance (CAD), or None.
        planner: planner options of the problem file.
        name: the problem's name, or None for none.
        noise_px: half-width of the uniform noise added to the views, pixels: the problem's
            `noise_px` is its standard deviation, noise_px / sqrt(3) (None: the file's default).
        model: give the planner the object points as `model_points` (the object frame is W;
            a known object, the paper's CAD model).
        calibration_uncertainty: the problem's `calibration_uncertainty` ({focal_rel,
            principal_px}), or None for none.
        measurement_noise_px: standard deviation of the views' own measurement error (e.g. a
            rendered dot's centroid), pixels: added in quadrature to the added noise's.
        normals_W: (n, 3) unit surface normals of the points in W (NaN rows for none), or None:
            with them the problem gets a `viewing_angle` of `max_view_deg` degrees, its normals
            in the model frame W with `model`, else rotated into F_des (the user tells the
            planner the surfaces as seen from the desired view).
        max_view_deg: the viewing-angle limit, degrees (needed with `normals_W`).

    Returns:
        The problem dictionary (points rounded to 1e-6 px, intrinsics and centers to 1e-9).

    Raises:
        VsplanError: obstacles or a workspace without a scale or a model (meters in a
            normalized problem).
    """
    if scale_points is None and not model and (len(obstacles_W) or len(workspace_D)):
        raise VsplanError("obstacles and workspace are in meters but there is no CAD scale (two "
                          "object points of known distance), so the problem would be in normalized "
                          "units: give the scale points or drop the obstacles and workspace")
    X_DW = X_WC_desired.inverse()
    problem: dict[str, Any] = {"format": PROBLEM_FORMAT}
    if name is not None:
        problem["name"] = name
    problem.update({
        "intrinsics": np.round(np.asarray(K_hat, float), 9).tolist(),
        "image_size": [int(v) for v in image_size],
        "points_initial": np.round(p_initial_px, 6).tolist(),
        "points_desired": np.round(p_desired_px, 6).tolist(),
        "obstacles": [{"center": np.round(X_DW.multiply(np.asarray(s.center, float)), 9).tolist(),
                       "radius": s.radius} for s in obstacles_W],
    })
    if len(workspace_D):
        problem["workspace"] = list(workspace_D)
    if scale_points is not None:
        problem["scale"] = scale_entry(points_W, scale_points)
    if planner:
        problem["planner"] = dict(planner)
    if noise_px is not None or measurement_noise_px > 0:
        added = float(noise_px or 0.0) / 3.0 ** 0.5
        problem["noise_px"] = round(float(np.hypot(added, measurement_noise_px)), 9)
    if model:
        problem["model_points"] = np.round(np.asarray(points_W, float), 9).tolist()
    if calibration_uncertainty:
        problem["calibration_uncertainty"] = dict(calibration_uncertainty)
    if normals_W is not None:
        problem["viewing_angle"] = viewing_angle_entry(normals_W, X_DW, max_view_deg, model)
    return problem


def viewing_angle_entry(normals_W: np.ndarray, X_DW: RigidTransform, max_deg: float, model: bool) -> dict:
    """The problem file's `viewing_angle` (docs/formats.md): normals in the model frame W
    (frame `model`) with a model, else in F_des (frame `desired`), unit to 1e-12."""
    n = np.asarray(normals_W, float)
    if not model:
        n = n @ X_DW.rotation().matrix().T
    n = n / np.linalg.norm(n, axis=1, keepdims=True)
    rows = [None if np.isnan(v).any() else np.round(v, 12).tolist() for v in n]
    return {"max_deg": float(max_deg), "frame": "model" if model else "desired", "normals": rows}


def planner_normals(target: Any, normals_W: np.ndarray) -> np.ndarray | None:
    """The normals a scenario hands the planner, or None, by its `target.viewing_angle`
    (VIEWING_SETTINGS; `target`: the scenario's TargetSpec, or None for the default "auto"):
    without a model the planner cannot know the surfaces unless the scenario says so (`on`)."""
    setting, model = ("auto", False) if target is None else (target.viewing_angle, target.model)
    return normals_W if setting == "on" or (setting == "auto" and model) else None


def target_normals_W(dice: Sequence, discs_W: np.ndarray, disc_normal_W: Sequence[float]) -> np.ndarray:
    """(n, 3) unit surface normals of a target's points in W, in the order of its points (every
    die's dots, the face normal of its shown face; then the explicit discs, all facing
    `disc_normal_W`)."""
    dots = [np.tile(die.pose().rotation().multiply(np.asarray(die.face_normal_D, float)),
                    (len(die.dot_centers_die()), 1)) for die in dice]
    n = np.asarray(disc_normal_W, float)
    discs = np.tile(n / np.linalg.norm(n), (len(discs_W), 1))
    return np.vstack(dots + [discs]).reshape(-1, 3)
