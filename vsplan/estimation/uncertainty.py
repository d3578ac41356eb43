"""How far the true geometry can be from the estimate: a linearized 99 % bound (docs/method.md).

The estimate minimizes the pixel reprojection error r(theta; k) of both views over its parameters
theta (the points and the initial pose in F_des; for the model-based estimate the model's pose
and the points not modeled), with the intrinsics k = (fx, fy, cx, cy) of K_hat. Two sources of
error are propagated to first order:

- pixel noise of standard deviation sigma_eff (`noise_variance`: the misfit that the
  calibration box does not explain, floored at noise_px): cov(theta) = sigma_eff^2 (J'J)^+ with
  J = dr/dtheta; each quantity q(theta) gets its own CONFIDENCE interval, half-width
  sqrt(chi2_1(0.99) g' cov g) with g = dq/dtheta (along the worst direction for a vector);
- a calibration error inside the box |dfx| <= focal_rel fx, |dfy| <= focal_rel fy, |dcx|, |dcy|
  <= principal_px (the problem's `calibration_uncertainty`): the refit moves theta by
  S dk with S = -(J'J)^+ J' dr/dk, so q moves by at most the largest ||g S dk|| over the box,
  attained at a corner (`box_worst_move`; sum_j |g' S_j| |dk_j| for a scalar).

Both Jacobians are analytic (`residual_jacobians`: the pinhole projection's derivatives through
d points_D / d theta), and so are those of the quantities (`quantity_jacobian`). The two
half-widths are added. The quantities: the scene's scale (log of the RMS distance of the
points from the desired camera center; metric problems only, since in the normalized unit
||t_ini|| = 1 a similarity has no scale left), the rotation of the initial view (rotation vector)
and the direction of t_ini. The scale gives `scale_range` = [exp(-w), exp(w)] for s = estimated
length / true length; the planner certifies the metric margins at both ends (vsplan.robust).
`image_px` bounds how far a fitted image point can move (99 % of the noise's 2-D spread plus the
calibration box): the planner widens the image margin by it mid-path.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace

import cv2
import numpy as np
from scipy.optimize import lsq_linear
from scipy.stats import chi2

from vsplan.estimation.ambiguity import (CONFIDENCE, degrees_of_freedom, effective_variance,
                                         model_degrees_of_freedom)
from vsplan.estimation.jacobians import cross_matrices, residual_jacobians
from vsplan.problem import Problem

#: Relative step of the forward differences (`jacobian`).
STEP = 1e-7


@dataclass(frozen=True)
class Uncertainty:
    """The estimate's linearized 99 % uncertainty (module docstring).

    Attributes:
        scale_range: (s_lo, s_hi), s = estimated length / true length; (1, 1) in the normalized
            unit or without parallax.
        rotation_deg: half-width of the initial view's rotation, degrees.
        direction_deg: half-width of the direction of t_ini, degrees (0 without translation).
        image_px: bound on the displacement of a fitted image point, pixels.
        sigma_px: the pixel noise used (sigma_eff).
        calibration: (focal_rel, principal_px) of the calibration box used.
    """

    scale_range: tuple[float, float] = (1.0, 1.0)
    rotation_deg: float = 0.0
    direction_deg: float = 0.0
    image_px: float = 0.0
    sigma_px: float = 0.0
    calibration: tuple[float, float] = (0.0, 0.0)

    def to_dict(self) -> dict:
        """The plan file's `estimation.uncertainty` (docs/formats.md)."""
        return {"scale_range": list(self.scale_range), "rotation_deg": self.rotation_deg,
                "direction_deg": self.direction_deg, "image_px": self.image_px,
                "sigma_px": self.sigma_px, "calibration": list(self.calibration)}


