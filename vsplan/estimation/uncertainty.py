"""How far the true geometry can be from the estimate: a linearized 99 % bound (docs/method.md).

The estimate minimizes the pixel reprojection error r(theta; k) of both views over its parameters
theta (the points and the initial pose in F_des; for the model-based estimate the model's pose
and the points not modeled), with the intrinsics k = (fx, fy, cx, cy) of K_hat. Two sources of
error are propagated to first order:

- pixel noise of standard deviation sigma_eff (vsplan.estimation.ambiguity.effective_variance):
  cov(theta) = sigma_eff^2 (J'J)^+ with J = dr/dtheta; each quantity q(theta) gets its own
  CONFIDENCE interval, half-width sqrt(chi2_1(0.99) g' cov g) with g = dq/dtheta;
- a calibration error inside the box |dfx| <= focal_rel fx, |dfy| <= focal_rel fy, |dcx|, |dcy|
  <= principal_px (the problem's `calibration_uncertainty`): the refit moves theta by
  S dk with S = -(J'J)^+ J' dr/dk, so q moves by at most sum_j |g' S_j| |dk_j|.

The two half-widths are added. The quantities: the scene's scale (log of the RMS distance of the
points from the desired camera center; metric problems only, since in the normalized unit
||t_ini|| = 1 a similarity has no scale left), the rotation of the initial view (rotation vector)
and the direction of t_ini. The scale gives `scale_range` = [exp(-w), exp(w)] for s = estimated
length / true length; the planner certifies the metric margins at both ends (vsplan.robust).
`image_px` bounds how far a fitted image point can move (99 % of the noise's 2-D spread plus the
calibration box): the planner widens the image margin by it mid-path.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation
from scipy.stats import chi2

from vsplan.estimation.ambiguity import CONFIDENCE, effective_variance
from vsplan.geometry import project
from vsplan.problem import Problem

#: Relative step of the central differences (parameters and intrinsics).
STEP = 1e-6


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


def estimate_uncertainty(problem: Problem, method: str, R_ini: np.ndarray, t_ini: np.ndarray,
                         points_D: np.ndarray) -> Uncertainty:
    """The uncertainty of an estimate (R_ini, t_ini, points_D in F_des, problem units) of the
    given method, from the problem's views, noise_px and calibration_uncertainty alone (so that
    `vsplan verify` recomputes it from the plan file).

    sigma_eff^2 = max(noise_px^2, C / dof), C the sum of squared pixel residuals and dof its
    degrees of freedom (n - 5 for two views, 4n - 12 - 3m for the model with m points not
    modeled). Without parallax (method "rotation") nothing metric is uncertain.
    """
    n = len(points_D)
    residual = np.concatenate([project(problem.intrinsics, np.eye(3), np.zeros(3), points_D)[0]
                               - problem.points_desired,
                               project(problem.intrinsics, R_ini, t_ini, points_D)[0] - problem.points_initial])
    cost = float(np.sum(residual ** 2))
    if method == "rotation":
        return Uncertainty(sigma_px=float(problem.noise_px), calibration=problem.calibration_uncertainty)
    if method == "model":
        known = ~np.isnan(problem.model_points).any(axis=1)
        dof = max(4 * n - 12 - 3 * int((~known).sum()), 1)
        sigma2 = max(problem.noise_px ** 2, cost / dof, 1e-12)
        return model_uncertainty(problem, R_ini, t_ini, points_D, known, sigma2)
    sigma2 = effective_variance(problem.noise_px, cost, n)
    return two_view_uncertainty(problem, R_ini, t_ini, points_D, sigma2, problem.scale is not None)


def two_view_uncertainty(problem: Problem, R_ini: np.ndarray, t_ini: np.ndarray,
                         points_D: np.ndarray, sigma2: float, metric: bool) -> Uncertainty:
    """The uncertainty of a two-view estimate (points and initial pose free, one scale gauge).

    Args:
        problem: the problem (views, K_hat, calibration_uncertainty, scale).
        R_ini, t_ini, points_D: the estimate in F_des, problem units.
        sigma2: sigma_eff^2, px^2.
        metric: whether the units are meters (the scale pair fixes the scale).
    """
    n = len(points_D)
    theta0 = np.concatenate([points_D.ravel(), np.zeros(3), t_ini])

    def geometry(theta):
        R = _rotated(R_ini, theta[3 * n:3 * n + 3])
        return R, theta[3 * n + 3:], theta[:3 * n].reshape(n, 3)

    def scene_scale(points):
        if problem.scale is None:
            return np.sqrt(np.mean(np.sum(points ** 2, axis=1)))
        i, j = problem.scale["points"]
        return np.sqrt(np.mean(np.sum(points ** 2, axis=1))) / np.linalg.norm(points[i] - points[j])

    return _propagate(problem, geometry, theta0, slice(3 * n, 3 * n + 3), t_ini, sigma2,
                      scene_scale if metric else None)


def model_uncertainty(problem: Problem, R_ini: np.ndarray, t_ini: np.ndarray, points_D: np.ndarray,
                      known: np.ndarray, sigma2: float) -> Uncertainty:
    """The uncertainty of a model-based estimate: the model (rows `known` of points_D) moves as a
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

    return _propagate(problem, geometry, theta0, slice(6 + 3 * m, 9 + 3 * m), t_ini, sigma2, scene_scale)


