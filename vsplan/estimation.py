"""Relative pose and object points from two views and K_hat (paper §3.3).

F_des is the absolute frame: R_des = I, t_des = 0. The estimate gives R_ini (initial camera axes in
F_des), t_ini (its center in F_des) and the object points q_i in F_des, with d p = K R'(q - t)
(eq. 3). Up to scale unless two object points have a known distance (the paper's CAD case);
normalized so that ||t_ini|| = 1 otherwise.

Model choice (`auto`): a homography that transfers every point to within a threshold means a
planar scene or (near) zero parallax; a rotation alone that does so means zero parallax, where
depth cannot be triangulated. Otherwise the essential matrix (OpenCV, five-point RANSAC on
normalized coordinates) with the cheirality test of `recoverPose`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation

from vsplan.errors import VsplanError
from vsplan.geometry import project
from vsplan.problem import Problem

MIN_POINTS = {"homography": 4, "essential": 5}
#: Reprojection error (RMS, pixels) above which the estimate is flagged as a poor fit.
POOR_FIT_PX = 5.0
#: Seed of OpenCV's random sampling (RANSAC, LMedS), set before each call.
RANSAC_SEED = 0
#: Mean squared reprojection error (px^2 per point) below which a fit counts as exact.
EXACT_FIT_PX2 = 1e-8
#: Warning codes of `Estimate.warnings` (each also explained in words in `assumptions`).
AMBIGUOUS_POSE = "ambiguous_pose"
POOR_FIT = "poor_fit"
ZERO_PARALLAX = "zero_parallax"
SCALE_UNUSED = "scale_unused"


@dataclass(frozen=True)
class Estimate:
    """Estimated geometry of the two views, in F_des.

    Attributes:
        R_ini: (3, 3) initial camera axes in F_des.
        t_ini: (3,) initial camera center in F_des (problem units).
        points_D: (n, 3) object points in F_des (problem units).
        method: "essential", "homography" or "rotation" (zero parallax).
        reason: why this method was chosen, one sentence.
        units: "m" when a scale was given and used, else "normalized".
        reprojection_rms_px: RMS reprojection error of the estimate in both views, pixels.
        homography_rms_px: RMS symmetric transfer error of the best homography, pixels.
        assumptions: what had to be assumed and what to beware of, in words (zero parallax:
            unit depths, translation held; an ambiguous pose; a poor fit).
        warnings: codes for the same, for programs: AMBIGUOUS_POSE ("ambiguous_pose"),
            POOR_FIT ("poor_fit"), ZERO_PARALLAX ("zero_parallax"), SCALE_UNUSED
            ("scale_unused").
    """

    R_ini: np.ndarray
    t_ini: np.ndarray
    points_D: np.ndarray
    method: str
    reason: str
    units: str
    reprojection_rms_px: float
    homography_rms_px: float
    assumptions: list[str] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)


def normalized_coordinates(K: np.ndarray, p_px: np.ndarray) -> np.ndarray:
    """(n, 3) homogeneous normalized image coordinates K^-1 (u, v, 1)."""
    return np.column_stack([p_px, np.ones(len(p_px))]) @ np.linalg.inv(K).T


def estimate(problem: Problem) -> Estimate:
    """Estimate R_ini, t_ini and the object points from the problem's two views and K_hat.

    Raises:
        VsplanError: too few points, collinear points, or a degenerate configuration.
    """
    K = problem.intrinsics
    p_ini, p_des = problem.points_initial, problem.points_desired
    choice = problem.planner.estimator
    n = len(p_ini)
    need = MIN_POINTS.get(choice, 4)
    if n < need:
        raise VsplanError(f"the {choice} estimator needs at least {need} points (got {n})")
    for key, p in (("points_initial", p_ini), ("points_desired", p_des)):
        _check_not_collinear(p, key)
    m_ini, m_des = normalized_coordinates(K, p_ini), normalized_coordinates(K, p_des)
    H, h_rms = _homography(p_des, p_ini)
    threshold = problem.planner.homography_threshold_px
    R_rot, rot_rms = _pure_rotation(K, m_des, m_ini, p_ini)
    if choice == "auto" and _rotation_suffices(rot_rms, h_rms, n, threshold):
        est = _rotation_estimate(R_rot, m_des, rot_rms, h_rms, threshold)
        if problem.scale is not None:
            est.assumptions.append("'scale' is not used: with zero parallax one known distance "
                                   "cannot fix the depths of the points")
            est.warnings.append(SCALE_UNUSED)
        return est
    if choice == "homography" or (choice == "auto" and (h_rms < threshold or n < MIN_POINTS["essential"])):
        why = (f"homography transfers the points to {h_rms:.2f} px RMS (< {threshold:g} px): planar "
               "scene or small parallax" if choice == "auto" and h_rms < threshold else
               "homography requested" if choice == "homography" else
               f"only {n} points: homography (the essential matrix needs 5)")
        R, t = _pose_from_homography(K, H, m_des, m_ini)
        notes, codes = [], []
        method = "homography"
    else:
        why = ("essential matrix requested" if choice == "essential" else
               f"homography transfer error {h_rms:.2f} px RMS >= {threshold:g} px: general 3D scene, "
               "essential matrix")
        R, t, ambiguity = _pose_from_essential(m_des, m_ini, K)
        notes, codes = ([ambiguity], [AMBIGUOUS_POSE]) if ambiguity else ([], [])
        method = "essential"
    points = _triangulate(R, t, m_des, m_ini)
    R_ini, t_ini = R.T, -R.T @ t
    t_ini, points, units = _apply_scale(problem, t_ini, points)
    rms = _reprojection_rms(K, R_ini, t_ini, points, p_ini, p_des)
    if rms > POOR_FIT_PX:
        codes.append(POOR_FIT)
        notes.append(f"poor fit: the estimate reprojects the points at {rms:.1f} px RMS "
                        f"(> {POOR_FIT_PX:g} px): the views may not show the same points in the same "
                        "order, the model may not suit the scene, or K_hat may be far off")
    return Estimate(R_ini, t_ini, points, method, why, units, rms, h_rms, notes, codes)


def _check_not_collinear(p: np.ndarray, key: str, tol_px: float = 1.0) -> None:
    centered = p - p.mean(axis=0)
    spread = np.linalg.svd(centered, compute_uv=False)
    if spread[-1] / np.sqrt(len(p)) < tol_px:
        raise VsplanError(f"'{key}' points are (nearly) collinear: no pose can be estimated from them")


def _homography(p_des: np.ndarray, p_ini: np.ndarray) -> tuple[np.ndarray, float]:
    """Least-squares homography p_ini ~ H p_des and its RMS symmetric transfer error, pixels."""
    H, _ = cv2.findHomography(p_des, p_ini, 0)
    if H is None or not np.all(np.isfinite(H)) or abs(np.linalg.det(H)) < 1e-12:
        return np.eye(3), np.inf
    forward = cv2.perspectiveTransform(p_des[None], H)[0] - p_ini
    backward = cv2.perspectiveTransform(p_ini[None], np.linalg.inv(H))[0] - p_des
    rms = np.sqrt(0.5 * (np.mean(np.sum(forward ** 2, 1)) + np.mean(np.sum(backward ** 2, 1))))
    return H, float(rms)


def _pure_rotation(K: np.ndarray, m_des: np.ndarray, m_ini: np.ndarray, p_ini: np.ndarray
                   ) -> tuple[np.ndarray, float]:
    """Best rotation R with m_ini ~ R m_des (Kabsch on unit bearings, scipy) and its RMS error,
    pixels."""
    b_des = m_des / np.linalg.norm(m_des, axis=1, keepdims=True)
    b_ini = m_ini / np.linalg.norm(m_ini, axis=1, keepdims=True)
    R = Rotation.align_vectors(b_ini, b_des)[0].as_matrix()
    mapped = (b_des @ R.T) @ K.T
    if np.any(mapped[:, 2] <= 0):
        return R, np.inf
    err = mapped[:, :2] / mapped[:, 2:3] - p_ini
    return R, float(np.sqrt(np.mean(np.sum(err ** 2, axis=1))))


def _rotation_suffices(rot_rms: float, h_rms: float, n: int, threshold: float,
                       floor_px: float = 0.25) -> bool:
    """Zero parallax when a rotation (3 parameters) explains the points within the threshold and
    about as well as the homography (8 parameters) does: with pixel noise sigma the expected
    squared residuals are sigma^2 (2n - 3) / 2n and sigma^2 (2n - 8) / 2n, so the rotation must
    not exceed the homography by more than twice that ratio (plus a floor for exact data)."""
    if rot_rms >= threshold:
        return False
    ratio = (2 * n - 3) / max(2 * n - 8, 1)
    return rot_rms ** 2 <= 2 * ratio * h_rms ** 2 + floor_px ** 2


def _rotation_estimate(R: np.ndarray, m_des: np.ndarray, rms: float, h_rms: float,
                       threshold: float) -> Estimate:
    """Zero parallax: the camera only rotates; points are placed at unit depth on their rays."""
    assumptions = ["zero parallax: the translation cannot be estimated and is held at t = 0",
                   "depth is not observable: object points are placed at unit depth along their "
                   "desired-view rays (the image trajectory does not depend on it when t = 0)"]
    why = (f"a rotation alone explains the points to {rms:.2f} px RMS (< {threshold:g} px): "
           "zero parallax, pure rotation")
    return Estimate(R.T, np.zeros(3), m_des / m_des[:, 2:3], "rotation", why, "normalized",
                    rms, h_rms, assumptions, [ZERO_PARALLAX])


def _pose_from_essential(m_des: np.ndarray, m_ini: np.ndarray, K: np.ndarray
                         ) -> tuple[np.ndarray, np.ndarray, str | None]:
    """(R, t) with x_ini = R x_des + t, ||t|| = 1: essential-matrix hypotheses refined by
    bundle adjustment.

    Every correspondence is a measured feature, not a putative match, so all points count.
    Hypotheses come from the normalized eight-point algorithm and from five-point RANSAC and
    LMedS (OpenCV); `recoverPose` picks each one's decomposition with positive depths; each is
    refined by minimizing the reprojection error of all points in both views (pixels, with
    K_hat), and the refined pose with the smallest error that keeps every point in front of both
    cameras wins. This matters with few points and a coarse K_hat, where a single linear
    estimate can be far off.

    Returns:
        R, t and the `pose_ambiguity` sentence (or None): with noise and a coarse K_hat, a
        second, different pose can explain the points almost as well; then the data cannot tell
        them apart.
    """
    x_des = np.ascontiguousarray(m_des[:, :2] / m_des[:, 2:3])
    x_ini = np.ascontiguousarray(m_ini[:, :2] / m_ini[:, 2:3])
    candidates = []
    for E in _essential_hypotheses(x_des, x_ini, K):
        _, R, t, _ = cv2.recoverPose(E, x_des, x_ini, np.eye(3))
        if _reprojection_cost(R, t.ravel(), x_des, x_ini, K) < EXACT_FIT_PX2 * len(x_des):
            return R, t.ravel() / np.linalg.norm(t), None  # exact data: nothing can do better
        candidates.append((R, t.ravel()))
    refined = [r for r in (_bundle_adjust(R, t, x_des, x_ini, K) for R, t in candidates) if r is not None]
    if not refined:
        raise VsplanError("degenerate configuration: no essential-matrix pose puts every point in "
                          "front of both cameras (too little parallax or a critical configuration)")
    refined.sort(key=lambda r: r[2])
    R, t, cost = refined[0]
    return R, t, pose_ambiguity(refined, len(x_des))


def pose_ambiguity(poses: list[tuple[np.ndarray, np.ndarray, float]], n: int) -> str | None:
    """Whether the data tell the best pose from the others.

    Args:
        poses: refined (R, t, cost) triples, best (smallest cost) first: x_ini = R x_des + t with
            ||t|| = 1, cost the sum of squared reprojection errors, px^2.
        n: number of points (each seen in both views).

    Returns:
        A sentence when a distinct pose (translation direction more than 5 degrees away) fits
        within 50 % of the best squared reprojection error, else None.
    """
    R, t, cost = poses[0]
    for R2, t2, cost2 in poses[1:]:
        angle = np.degrees(np.arccos(np.clip(t @ t2, -1.0, 1.0)))
        if angle > 5.0 and cost2 <= 1.5 * cost:
            return (f"ambiguous pose: a translation direction {angle:.0f} deg away fits almost as "
                    f"well ({np.sqrt(cost2 / (2 * n)):.2f} vs {np.sqrt(cost / (2 * n)):.2f} px RMS); "
                    "more points, a wider view or a better K_hat would decide")
    return None


def _essential_hypotheses(x_des: np.ndarray, x_ini: np.ndarray, K: np.ndarray):
    """Essential matrices, cheapest first: the normalized eight-point estimate (n >= 8), then
    five-point RANSAC (1 px and 4 px thresholds) and LMedS (OpenCV). A generator, so that exact
    data stop at the first hypothesis that fits."""
    if len(x_des) >= 8:
        F, _ = cv2.findFundamentalMat(x_des, x_ini, cv2.FM_8POINT)
        if F is not None and F.shape == (3, 3) and np.all(np.isfinite(F)):
            U, _, Vt = np.linalg.svd(F)
            yield U @ np.diag([1.0, 1.0, 0.0]) @ Vt
    pixel = 1.0 / np.mean(np.diag(K)[:2])
    for method, threshold in ((cv2.RANSAC, 1.0), (cv2.RANSAC, 4.0), (cv2.LMEDS, 1.0)):
        cv2.setRNGSeed(RANSAC_SEED)  # the same data give the same estimate, in any process
        E, _ = cv2.findEssentialMat(x_des, x_ini, np.eye(3), method=method, prob=0.99,
                                    threshold=threshold * pixel, maxIters=300)
        if E is None:
            continue
        for k in range(0, E.shape[0] - 2, 3):
            if np.all(np.isfinite(E[k:k + 3])):
                yield E[k:k + 3]


def _reprojection_cost(R, t, x_des, x_ini, K) -> float:
    """Sum of squared pixel reprojection errors after linear triangulation (inf if degenerate)."""
    h = np.ones((len(x_des), 1))
    points = _triangulate(R, t, np.hstack([x_des, h]), np.hstack([x_ini, h]), check=False)
    X_ini = points @ R.T + t
    if not np.all(np.isfinite(points)) or np.any(points[:, 2] <= 0) or np.any(X_ini[:, 2] <= 0):
        return np.inf
    f = np.diag(K)[:2]
    e_des = (points[:, :2] / points[:, 2:3] - x_des) * f
    e_ini = (X_ini[:, :2] / X_ini[:, 2:3] - x_ini) * f
    return float(np.sum(e_des ** 2) + np.sum(e_ini ** 2))


def _bundle_adjust(R: np.ndarray, t: np.ndarray, x_des: np.ndarray, x_ini: np.ndarray,
                   K: np.ndarray):
    """Refine (R, t, depths) by least squares on the pixel reprojection error of both views.

    Returns:
        (R, t, cost in px^2) or None when the refined geometry has a point behind a camera.
    """
    depths = _triangulate(R, t, np.column_stack([x_des, np.ones(len(x_des))]),
                          np.column_stack([x_ini, np.ones(len(x_ini))]), check=False)[:, 2]
    if np.any(~np.isfinite(depths)):
        return None
    depths = np.where(depths > 0, depths, np.median(np.abs(depths)) + 1e-3)
    f = np.array([K[0, 0], K[1, 1]])
    h_des = np.column_stack([x_des, np.ones(len(x_des))])

    def unpack(params):
        dR, _ = cv2.Rodrigues(params[:3])
        tt = t + params[3:6]
        return dR @ R, tt / np.linalg.norm(tt), np.exp(np.clip(params[6:], -30.0, 30.0))

    def residuals(params):
        Rk, tk, dk = unpack(params)
        X = h_des * dk[:, None]
        X_ini = X @ Rk.T + tk
        proj_ini = X_ini[:, :2] / X_ini[:, 2:3]
        return np.concatenate([((proj_ini - x_ini) * f).ravel(), ((X[:, :2] / dk[:, None] - x_des) * f).ravel()])

    x0 = np.concatenate([np.zeros(6), np.log(depths)])
    if np.sum(residuals(x0) ** 2) < EXACT_FIT_PX2 * len(x_des):
        params = x0
    else:
        params = least_squares(residuals, x0, method="lm", xtol=1e-10, ftol=1e-10,
                               max_nfev=200 * x0.size).x
    Rk, tk, dk = unpack(params)
    depth_ini = ((h_des * dk[:, None]) @ Rk.T + tk)[:, 2]
    if np.any(depth_ini <= 0) or not np.all(np.isfinite(params)):
        return None
    return Rk, tk, float(np.sum(residuals(params) ** 2))


def _pose_from_homography(K: np.ndarray, H: np.ndarray, m_des: np.ndarray, m_ini: np.ndarray
                          ) -> tuple[np.ndarray, np.ndarray]:
    """(R, t) with x_ini = R x_des + t from the homography, ambiguity resolved by positive depths.

    Of the decompositions whose plane has every point in front of the desired camera and whose
    triangulated points lie in front of both cameras, the one with the smallest reprojection
    error is taken; an exact tie (noise-free planar data) goes to the plane that faces the
    desired camera most directly.
    """
    H_norm = np.linalg.inv(K) @ H @ K
    _, rotations, translations, normals = cv2.decomposeHomographyMat(H_norm, np.eye(3))
    best = None
    for R, t, n in zip(rotations, translations, normals):
        t, n = t.ravel(), n.ravel()
        if np.linalg.norm(t) < 1e-9 or np.any(m_des @ n <= 0):
            continue
        t_unit = t / np.linalg.norm(t)
        points = _triangulate(R, t_unit, m_des, m_ini, check=False)
        depth_ini = (points @ R.T + t_unit)[:, 2]
        if np.any(points[:, 2] <= 0) or np.any(depth_ini <= 0):
            continue
        err = _normalized_reprojection(R, t_unit, points, m_des, m_ini)
        key = (round(err, 9), -abs(n[2]))
        if best is None or key < best[0]:
            best = (key, R, t_unit)
    if best is None:
        raise VsplanError("degenerate configuration: no homography decomposition puts the points "
                          "in front of both cameras")
    return best[1], best[2]


def _triangulate(R: np.ndarray, t: np.ndarray, m_des: np.ndarray, m_ini: np.ndarray,
                 check: bool = True) -> np.ndarray:
    """Linear triangulation (OpenCV) of the object points in F_des, for x_ini = R x_des + t."""
    P_des = np.hstack([np.eye(3), np.zeros((3, 1))])
    P_ini = np.hstack([R, t.reshape(3, 1)])
    X = cv2.triangulatePoints(P_des, P_ini, (m_des[:, :2] / m_des[:, 2:3]).T,
                              (m_ini[:, :2] / m_ini[:, 2:3]).T)
    points = (X[:3] / X[3]).T
    if check:
        depth_ini = (points @ R.T + t)[:, 2]
        bad = np.flatnonzero((points[:, 2] <= 0) | (depth_ini <= 0) | ~np.isfinite(points).all(1))
        if bad.size:
            raise VsplanError(f"degenerate configuration: point {bad[0]} triangulates behind a camera "
                              "(too little parallax?)")
    return points


def _normalized_reprojection(R, t, points, m_des, m_ini) -> float:
    x_des = points[:, :2] / points[:, 2:3]
    X_ini = points @ R.T + t
    x_ini = X_ini[:, :2] / X_ini[:, 2:3]
    return float(np.sum((x_des - m_des[:, :2] / m_des[:, 2:3]) ** 2)
                 + np.sum((x_ini - m_ini[:, :2] / m_ini[:, 2:3]) ** 2))


def _apply_scale(problem: Problem, t_ini: np.ndarray, points: np.ndarray):
    if problem.scale is None:
        return t_ini, points, "normalized"
    i, j = problem.scale["points"]
    estimated = np.linalg.norm(points[i] - points[j])
    if estimated < 1e-12:
        raise VsplanError(f"'scale.points' {i} and {j} coincide in the reconstruction: cannot fix the scale")
    s = problem.scale["distance"] / estimated
    return s * t_ini, s * points, "m"


def _reprojection_rms(K, R_ini, t_ini, points, p_ini, p_des) -> float:
    e_ini = project(K, R_ini, t_ini, points)[0] - p_ini
    e_des = project(K, np.eye(3), np.zeros(3), points)[0] - p_des
    return float(np.sqrt(np.mean(np.concatenate([np.sum(e_ini ** 2, 1), np.sum(e_des ** 2, 1)]))))