@dataclass(frozen=True)
class Linearization:
    """The estimate's first-order error model, for the quantities derived from it (here and in
    vsplan.path_deviation).

    Attributes:
        geometry: theta -> (R_ini, t_ini, points_D) in F_des.
        theta0: the estimate's parameters.
        k0: (fx, fy, cx, cy) of K_hat.
        cov: (p, p) covariance of theta under the pixel noise, sigma_eff^2 (J'J)^+.
        shift: (p, 4) theta's move for the calibration box's half-width along each axis of k.
        box: (4,) the box's half-widths, pixels.
        scene_scale: points -> the scene's size (None in the normalized unit).
        scale_pair: the points (i, j) whose distance divides the scene's size (the two-view
            estimate's CAD pair), or None (the size alone: the model-based estimate).
        rotation: the entries of theta that are the initial view's rotation-vector error.
        J, Jk: the residuals' Jacobians in theta and in k.
        sigma2: sigma_eff^2, px^2.
        dP: (n, 3, p) d points_D / d theta at theta0 (t_ini is the last three entries).
        testable: whether the residuals keep a degree of freedom (two views: n > 5; the
            model: 4n - 12 - 3m > 0), so that a fit to round-off shows noise-free data.
        unit: theta -> lambda, the factor that brings the geometry of theta into problem units
            (1 at theta0): a two-view estimate fixes its scale only by the CAD pair (metric) or
            by ||t_ini|| = 1 (normalized), so its parameters keep a pure-scale direction that
            lambda takes out; None for the model-based estimate (its model is metric).
    """

    geometry: Callable
    theta0: np.ndarray
    k0: np.ndarray
    cov: np.ndarray
    shift: np.ndarray
    box: np.ndarray
    scene_scale: Callable | None
    rotation: slice
    J: np.ndarray
    Jk: np.ndarray
    sigma2: float
    dP: np.ndarray | None = None
    unit: Callable | None = None
    scale_pair: tuple[int, int] | None = None
    testable: bool = True

    @property
    def exact(self) -> bool:
        """Whether the data carry no error to speak of: noise-free points that the estimate fits
        to round-off (sigma_eff^2 at most EXACT_VARIANCE_PX2) although the fit could show noise
        (`testable`: at least one residual degree of freedom; five points in two views fit
        exactly whatever their noise), and no calibration box. Nothing derived from such a model
        can deviate (the path checks are skipped)."""
        return self.testable and self.sigma2 <= EXACT_VARIANCE_PX2 and not np.any(self.box)


def uncertainty_of(problem: Problem, lin: Linearization | None, t_ini: np.ndarray) -> Uncertainty:
    """The Uncertainty of an error model (`linearize`); nothing metric without one."""
    if lin is None:
        return Uncertainty(sigma_px=float(problem.noise_px), calibration=problem.calibration_uncertainty)
    return summarize(problem, lin, t_ini)


def linearize(problem: Problem, method: str, R_ini: np.ndarray, t_ini: np.ndarray,
              points_D: np.ndarray) -> Linearization | None:
    """The first-order error model of an estimate of the given method (None for "rotation").

    sigma_eff^2 = max(noise_px^2, C / dof) (`noise_variance`), dof the residuals' degrees of
    freedom (n - 5 for two views, 4n - 12 - 3m for the model with m points not modeled). Without
    parallax (method "rotation") nothing metric is uncertain.
    """
    if method == "rotation":
        return None
    n = len(points_D)
    if method == "model":
        known = ~np.isnan(problem.model_points).any(axis=1)
        m = int((~known).sum())
        lin = model_linearization(problem, R_ini, t_ini, points_D, known, model_degrees_of_freedom(n, m))
        return replace(lin, testable=4 * n - 12 - 3 * m > 0)
    lin = two_view_linearization(problem, R_ini, t_ini, points_D, degrees_of_freedom(n), problem.scale is not None)
    return replace(lin, testable=n > 5)


def two_view_linearization(problem: Problem, R_ini: np.ndarray, t_ini: np.ndarray,
                           points_D: np.ndarray, dof: int, metric: bool) -> Linearization:
    """The error model of a two-view estimate (points and initial pose free, one scale gauge).

    Args:
        problem: the problem (views, K_hat, calibration_uncertainty, scale).
        R_ini, t_ini, points_D: the estimate in F_des, problem units.
        dof: the residuals' degrees of freedom.
        metric: whether the units are meters (the scale pair fixes the scale).
    """
    n = len(points_D)
    theta0 = np.concatenate([points_D.ravel(), np.zeros(3), t_ini])

    def geometry(theta):
        R = _rotated(R_ini, theta[3 * n:3 * n + 3])
        return R, theta[3 * n + 3:], theta[:3 * n].reshape(n, 3)

    # scene_scale and unit are called hundreds of times per plan by the finite differences of
    # vsplan.path_deviation: plain sums rather than np.mean and np.linalg.norm.
    def scene_scale(points):
        size = np.sqrt(np.sum(points * points) / len(points))
        if problem.scale is None:
            return size
        i, j = problem.scale["points"]
        delta = points[i] - points[j]
        return size / np.sqrt(delta @ delta)

    def unit(theta):
        if metric:
            i, j = problem.scale["points"]
            P = theta[:3 * n].reshape(n, 3)
            return distance0 / np.sqrt((P[i] - P[j]) @ (P[i] - P[j]))
        t = theta[3 * n + 3:]
        return norm0 / np.sqrt(t @ t)

    norm0 = np.linalg.norm(t_ini)
    distance0 = np.linalg.norm(points_D[problem.scale["points"][0]] - points_D[problem.scale["points"][1]]) \
        if metric else None

    dP = np.zeros((n, 3, theta0.size))  # d points / d theta: the first 3n entries are the points
    dP[np.arange(n)[:, None], np.arange(3)[None], 3 * np.arange(n)[:, None] + np.arange(3)[None]] = 1.0
    lin = _linearization(problem, geometry, theta0, slice(3 * n, 3 * n + 3), dof,
                         scene_scale if metric else None, dP)
    pair = tuple(problem.scale["points"]) if problem.scale is not None else None
    return replace(lin, unit=unit, scale_pair=pair)


