"""How far the real camera can leave the planned path beyond a pure scale error (docs/method.md).

The controller tracks the planned image trajectory p(a) (eq. 28) with its end points moved onto
the images the real camera sees at the start and at the goal. With the true geometry (points P,
intrinsics K) the camera that sees that trajectory at a is the pose minimizing the reprojection
error of P through K onto it. For the estimate itself it is the planned pose (R(a), t(a)); for a
true geometry that is the estimate scaled by 1 / s it is t(a) / s (vsplan.robust). Any other
error of the estimate (the K_hat error inside the declared box, the pixel noise) deforms the
scene, and that camera moves by d(a) from t(a) / s.

To first order, with the error model of vsplan.estimation.uncertainty (theta, its noise
covariance, the calibration box's shift), d(a) is the Gauss-Newton step of the pose from the
planned one toward the true geometry's images, minus the scale's part, differentiated in theta
and k. The true views differ from the estimate's reprojections by J d(theta) + J_k d(k), and so
do the end points of the tracked trajectory, with weights 1 - a and a. For every sampled a and
every point rigidly attached to the camera (its center and the planner's camera points) the 99 %
half-width of d along its worst direction is computed like the estimate's other quantities
(`uncertainty.half_width`); the largest is the path allowance.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from vsplan.constraints import (TrajectoryData, camera_frame_polynomials, image_corrections,
                                image_numerators)
from vsplan.estimation.uncertainty import (Linearization, half_width, intrinsics_of, jacobian,
                                           view_residuals)
from vsplan.geometry import rotation_from_euler_parameters
from vsplan.polynomials import evaluate
from vsplan.problem import Problem

#: Abscissae at which the deviation is evaluated, ends included.
SAMPLES = 17
#: Step of the pose Jacobian's central differences (radians, problem units).
STEP = 1e-6


def path_allowance(problem: Problem, lin: Linearization | None, points_D: np.ndarray,
                   translation: np.ndarray, rotation: np.ndarray) -> float:
    """The 99 % bound on how far the camera center or a camera point of the real run can be from
    its planned position at the true scale, problem units (module docstring); 0 without an
    error model.

    Args:
        problem: the problem (views, K_hat, camera points).
        lin: the estimate's error model (vsplan.estimation.uncertainty.linearize).
        points_D: (n, 3) the estimated points, F_des.
        translation, rotation: the plan's coefficients of t(a) and r(a).
    """
    if lin is None:
        return 0.0
    a = np.linspace(0.0, 1.0, SAMPLES)
    traj = TrajectoryData(np.asarray(translation, float), np.zeros((np.size(translation), 0)),
                          np.asarray(rotation, float))
    images = planned_images(problem, points_D, traj, a)
    R = rotation_from_euler_parameters(evaluate(traj.rotation, a))
    t = evaluate(traj.C0, a)
    offsets = np.vstack([np.zeros(3), np.reshape(problem.planner.camera_points, (-1, 3))])
    steps = _gauss_newton_operators(problem.intrinsics, R, t, points_D, images)
    size0 = lin.scene_scale(points_D) if lin.scene_scale is not None else None
    views0 = view_residuals(problem, lin.geometry, lin.theta0, lin.k0)
    n = len(points_D)

    def deviation(theta, k):
        _, _, P = lin.geometry(theta)
        moved_views = (view_residuals(problem, lin.geometry, theta, k) - views0).reshape(2, n, 2)
        target = images + (1.0 - a)[:, None, None] * moved_views[1] + a[:, None, None] * moved_views[0]
        r = _residuals(intrinsics_of(k, problem.intrinsics[0, 1]), R, t, P, target)  # (S, 2n)
        x = -np.einsum("spr,sr->sp", steps, r)  # (S, 6): rotation vector, center move
        scale = 1.0 if size0 is None else lin.scene_scale(P) / size0  # the true path is t * scale
        lever = np.einsum("sij,mj->smi", R, offsets)  # R(a) o_j, (S, m, 3)
        return ((t * (1.0 - scale))[:, None] + x[:, None, 3:] + np.cross(x[:, None, :3], lever)).ravel()

    shape = (len(a), len(offsets), 3, -1)
    G = jacobian(lambda th: deviation(th, lin.k0), lin.theta0).reshape(shape)
    H = (jacobian(lambda k: deviation(lin.theta0, k), lin.k0) * lin.box).reshape(shape)
    return max(half_width(G[i, j], lin, H[i, j]) for i in range(len(a)) for j in range(len(offsets)))


def planned_images(problem: Problem, points_D: np.ndarray, traj: TrajectoryData, a: np.ndarray) -> np.ndarray:
    """(S, n, 2) planned image points at the abscissae a (eq. 28), pixels."""
    f, _ = camera_frame_polynomials(traj, problem.intrinsics, points_D)
    g = image_numerators(f, image_corrections(f, problem.points_initial, problem.points_desired))
    return evaluate(np.moveaxis(g, 1, 0), a) / evaluate(np.moveaxis(f[:, :, 2], 1, 0), a)[..., None]


def _residuals(K: np.ndarray, R: np.ndarray, t: np.ndarray, P: np.ndarray, images: np.ndarray) -> np.ndarray:
    """(S, 2n) reprojection residuals of P through K from the poses (R[s], t[s]) onto images[s]."""
    f = np.einsum("sji,snj->sni", R, P[None] - t[:, None]) @ K.T
    return (f[..., :2] / f[..., 2:3] - images).reshape(len(t), -1)


def _gauss_newton_operators(K, R, t, P, images) -> np.ndarray:
    """(S, 6, 2n): pseudo-inverses of the residuals' Jacobians in the pose (rotation vector w of
    exp([w]x) R, center move) at the planned poses."""
    columns = []
    for j in range(6):
        e = np.zeros(6)
        e[j] = STEP

        def at(sign):
            dR = Rotation.from_rotvec(sign * e[:3]).as_matrix()
            return _residuals(K, np.einsum("ij,sjk->sik", dR, R), t + sign * e[3:], P, images)

        columns.append((at(1.0) - at(-1.0)) / (2 * STEP))
    return np.linalg.pinv(np.stack(columns, axis=2))
