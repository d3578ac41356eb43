"""Relative pose and object points from two views and K_hat alone (paper §3.3, model-free).

F_des is the absolute frame: R_des = I, t_des = 0. The estimate gives R_ini (initial camera axes in
F_des), t_ini (its center in F_des) and the object points q_i in F_des, with d p = K R'(q - t)
(eq. 3). Up to scale unless two object points have a known distance (the paper's CAD case);
normalized so that ||t_ini|| = 1 otherwise.

Model choice (`auto`): a rotation alone that transfers every point to within a threshold means
zero parallax, where depth cannot be triangulated. Otherwise every pose hypothesis
(vsplan.estimation.hypotheses: essential matrices, homography decompositions, their partners) is
refined by bundle adjustment and the best kept; the method is labeled "homography" when a
homography transfers the points within the threshold (a planar scene or small parallax), else
"essential". When another distinct pose explains the data within the noise (`noise_px`), the
estimate says so (vsplan.estimation.ambiguity) and the planner does not certify.
"""

from __future__ import annotations

import cv2
import numpy as np
from scipy.spatial.transform import Rotation
from scipy.stats import chi2

from vsplan.errors import VsplanError
from vsplan.estimation.ambiguity import (CONFIDENCE, competing_poses_sentence, confidence_difference,
                                         degrees_of_freedom, difference, effective_variance,
                                         level_in_words, rejection_threshold_px2, rms_px,
                                         uncovered_minimum_sentence)
from vsplan.estimation.hypotheses import Candidate, LostPoint, refined_candidates
from vsplan.estimation.uncertainty import linearize, uncertainty_of
from vsplan.estimation.result import (AMBIGUOUS_POSE, POOR_FIT, POOR_FIT_PX, SCALE_UNUSED,
                                      ZERO_PARALLAX, Estimate, reprojection_rms)
from vsplan.problem import Problem

#: Points a pose with depth needs (pose_needs_five_points); `auto` estimates fewer, down to
#: AUTO_MIN_POINTS, only as a zero-parallax rotation.
POSE_MIN_POINTS = 5
AUTO_MIN_POINTS = 4
#: Points each explicit two-view estimator needs.
MIN_POINTS = {"homography": POSE_MIN_POINTS, "essential": POSE_MIN_POINTS}