def model_linearization(problem: Problem, R_ini: np.ndarray, t_ini: np.ndarray, points_D: np.ndarray,
                        known: np.ndarray, dof: int) -> Linearization:
    """The error model of a model-based estimate: the model (rows `known` of points_D) moves as a
    rigid body in F_des, the points not modeled move freely, and the initial pose is free."""
    m = int((~known).sum())
    center = points_D[known].mean(axis=0)
    theta0 = np.concatenate([np.zeros(6), points_D[~known].ravel(), np.zeros(3), t_ini])

    def geometry(theta):
        P = points_D.copy()
        P[known] = (points_D[known] - center) @ _rotated(np.eye(3), theta[:3]).T + center + theta[3:6]
        P[~known] = theta[6:6 + 3 * m].reshape(m, 3)
        return _rotated(R_ini, theta[6 + 3 * m:9 + 3 * m]), theta[9 + 3 * m:], P

    def scene_scale(points):
        return np.sqrt(np.mean(np.sum(points ** 2, axis=1)))

    dP = np.zeros((len(points_D), 3, theta0.size))  # d points / d theta at theta0
    dP[known, :, 0:3] = -cross_matrices(points_D[known] - center)
    dP[known, :, 3:6] = np.eye(3)
    free = np.flatnonzero(~known)
    dP[free[:, None], np.arange(3)[None], 6 + 3 * np.arange(m)[:, None] + np.arange(3)[None]] = 1.0
    return _linearization(problem, geometry, theta0, slice(6 + 3 * m, 9 + 3 * m), dof, scene_scale, dP)


def _linearization(problem: Problem, geometry: Callable, theta0: np.ndarray, rotation: slice,
                   dof: int, scene_scale: Callable | None, dP: np.ndarray) -> Linearization:
    """J, the noise covariance and the calibration box's shift of theta (module docstring).

    Args:
        geometry: theta -> (R_ini, t_ini, points_D), with R_ini = exp([w]x) R_ini_hat for the
            entries w = theta[rotation] (so that they are the rotation vector of the error) and
            t_ini the last three entries of theta.
        theta0: the estimate's parameters (w = 0).
        dof: the residuals' degrees of freedom (for `noise_variance`).
        dP: (n, 3, p) d points_D / d theta at theta0.
    """
    K = problem.intrinsics
    k0 = np.array([K[0, 0], K[1, 1], K[0, 2], K[1, 2]])
    focal_rel, principal_px = problem.calibration_uncertainty
    J, Jk = residual_jacobians(K, *geometry(theta0), dP, rotation)
    N_inv = normal_inverse(J)
    box = np.array([focal_rel * k0[0], focal_rel * k0[1], principal_px, principal_px])
    shift = -(N_inv @ (J.T @ Jk)) * box
    residual = view_residuals(problem, geometry, theta0, k0)
    sigma2 = noise_variance(problem.noise_px, residual, J, N_inv, Jk * box + J @ shift, dof)
    return Linearization(geometry, theta0, k0, sigma2 * N_inv, shift, box, scene_scale, rotation, J, Jk, sigma2, dP)


def noise_variance(noise_px: float, residual: np.ndarray, J: np.ndarray, N_inv: np.ndarray,
                   moved: np.ndarray, dof: int) -> float:
    """sigma_eff^2 = max(noise_px^2, C / dof'), px^2: C is the part of the squared residual that
    no calibration error inside the box explains (to first order), the smallest
    ||P r + M e||^2 over e in [-1, 1]^4, with P r the residual orthogonal to J's columns and
    M = (I - J N^+ J') dr/dk times the box (`moved`); dof' = dof less the 4 intrinsics when
    the box is not empty. So a misfit that K_hat's declared error accounts for does not inflate
    the noise as well (vsplan.estimation.ambiguity.effective_variance)."""
    left = residual - J @ (N_inv @ (J.T @ residual))
    if not np.any(moved):
        return effective_variance(noise_px, float(left @ left), 1, dof)
    fit = lsq_linear(moved, -left, bounds=(-1.0, 1.0))
    cost = float(np.sum((left + moved @ fit.x) ** 2))
    return effective_variance(noise_px, cost, 1, max(dof - 4, 1))


