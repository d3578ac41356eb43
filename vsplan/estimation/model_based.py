"""Pose of both views from the object's model points (the paper's CAD case, §3.3).

The problem's `model_points` give the object points in an object frame O, meters, in the order
of the image points (rows of NaN for points not modeled). Each view's pose X_CO comes from PnP
on the modeled points: every solution of OpenCV's SQPnP and EPnP (SQPnP alone missed the exact
pose of four noise-free points on 1 of 100 random scenes, 3 of 100 at 0.5 px, keeping fits
of 2-9 px) and, when the model is planar or nearly
planar (PLANARITY), both poses of IPPE on the model flattened onto its best plane — a plane
seen at a distance has two poses that fit it about equally well (the flip of its tilt), and
either may be the right one — those whose refinement on their own view (MINPACK's
Levenberg-Marquardt) reaches a minimum another reached dropped. Every pair of the remaining
view poses (desired, initial) is refined jointly by least squares on the pixel reprojection
error of every point in both views (scipy), the modeled points held rigid, the points not
modeled free; pairs that put a point behind a camera
are dropped unless no pair is left. The lowest cost wins, and the chi-square test of
vsplan.estimation.ambiguity (the same as the two-view estimate's, with 4n - 12 - 3m degrees of
freedom for m points not modeled) says whether another refined pair that differs from it
explains the data within the noise (`ambiguity`, warning `ambiguous_pose`). Unlike the two-view
estimate, no rival inside the planning tolerances and no width of the confidence region makes
it ambiguous: that region is the error model the robust certificate carries (about 10 deg of
rotation on the Fig. 2 dice at 1 px with K_hat's box, where every plan succeeds). The estimate is
in meters in F_des.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from scipy.optimize import least_squares, leastsq

from vsplan.errors import VsplanError
from vsplan.estimation.ambiguity import (competing_poses_sentence, difference, model_degrees_of_freedom,
                                         rejection_threshold_px2, rms_px)
from vsplan.estimation.result import AMBIGUOUS_POSE, POOR_FIT, POOR_FIT_PX, Estimate, reprojection_rms
from vsplan.estimation.uncertainty import linearize, uncertainty_of
from vsplan.geometry import project
from vsplan.problem import Problem

#: Modeled points needed (SQPnP needs 3; one more rules out the three-point ambiguities).
MIN_MODEL_POINTS = 4
#: A model is (nearly) planar, and IPPE's two poses are starts too, when the smallest spread of
#: its modeled points (singular value of the centered points) is at most this fraction of the
#: largest.
PLANARITY = 0.1
#: View poses closer than this (rotation, degrees; translation, relative) are the same minimum.
SAME_POSE_DEG = 0.01
SAME_POSE_TRANSLATION = 1e-4


@dataclass(frozen=True)
class ModelCandidate:
    """A refined pair of view poses: R_ini, t_ini (initial camera in F_des), the points in
    F_des (meters) and the cost (sum of squared pixel residuals of both views, px^2)."""

    R_ini: np.ndarray
    t_ini: np.ndarray
    points_D: np.ndarray
    cost: float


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
    starts = [pnp_poses(model[known], p[known], K, key)
              for p, key in zip(views, ("points_desired", "points_initial"))]
    found = sorted((_refined_pair([pose_d, pose_i], views, K, model, known)
                    for pose_d in starts[0] for pose_i in starts[1]), key=lambda c: c.cost)
    in_front = [c for c in found if _in_front(c)]
    found = in_front or found
    best = found[0]
    rms = reprojection_rms(K, best.R_ini, best.t_ini, best.points_D, problem.points_initial,
                           problem.points_desired)
    modeled = f"{int(known.sum())} of {len(model)} points"
    planar = " (planar model: both IPPE poses of each view tried)" if is_planar(model[known]) else ""
    why = (f"model points given ({modeled}): pose of each view by PnP{planar}, every pair refined "
           "jointly over the rigid model, the best kept; meters")
    ambiguity = model_ambiguity(problem, found, int((~known).sum()))
    notes, codes = ([ambiguity], [AMBIGUOUS_POSE]) if ambiguity else ([], [])
    if rms > POOR_FIT_PX:
        codes.append(POOR_FIT)
        notes.append(f"poor fit: the model reprojects at {rms:.1f} px RMS (> {POOR_FIT_PX:g} px): "
                     "the model, the point order or K_hat may be wrong")
    R_ini, t_ini, points_D = best.R_ini, best.t_ini, best.points_D
    lin = linearize(problem, "model", R_ini, t_ini, points_D)
    return Estimate(R_ini, t_ini, points_D, "model", why, "m", rms, float("nan"), notes, codes,
                    ambiguity=ambiguity, candidates=len(found),
                    uncertainty=uncertainty_of(problem, lin, t_ini), linearization=lin)


def model_ambiguity(problem: Problem, found: list[ModelCandidate], unknown: int) -> str | None:
    """Whether another refined pair of view poses explains the data within the noise and differs
    from the best (vsplan.estimation.ambiguity; found sorted by cost, best first).

    Returns:
        None, or the sentence saying how the nearest such pose differs.
    """
    n = len(problem.points_initial)
    best = found[0]
    threshold = rejection_threshold_px2(problem.noise_px, best.cost, n, model_degrees_of_freedom(n, unknown))
    within = [c for c in found[1:] if c.cost - best.cost <= threshold]
    for other in within:
        diff = difference(best.R_ini, best.t_ini, best.points_D[:, 2], other.R_ini, other.t_ini,
                          other.points_D[:, 2])
        if diff.distinct():
            return competing_poses_sentence(len(within), problem.noise_px, rms_px(other.cost, n),
                                            rms_px(best.cost, n), diff)
    return None


def is_planar(M: np.ndarray) -> bool:
    """Whether model points (m, 3) are planar or nearly so (PLANARITY)."""
    spread = np.linalg.svd(M - M.mean(axis=0), compute_uv=False)
    return bool(spread[-1] <= PLANARITY * spread[0])


def pnp_poses(M: np.ndarray, p: np.ndarray, K: np.ndarray, key: str) -> list[tuple[np.ndarray, np.ndarray]]:
    """PnP poses (R_CO, t_CO) of one view that lead to distinct minima: every SQPnP and EPnP solution and,
    for a (nearly) planar model, both IPPE poses of the model flattened onto its best plane; a
    pose whose refinement on the view's pixel reprojection error (refine_view, the model
    itself) reaches a minimum an earlier pose reached is dropped.

    Raises:
        VsplanError: no PnP solution.
    """
    M, p = np.ascontiguousarray(M, float), np.ascontiguousarray(p, float)
    found = _solutions(M, p, K, cv2.SOLVEPNP_SQPNP) + _solutions(M, p, K, cv2.SOLVEPNP_EPNP)
    if is_planar(M):
        center = M.mean(axis=0)
        normal = np.linalg.svd(M - center)[2][-1]
        flat = M - np.outer((M - center) @ normal, normal)
        found += _solutions(flat, p, K, cv2.SOLVEPNP_IPPE)
    starts, minima = [], []
    for R, t in found:
        refined = refine_view(M, p, K, R, t)
        if not any(_same_pose(*refined, R2, t2) for R2, t2 in minima):
            starts.append((R, t))
            minima.append(refined)
    if not starts:
        raise VsplanError(f"PnP failed on '{key}': the model points do not fit that view")
    return starts


def refine_view(M: np.ndarray, p: np.ndarray, K: np.ndarray, R: np.ndarray, t: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray]:
    """(R_CO, t_CO) minimizing one view's pixel reprojection error of the model points M from
    (R, t): MINPACK's Levenberg-Marquardt (scipy leastsq) on the rotation vector and translation,
    with OpenCV's projection Jacobian."""
    def residuals(x):
        return (cv2.projectPoints(M, x[:3], x[3:], K, None)[0].reshape(-1, 2) - p).ravel()

    def jacobian(x):
        return cv2.projectPoints(M, x[:3], x[3:], K, None)[1][:, :6]

    x0 = np.concatenate([cv2.Rodrigues(R)[0].ravel(), t])
    x = leastsq(residuals, x0, Dfun=jacobian, ftol=1e-12, xtol=1e-12, gtol=1e-12, maxfev=200)[0]
    return cv2.Rodrigues(x[:3])[0], x[3:]