def estimate_two_view(problem: Problem) -> Estimate:
    """Estimate R_ini, t_ini and the object points from the problem's two views and K_hat.

    Raises:
        VsplanError: too few points, collinear points, or no pose with every point in front of
            both cameras.
    """
    K = problem.intrinsics
    p_ini, p_des = problem.points_initial, problem.points_desired
    choice = problem.planner.estimator
    n = len(p_ini)
    if n < MIN_POINTS.get(choice, 0):
        raise VsplanError(f"the {choice} estimator: {pose_needs_five_points(n)}")
    if n < AUTO_MIN_POINTS:
        raise VsplanError(f"the {choice} estimator needs at least {AUTO_MIN_POINTS} points (got {n})")
    for key, p in (("points_initial", p_ini), ("points_desired", p_des)):
        _check_not_collinear(p, key)
    m_ini, m_des = normalized_coordinates(K, p_ini), normalized_coordinates(K, p_des)
    H, h_rms = _homography(p_des, p_ini)
    threshold = problem.planner.homography_threshold_px
    R_rot, rot_rms = _pure_rotation(K, m_des, m_ini, p_ini)
    if choice == "auto" and _rotation_suffices(rot_rms, h_rms, n, threshold) \
            and _rotation_within_noise(rot_rms, n, problem.noise_px):
        est = _rotation_estimate(R_rot, m_des, rot_rms, h_rms, threshold)
        if problem.scale is not None:
            est.assumptions.append("'scale' is not used: with zero parallax one known distance "
                                   "cannot fix the depths of the points")
            est.warnings.append(SCALE_UNUSED)
        return est
    if n < POSE_MIN_POINTS:
        raise VsplanError(pose_needs_five_points(n))
    method, why = _method(choice, h_rms, threshold)
    sources = {"homography": ("homography",), "essential": ("essential",)}.get(choice, ("essential", "homography"))
    H_norm = np.linalg.inv(K) @ H @ K if np.isfinite(h_rms) else None
    x_des, x_ini = m_des[:, :2] / m_des[:, 2:3], m_ini[:, :2] / m_ini[:, 2:3]
    lost: list[LostPoint] = []
    found = refined_candidates(x_des, x_ini, K, sources, H_norm, lost, noise_free=problem.noise_px == 0)
    if not found:
        raise VsplanError(no_pose_reason(problem.noise_px, lost, n))
    best = found[0]
    R_ini, t_ini, points, units = _in_problem_units(problem, best)
    rms = reprojection_rms(K, R_ini, t_ini, points, p_ini, p_des)
    ambiguity = pose_ambiguity(problem, found, n)
    notes, codes = ([ambiguity], [AMBIGUOUS_POSE]) if ambiguity else ([], [])
    if rms > POOR_FIT_PX:
        codes.append(POOR_FIT)
        notes.append(f"poor fit: the estimate reprojects the points at {rms:.1f} px RMS "
                     f"(> {POOR_FIT_PX:g} px): the views may not show the same points in the same "
                     "order, the model may not suit the scene, or K_hat may be far off")
    lin = linearize(problem, method, R_ini, t_ini, points)
    return Estimate(R_ini, t_ini, points, method, why, units, rms, h_rms, notes, codes,
                    ambiguity=ambiguity, candidates=len(found),
                    uncertainty=uncertainty_of(problem, lin, t_ini), linearization=lin)


def pose_needs_five_points(n: int) -> str:
    """Why two views of fewer than five points give no pose with depth, in one line."""
    return (f"two views of {n} points do not determine the scene: its {3 * n + 5} unknowns (pose, "
            f"depths, rays) face {4 * n} image coordinates, so the points fit a family of scenes "
            "exactly (and a homography too, so their being coplanar cannot be checked); the "
            f"two-view estimate needs at least {POSE_MIN_POINTS} points, or give the object's "
            "model_points (PnP needs 4)")


def no_pose_reason(noise_px: float, lost: list[LostPoint], n: int) -> str:
    """Why no refined pose keeps every point in front of both cameras, in one line.

    A refinement that sends a point to infinity while it reprojects the points within the noise
    (the 99 % chi-square bound of a noisy fit's cost with n - 5 degrees of freedom, as in
    vsplan.estimation.ambiguity) shows that the views do not pin the depths: the translation
    between them is too small for the noise.
    Otherwise the views do not fit one rigid scene seen through K_hat.

    Args:
        noise_px: the problem's noise, pixels (standard deviation).
        lost: the refinements stopped at a point at infinity (hypotheses.LostPoint).
        n: the number of points.
    """
    bound = noise_px ** 2 * chi2.ppf(CONFIDENCE, degrees_of_freedom(n))
    fits = [stop for stop in lost if stop.cost <= bound]
    if fits:
        stop = min(fits, key=lambda s: s.cost)
        return (f"the two views do not pin the points' depths at this noise: a fit within the noise "
                f"({rms_px(stop.cost, n):.2f} px RMS, noise_px = {noise_px:g}) sends point {stop.point} to "
                "infinity, so the translation between the views is too small for the noise (or the "
                "point lies near the epipole); more parallax, less noise or the object's model "
                "(model_points) would pin them")
    return ("no pose puts every point in front of both cameras: the two views do not fit one rigid "
            "scene seen through K_hat (points in a different order, a moving object, K_hat far off, "
            "or more noise than noise_px)")