def view_residuals(problem: Problem, geometry: Callable, theta: np.ndarray, k: np.ndarray) -> np.ndarray:
    """(4n,) pixel residuals of the geometry of theta through intrinsics k in the desired view
    (first 2n) and the initial view (last 2n)."""
    R, t, P = geometry(theta)
    K = intrinsics_of(k, problem.intrinsics[0, 1])
    f_des, f_ini = P @ K.T, ((P - t) @ R) @ K.T  # eq. 3 in both views (R_des = I, t_des = 0)
    return np.concatenate([(f_des[:, :2] / f_des[:, 2:3] - problem.points_desired).ravel(),
                           (f_ini[:, :2] / f_ini[:, 2:3] - problem.points_initial).ravel()])


#: Parameters up to which (J'J)^+ is taken by SVD rather than by the symmetric eigensolver.
SVD_MAX_PARAMETERS = 64


def normal_inverse(J: np.ndarray) -> np.ndarray:
    """(J'J)^+ (relative cutoff 1e-10). Small systems by SVD: with a threaded BLAS on a loaded
    machine the symmetric eigensolver took 2-18 ms on 33 parameters (0.2 ms by SVD); from
    SVD_MAX_PARAMETERS on by it (twice as fast as SVD at 438 parameters, one thread)."""
    N = J.T @ J
    return np.linalg.pinv(N, rcond=1e-10, hermitian=N.shape[0] > SVD_MAX_PARAMETERS)


def intrinsics_of(k: np.ndarray, skew: float = 0.0) -> np.ndarray:
    """K of (fx, fy, cx, cy) and a skew, pixels."""
    return np.array([[k[0], skew, k[2]], [0.0, k[1], k[3]], [0.0, 0.0, 1.0]])


def half_width(g: np.ndarray, lin: Linearization, direct: np.ndarray | None = None) -> np.ndarray | float:
    """99 % half-width of a quantity with Jacobian g (rows) in theta and `direct` in the
    box-scaled k: the noise's largest 1-D interval plus the calibration box's worst move.

    Args:
        g: (..., q, p) Jacobians of q-vector quantities in theta (leading axes broadcast).
        lin: the error model.
        direct: (..., q, 4) the quantities' own Jacobians in the box-scaled k (or None).

    Returns:
        (...) half-widths in the quantities' unit (a float for a single quantity).
    """
    g = np.asarray(g, float)
    out = norm_bound(g @ lin.cov @ np.swapaxes(g, -1, -2), g @ lin.shift + (0.0 if direct is None else direct))
    return float(out) if out.ndim == 0 else out


#: The 99 % two-sided quantile of a standard normal: a quantity's own 1-D interval.
Z99 = float(np.sqrt(chi2.ppf(CONFIDENCE, 1)))
#: sigma_eff^2 of noise-free data fit to round-off (px^2; the estimate's floor is 1e-12).
EXACT_VARIANCE_PX2 = 1e-10


def norm_bound(spread: np.ndarray, moved: np.ndarray) -> np.ndarray:
    """The 99 % half-width of q-vector quantities from their noise covariance `spread`
    (..., q, q) and their move `moved` (..., q, 4) per unit of each box-scaled intrinsic error:
    the noise's 1-D interval along the worst direction plus the box's worst corner."""
    largest = np.linalg.eigvalsh(spread)[..., -1]
    return Z99 * np.sqrt(np.maximum(largest, 0.0)) + box_worst_move(moved)


#: The 16 corners of the box [-1, 1]^4 of the box-scaled intrinsics error, (4, 16).
BOX_CORNERS = np.array(np.meshgrid(*[[-1.0, 1.0]] * 4, indexing="ij")).reshape(4, -1)


def box_worst_move(moved: np.ndarray) -> np.ndarray:
    """Largest norm of M e over the calibration box's e in [-1, 1]^4, for the linear maps M of
    moved (..., q, 4): a convex function of e, so it is attained at one of the 16 corners."""
    return np.linalg.norm(moved @ BOX_CORNERS, axis=-2).max(axis=-1)