def _solutions(M, p, K, flag):
    try:
        count, rvecs, tvecs, _ = cv2.solvePnPGeneric(M, p, K, None, flags=flag)
    except cv2.error:
        return []
    return [(cv2.Rodrigues(rvecs[k])[0], tvecs[k].ravel()) for k in range(count)
            if np.all(np.isfinite(rvecs[k])) and np.all(np.isfinite(tvecs[k]))]


def _same_pose(R1, t1, R2, t2) -> bool:
    cos = (np.trace(R1.T @ R2) - 1) / 2
    return bool(cos > np.cos(np.radians(SAME_POSE_DEG))
                and np.linalg.norm(t1 - t2) <= SAME_POSE_TRANSLATION * max(np.linalg.norm(t1), 1e-12))


def _refined_pair(poses, views, K, model, known) -> ModelCandidate:
    """The pair of view poses refined jointly, as the relative pose and points in F_des."""
    unknown = _triangulate_unknown(poses, views, K, ~known)
    poses, unknown, cost = _refine(poses, views, K, model, known, unknown)
    (R_d, t_d), (R_i, t_i) = poses
    M = model.copy()
    M[~known] = unknown
    R_ini = R_d @ R_i.T
    return ModelCandidate(R_ini, t_d - R_ini @ t_i, M @ R_d.T + t_d, cost)


def _in_front(c: ModelCandidate) -> bool:
    """Whether every point is in front of both cameras."""
    return bool(np.all(c.points_D[:, 2] > 0) and np.all((c.points_D - c.t_ini) @ c.R_ini[:, 2] > 0))


def _triangulate_unknown(poses, views, K, unknown: np.ndarray) -> np.ndarray:
    """Points not modeled, in O, triangulated from the two PnP poses."""
    if not unknown.any():
        return np.zeros((0, 3))
    P = [K @ np.hstack([R, t.reshape(3, 1)]) for R, t in poses]
    X = cv2.triangulatePoints(P[0], P[1], views[0][unknown].T.astype(float), views[1][unknown].T.astype(float))
    return (X[:3] / X[3]).T


def _refine(poses, views, K, model, known, unknown):
    """Joint least squares over both poses (rotation vectors, translations) and the points not
    modeled, on the pixel reprojection errors of both views. Returns (poses, unknown points,
    cost px^2)."""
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
    result = least_squares(residuals, x0, method="lm", xtol=1e-12, ftol=1e-12)
    pose_list, M = unpack(result.x)
    return pose_list, M[~known], float(result.fun @ result.fun)
