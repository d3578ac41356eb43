"""What a run achieved and why it failed: the success criteria of `vsplan simulate`.

A run succeeds when, over the final window (the last `window_s` seconds of the log), the true
camera stays within the tolerances of the true desired pose; no feature was lost; the camera
center and (arm runs) every link stayed out of every obstacle. Every criterion that fails gives
one sentence with the amount, so that the summary and the command line say why.
"""

from __future__ import annotations

import numpy as np

from vsplan.rotations import rotation_angle_deg
from vsplan.systems.free_camera import occluded


def final_window(t: np.ndarray, window_s: float) -> np.ndarray:
    """(N,) bool: the samples with t >= t[-1] - window_s (at least the last one), seconds."""
    t = np.asarray(t, float)
    return t >= t[-1] - max(float(window_s), 0.0)


def pose_errors(X_DC: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(N,) translation errors (units of X_DC) and (N,) rotation errors (degrees) of the camera
    poses X_DC (N, 4, 4) in F_des, w.r.t. the desired camera (the identity)."""
    X_DC = np.asarray(X_DC, float)
    return (np.linalg.norm(X_DC[:, :3, 3], axis=1),
            np.array([rotation_angle_deg(X[:3, :3]) for X in X_DC]))


def occlusion(X_DC: np.ndarray, points_D: np.ndarray, obstacles: np.ndarray) -> dict:
    """Where an obstacle hid the target, from the true geometry of a run (all in F_des).

    Args:
        X_DC: (N, 4, 4) true camera poses.
        points_D: (n, 3) true points.
        obstacles: (m, 4) sphere centers and radii.

    Returns:
        frames_with_occluded_points: the frames in which the sight line from the camera center
        to some point passes through a sphere (free_camera.occluded); occluded_points: the
        indices of the points hidden at least once.
    """
    X_DC = np.asarray(X_DC, float)
    hidden = np.array([occluded(X[:3, 3], points_D, obstacles) for X in X_DC]).reshape(
        len(X_DC), len(points_D))
    return {"frames_with_occluded_points": int(hidden.any(axis=1).sum()),
            "occluded_points": np.flatnonzero(hidden.any(axis=0)).tolist()}


def max_retreat(t_D: np.ndarray) -> float:
    """Largest distance from the goal beyond the initial one: max(0, max_k |t_k| - |t_0|).

    Args:
        t_D: (N, 3) camera centers in F_des (the goal is the origin).
    """
    distance = np.linalg.norm(np.asarray(t_D, float).reshape(-1, 3), axis=1)
    return float(max(0.0, np.max(distance) - distance[0]))


def failure_reasons(summary: dict, tolerances, lost: np.ndarray) -> list[str]:
    """One sentence per failed success criterion (empty: success).

    Args:
        summary: a run summary with window_translation_error_m, window_rotation_error_deg,
            min_obstacle_clearance_m (and its obstacle index min_obstacle_index),
            min_arm_obstacle_clearance_m, frames_with_lost_features.
        tolerances: the scenario's SuccessSpec (translation_m, rotation_deg, window_s).
        lost: (n,) bool, the features lost at least once.
    """
    out = []
    window = f"in the last {tolerances.window_s:g} s"
    if summary["window_translation_error_m"] > tolerances.translation_m:
        out.append(f"translation error up to {1e3 * summary['window_translation_error_m']:.1f} mm "
                   f"{window} (tolerance {1e3 * tolerances.translation_m:g} mm)")
    if summary["window_rotation_error_deg"] > tolerances.rotation_deg:
        out.append(f"rotation error up to {summary['window_rotation_error_deg']:.2f} deg {window} "
                   f"(tolerance {tolerances.rotation_deg:g} deg)")
    if np.any(lost):
        which = ", ".join(str(i) for i in np.flatnonzero(lost))
        out.append(f"feature(s) {which} lost in {summary['frames_with_lost_features']} frames")
    center = summary.get("min_obstacle_clearance_m")
    if center is not None and center < 0:
        out.append(f"the camera center enters obstacle {summary.get('min_obstacle_index')} by "
                   f"{-1e3 * center:.1f} mm")
    arm = summary.get("min_arm_obstacle_clearance_m")
    if arm is not None and arm < 0:
        out.append(f"the arm enters an obstacle by {-1e3 * arm:.1f} mm")
    return out