def summarize(problem: Problem, lin: Linearization, t0: np.ndarray) -> Uncertainty:
    """The Uncertainty of an error model: scale range, rotation, direction, image bound."""
    G = quantity_jacobian(lin, t0)
    rotation = half_width(G[0:3], lin)
    direction = half_width(G[3:5], lin) if np.linalg.norm(t0) > 0 else 0.0
    log_scale = half_width(G[-1:], lin) if lin.scene_scale is not None else 0.0
    return Uncertainty((float(np.exp(-log_scale)), float(np.exp(log_scale))),
                       float(np.degrees(min(rotation, np.pi))), float(np.degrees(min(direction, np.pi))),
                       _image_bound(lin), float(np.sqrt(lin.sigma2)),
                       tuple(float(v) for v in problem.calibration_uncertainty))


def quantity_jacobian(lin: Linearization, t0: np.ndarray) -> np.ndarray:
    """d q / d theta at theta0 for q = (the initial view's rotation vector, the direction of
    t_ini in the tangent basis of t0 (when t0 != 0), the log of the scene's scale (metric)):
    the rotation rows select w, the direction rows are B'(I - u u') / ||t||, the scale row is
    the gradient of log scene_scale in the points (`log_scale_gradient`) times d points / d theta."""
    p = lin.theta0.size
    rows = [np.eye(p)[lin.rotation]]
    _, t, P = lin.geometry(lin.theta0)
    if np.linalg.norm(t0) > 0:
        u = t / np.linalg.norm(t)
        direction = np.zeros((2, p))
        direction[:, p - 3:] = _tangent_basis(t0).T @ (np.eye(3) - np.outer(u, u)) / np.linalg.norm(t)
        rows.append(direction)
    if lin.scene_scale is not None:
        rows.append(log_scale_gradient(P, lin.scale_pair).reshape(1, -1) @ lin.dP.reshape(P.size, p))
    return np.vstack(rows)


def log_scale_gradient(points: np.ndarray, pair: tuple[int, int] | None) -> np.ndarray:
    """(n, 3) gradient in the points of the log of the scene's size sqrt(mean ||p_k||^2),
    divided by ||p_i - p_j|| for the pair (i, j) when given (the scene_scale of the
    linearizations): p_k / sum ||p_l||^2, less (p_i - p_j) / ||p_i - p_j||^2 at i (plus at j)."""
    gradient = points / np.sum(points ** 2)
    if pair is not None:
        i, j = pair
        delta = points[i] - points[j]
        gradient[i] -= delta / (delta @ delta)
        gradient[j] += delta / (delta @ delta)
    return gradient


def _image_bound(lin: Linearization) -> float:
    """Largest 99 % displacement of a fitted image point: its 2-D noise ellipse's long axis,
    plus the calibration box's move of the refit images ((I - J N^+ J') dr/dk), pixels."""
    points = lin.J.shape[0] // 2
    Jp = lin.J.reshape(points, 2, -1)
    C = np.einsum("aip,ajp->aij", (lin.J @ lin.cov).reshape(points, 2, -1), Jp)  # 2x2 blocks of J cov J'

    half_trace, half_gap = 0.5 * (C[:, 0, 0] + C[:, 1, 1]), 0.5 * (C[:, 0, 0] - C[:, 1, 1])
    largest = half_trace + np.hypot(half_gap, C[:, 0, 1])  # of each symmetric 2x2 block
    noise = np.sqrt(chi2.ppf(CONFIDENCE, 2)) * np.sqrt(np.maximum(largest, 0.0))
    moved = lin.Jk * lin.box + lin.J @ lin.shift  # (2 points, 4)
    calib = np.linalg.norm(np.abs(moved).reshape(points, 2, -1).sum(axis=2), axis=1)
    return float((noise + calib).max())


def _rotated(R: np.ndarray, w: np.ndarray) -> np.ndarray:
    """exp([w]x) R (OpenCV's Rodrigues formula: a few microseconds, where the finite
    differences of vsplan.path_deviation call it hundreds of times per plan)."""
    return cv2.Rodrigues(np.asarray(w, float).reshape(3, 1))[0] @ R


def _tangent_basis(t: np.ndarray) -> np.ndarray:
    """(3, 2) orthonormal basis of the plane orthogonal to t."""
    u = t / np.linalg.norm(t)
    return np.linalg.svd(u[None])[2][1:].T


def jacobian(f: Callable, x0: np.ndarray) -> np.ndarray:
    """Forward differences of f at x0, steps STEP * max(1, |x|) (a relative error of about
    STEP: ample for a 99 % bound, at half the cost of central differences)."""
    x0 = np.asarray(x0, float)
    f0 = f(x0)
    out = np.empty((f0.size, x0.size))
    for j in range(x0.size):
        h = STEP * max(1.0, abs(x0[j]))
        e = np.zeros_like(x0)
        e[j] = h
        out[:, j] = (f(x0 + e) - f0) / h
    return out