def _propagate(problem: Problem, geometry: Callable, theta0: np.ndarray, rotation: slice,
               t0: np.ndarray, sigma2: float, scene_scale: Callable | None) -> Uncertainty:
    """Linearized propagation of the noise and the calibration box (module docstring).

    Args:
        geometry: theta -> (R_ini, t_ini, points_D), with R_ini = exp([w]x) R_ini_hat for the
            entries w = theta[rotation] (so that they are the rotation vector of the error).
        theta0: the estimate's parameters.
        t0: the estimate's t_ini.
    """
    K = problem.intrinsics
    k0 = np.array([K[0, 0], K[1, 1], K[0, 2], K[1, 2]])
    focal_rel, principal_px = problem.calibration_uncertainty

    def residuals(theta, k):
        R, t, P = geometry(theta)
        Kk = np.array([[k[0], K[0, 1], k[2]], [0.0, k[1], k[3]], [0.0, 0.0, 1.0]])
        return np.concatenate([(project(Kk, np.eye(3), np.zeros(3), P)[0] - problem.points_desired).ravel(),
                               (project(Kk, R, t, P)[0] - problem.points_initial).ravel()])

    def quantities(theta):
        _, t, P = geometry(theta)
        q = [theta[rotation]]
        if np.linalg.norm(t0) > 0:
            u = t / np.linalg.norm(t)
            q.append(_tangent_basis(t0).T @ u)
        if scene_scale is not None:
            q.append([np.log(scene_scale(P))])
        return np.concatenate(q)

    J = _jacobian(lambda th: residuals(th, k0), theta0)
    Jk = _jacobian(lambda k: residuals(theta0, k), k0)
    G = _jacobian(quantities, theta0)
    N_inv = np.linalg.pinv(J.T @ J, rcond=1e-10, hermitian=True)
    cov = sigma2 * N_inv
    box = np.array([focal_rel * k0[0], focal_rel * k0[1], principal_px, principal_px])
    shift = -(N_inv @ (J.T @ Jk)) * box  # (p, 4): theta's move per calibration corner direction
    z1, z2 = np.sqrt(chi2.ppf(CONFIDENCE, 1)), np.sqrt(chi2.ppf(CONFIDENCE, 2))

    def half_width(rows):
        g = G[rows]
        noise = z1 * np.sqrt(max(np.linalg.eigvalsh(g @ cov @ g.T)[-1], 0.0))
        return noise + np.linalg.norm(g @ shift, axis=0).sum()

    rotation = half_width(slice(0, 3))
    direction = half_width(slice(3, 5)) if np.linalg.norm(t0) > 0 else 0.0
    log_scale = half_width(slice(G.shape[0] - 1, G.shape[0])) if scene_scale is not None else 0.0
    return Uncertainty((float(np.exp(-log_scale)), float(np.exp(log_scale))),
                       float(np.degrees(min(rotation, np.pi))), float(np.degrees(min(direction, np.pi))),
                       _image_bound(J, Jk, cov, N_inv, box, z2), float(np.sqrt(sigma2)),
                       (float(focal_rel), float(principal_px)))


def _image_bound(J, Jk, cov, N_inv, box, z2) -> float:
    """Largest 99 % displacement of a fitted image point: its 2-D noise ellipse's long axis,
    plus the calibration box's move of the refit images ((I - J N^+ J') dr/dk), pixels."""
    points = J.shape[0] // 2
    Jp = J.reshape(points, 2, -1)
    C = np.einsum("aip,pq,ajq->aij", Jp, cov, Jp)
    noise = z2 * np.sqrt(np.maximum(np.linalg.eigvalsh(C)[:, -1], 0.0))
    moved = (Jk - J @ (N_inv @ (J.T @ Jk))) * box  # (2 points, 4)
    calib = np.linalg.norm(np.abs(moved).reshape(points, 2, -1).sum(axis=2), axis=1)
    return float((noise + calib).max())


def _rotated(R: np.ndarray, w: np.ndarray) -> np.ndarray:
    """exp([w]x) R."""
    return Rotation.from_rotvec(np.asarray(w, float)).as_matrix() @ R


def _tangent_basis(t: np.ndarray) -> np.ndarray:
    """(3, 2) orthonormal basis of the plane orthogonal to t."""
    u = t / np.linalg.norm(t)
    return np.linalg.svd(u[None])[2][1:].T


def _jacobian(f: Callable, x0: np.ndarray) -> np.ndarray:
    """Central differences of f at x0, steps STEP * max(1, |x|)."""
    x0 = np.asarray(x0, float)
    f0 = f(x0)
    out = np.empty((f0.size, x0.size))
    for j in range(x0.size):
        h = STEP * max(1.0, abs(x0[j]))
        e = np.zeros_like(x0)
        e[j] = h
        out[:, j] = (f(x0 + e) - f(x0 - e)) / (2 * h)
    return out
