"""Pose of both views from the object's model points (the paper's CAD case, §3.3).

The problem's `model_points` give the object points in an object frame O, meters, in the order
of the image points (rows of NaN for points not modeled). Each view's pose X_CO comes from
OpenCV's SQPnP on the modeled points; then both poses, and the points not modeled, are refined
together by least squares on the pixel reprojection error of every point in both views (scipy),
the modeled points held rigid. The estimate is in meters in F_des.
"""

from __future__ import annotations

import cv2
import numpy as np
from scipy.optimize import least_squares

from vsplan.errors import VsplanError
from vsplan.estimation.uncertainty import estimate_uncertainty
from vsplan.estimation.result import POOR_FIT, POOR_FIT_PX, Estimate, reprojection_rms
from vsplan.geometry import project
from vsplan.problem import Problem

#: Modeled points needed (SQPnP needs 3; one more rules out the three-point ambiguities).
MIN_MODEL_POINTS = 4


def estimate_with_model(problem: Problem) -> Estimate:
    """Estimate R_ini, t_ini and the points in F_des (meters) from the model and both views.

    Raises:
        VsplanError: fewer than MIN_MODEL_POINTS modeled points, or PnP failed.
    """
    K, model = problem.intrinsics, problem.model_points
    known = ~np.isnan(model).any(axis=1)
    if known.sum() < MIN_MODEL_POINTS:
        raise VsplanError(f"'model_points' gives {int(known.sum())} points; the model-based "
                          f"estimator needs at least {MIN_MODEL_POINTS}")
    views = (problem.points_desired, problem.points_initial)
    poses = [_pnp(model[known], p[known], K, key)
             for p, key in zip(views, ("points_desired", "points_initial"))]
    unknown = _triangulate_unknown(poses, views, K, ~known)
    poses, unknown = _refine(poses, views, K, model, known, unknown)
    (R_d, t_d), (R_i, t_i) = poses
    M = model.copy()
    M[~known] = unknown
    points_D = M @ R_d.T + t_d
    R_ini = R_d @ R_i.T
    t_ini = t_d - R_ini @ t_i
    rms = reprojection_rms(K, R_ini, t_ini, points_D, problem.points_initial, problem.points_desired)
    modeled = f"{int(known.sum())} of {len(M)} points"
    why = (f"model points given ({modeled}): pose of each view by SQPnP, both refined jointly over "
           "the rigid model; meters")
    notes, codes = [], []
    if rms > POOR_FIT_PX:
        codes.append(POOR_FIT)
        notes.append(f"poor fit: the model reprojects at {rms:.1f} px RMS (> {POOR_FIT_PX:g} px): "
                     "the model, the point order or K_hat may be wrong")
    uncertainty = estimate_uncertainty(problem, "model", R_ini, t_ini, points_D)
    return Estimate(R_ini, t_ini, points_D, "model", why, "m", rms, float("nan"), notes, codes,
                    uncertainty=uncertainty)


def _pnp(M: np.ndarray, p: np.ndarray, K: np.ndarray, key: str) -> tuple[np.ndarray, np.ndarray]:
    ok, rvec, tvec = cv2.solvePnP(np.ascontiguousarray(M, float), np.ascontiguousarray(p, float),
                                  K, None, flags=cv2.SOLVEPNP_SQPNP)
    if not ok:
        raise VsplanError(f"PnP failed on '{key}': the model points do not fit that view")
    return cv2.Rodrigues(rvec)[0], tvec.ravel()


def _triangulate_unknown(poses, views, K, unknown: np.ndarray) -> np.ndarray:
    """Points not modeled, in O, triangulated from the two PnP poses."""
    if not unknown.any():
        return np.zeros((0, 3))
    P = [K @ np.hstack([R, t.reshape(3, 1)]) for R, t in poses]
    X = cv2.triangulatePoints(P[0], P[1], views[0][unknown].T.astype(float), views[1][unknown].T.astype(float))
    return (X[:3] / X[3]).T


def _refine(poses, views, K, model, known, unknown):
    """Joint least squares over both poses (rotation vectors, translations) and the points not
    modeled, on the pixel reprojection errors of both views."""
    m = len(unknown)

    def unpack(x):
        out = [(cv2.Rodrigues(x[6 * k:6 * k + 3])[0], x[6 * k + 3:6 * k + 6]) for k in range(2)]
        M = model.copy()
        M[~known] = x[12:].reshape(m, 3)
        return out, M

    def residuals(x):
        pose_list, M = unpack(x)
        return np.concatenate([(project(K, R.T, -R.T @ t, M)[0] - p).ravel()
                               for (R, t), p in zip(pose_list, views)])

    x0 = np.concatenate([np.concatenate([cv2.Rodrigues(R)[0].ravel(), t]) for R, t in poses]
                        + [unknown.ravel()])
    x = least_squares(residuals, x0, method="lm", xtol=1e-12, ftol=1e-12).x
    pose_list, M = unpack(x)
    return pose_list, M[~known]