def _method(choice: str, h_rms: float, threshold: float) -> tuple[str, str]:
    if choice == "homography" or (choice == "auto" and h_rms < threshold):
        return "homography", (
            f"homography transfers the points to {h_rms:.2f} px RMS (< {threshold:g} px): planar "
            "scene or small parallax" if choice == "auto" else "homography requested")
    return "essential", ("essential matrix requested" if choice == "essential" else
                         f"homography transfer error {h_rms:.2f} px RMS >= {threshold:g} px: general "
                         "3D scene, essential matrix")


def pose_ambiguity(problem: Problem, found: list[Candidate], n: int) -> str | None:
    """Whether the data tell the best refined pose from every other (vsplan.estimation.ambiguity).

    Args:
        problem: the problem (its `noise_px` and `scale`).
        found: refined candidates, best (smallest cost) first.
        n: number of points.

    Returns:
        None when no other distinct pose explains the data within the noise, else a sentence
        saying how the poses differ.
    """
    best = found[0]
    threshold = rejection_threshold_px2(problem.noise_px, best.cost, n)
    region = confidence_difference(best.jacobian, best.t_basis, best.X,
                                   effective_variance(problem.noise_px, best.cost, n),
                                   None if problem.scale is None else tuple(problem.scale["points"]))
    within, best_pose = [c for c in found[1:] if c.cost - best.cost <= threshold], _depth_pose(problem, best)
    diffs = [difference(*best_pose, *_depth_pose(problem, c)) for c in within]
    for other, diff in zip(within, diffs):
        if diff.distinct():
            return competing_poses_sentence(len(within), problem.noise_px, rms_px(other.cost, n),
                                            rms_px(best.cost, n), diff)
    for other, diff in zip(within, diffs):
        if diff.beyond(region):
            return uncovered_minimum_sentence(problem.noise_px, rms_px(other.cost, n), rms_px(best.cost, n),
                                              diff, region)
    if region.distinct():
        return (f"ambiguous pose: the points do not pin the pose within the noise "
                f"({level_in_words(problem.noise_px)}, linearized): poses up to {region.describe()} "
                "explain them")
    return None


def _depth_pose(problem: Problem, c: Candidate):
    """(R_ini, t_ini, depths) of a candidate in problem units (the arguments `difference` takes)."""
    R_ini, t_ini, points, _ = _in_problem_units(problem, c)
    return R_ini, t_ini, points[:, 2]


def _in_problem_units(problem: Problem, c: Candidate):
    """(R_ini, t_ini, points_D, units) of a candidate, scaled by the problem's known distance."""
    R_ini, t_ini = c.R.T, -c.R.T @ c.t
    t_ini, points, units = _apply_scale(problem, t_ini, c.X)
    return R_ini, t_ini, points, units


def normalized_coordinates(K: np.ndarray, p_px: np.ndarray) -> np.ndarray:
    """(n, 3) homogeneous normalized image coordinates K^-1 (u, v, 1)."""
    return np.column_stack([p_px, np.ones(len(p_px))]) @ np.linalg.inv(K).T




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


def _rotation_within_noise(rot_rms: float, n: int, noise_px: float, floor_px: float = 0.05) -> bool:
    """Zero parallax only when the rotation's residual is noise: with noise sigma in both views
    each of its 2n residuals has variance 2 sigma^2, so n rot_rms^2 must stay below
    2 sigma^2 chi^2_0.99(2n - 3) (sigma at least `floor_px`, for round-off on exact data)."""
    sigma2 = max(noise_px, floor_px) ** 2
    return n * rot_rms ** 2 <= 2 * sigma2 * chi2.ppf(CONFIDENCE, 2 * n - 3)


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




def _apply_scale(problem: Problem, t_ini: np.ndarray, points: np.ndarray):
    if problem.scale is None:
        return t_ini, points, "normalized"
    i, j = problem.scale["points"]
    estimated = np.linalg.norm(points[i] - points[j])
    if estimated < 1e-12:
        raise VsplanError(f"'scale.points' {i} and {j} coincide in the reconstruction: cannot fix the scale")
    s = problem.scale["distance"] / estimated
    return s * t_ini, s * points, "m"
