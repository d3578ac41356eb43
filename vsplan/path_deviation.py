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
do the end points of the tracked trajectory, with weights 1 - a and a. For SAMPLES abscissae and
every point rigidly attached to the camera (its center and the planner's camera points) this
keeps d's noise covariance and its move per unit of each box axis (`DeviationBounds`), from
which the 99 % bound of ||d|| (`uncertainty.norm_bound`: the noise along the worst direction plus
the box's worst corner) and of d along a direction (`DeviationBounds.along`) follow; the largest
bound of ||d|| is the path allowance. Beside them it keeps the joint error model of
x_i = [w; d_0; e_i; omega] (the camera's rotation and center, the true point's error, the fitted
model rotation's error), every cross covariance included, since the same parameters drive them
all: a linear function of x_i, or a difference of two abscissae's, gets one exact first-order
bound (`DeviationBounds.linear_bound`). vsplan.path_checks uses them.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.spatial.transform import Rotation

from vsplan.constraints import (TrajectoryData, camera_frame_polynomials, image_corrections,
                                image_numerators)
from vsplan.estimation.uncertainty import (Z99, Linearization, intrinsics_of, jacobian, norm_bound,
                                           view_residuals)
from vsplan.geometry import rotation_from_euler_parameters
from vsplan.polynomials import evaluate
from vsplan.problem import Problem
from vsplan.viewing import model_rotation

#: Abscissae at which the deviation is evaluated, ends included.
SAMPLES = 17
#: Step of the pose Jacobian's central differences (radians, problem units).
STEP = 1e-6


@dataclass(frozen=True)
class DeviationBounds:
    """The first-order error model of d(a) at sampled abscissae, and its 99 % bounds (module
    docstring).

    Attributes:
        a: (S,) the abscissae, ends included, evenly spaced.
        bounds: (S, m) the bound of ||d|| for the camera center (column 0) and each camera
            point, problem units.
        spread: (S, m, 3, 3) d's covariance under the pixel noise, problem units squared.
        moved: (S, m, 3, 4) d's move per unit of each box-scaled intrinsic error.
        target_spread, target_moved: (n, 3, 3) and (n, 3, 4), the same for e_i, how far each
            true target point is from its estimate at the true scale.
        pose_spread, pose_moved: (S, 6, 6) and (S, 6, 4), the same for the camera's pose
            deviation [w; d_0]: w the rotation vector of the real camera's orientation
            exp([w]x) R(a) (radians), d_0 the center's move (problem units), both in F_des.
            Empty (S = 0) where a caller built the bounds without them.
        pose_cross: (S, S, 6, 6) the noise covariance of the pose deviation at sample s with
            that at sample t (pose_spread its diagonal s = t).
        pose_target_cross: (S, n, 6, 3) the noise covariance of the pose deviation at sample s
            with e_i (the same parameters drive both).
        normal_spread, normal_moved: (3, 3) and (3, 4), the same for omega, the rotation vector
            of the error of the estimated model rotation R_DO (`vsplan.viewing.model_rotation`,
            the true R_DO is exp([omega]x) R_DO, F_des); zero without `model`-frame normals.
        pose_normal_cross, target_normal_cross: (S, 6, 3) and (n, 3, 3), the noise covariance
            of omega with the pose deviation and with e_i.
        The joint vector x_i(s) = [w; d_0; e_i; omega] of point i at sample s, with these
        blocks its noise covariance with x_i(t) and its box move, is what the depth and
        viewing-angle path checks bound (`linear_bound`).
    """

    a: np.ndarray
    bounds: np.ndarray
    spread: np.ndarray
    moved: np.ndarray
    target_spread: np.ndarray
    target_moved: np.ndarray
    pose_spread: np.ndarray = field(default_factory=lambda: np.zeros((0, 6, 6)))
    pose_moved: np.ndarray = field(default_factory=lambda: np.zeros((0, 6, 4)))
    pose_cross: np.ndarray = field(default_factory=lambda: np.zeros((0, 0, 6, 6)))
    pose_target_cross: np.ndarray = field(default_factory=lambda: np.zeros((0, 0, 6, 3)))
    normal_spread: np.ndarray = field(default_factory=lambda: np.zeros((3, 3)))
    normal_moved: np.ndarray = field(default_factory=lambda: np.zeros((3, 4)))
    pose_normal_cross: np.ndarray = field(default_factory=lambda: np.zeros((0, 6, 3)))
    target_normal_cross: np.ndarray = field(default_factory=lambda: np.zeros((0, 3, 3)))

    @property
    def allowance(self) -> float:
        """The path allowance: the largest bound, problem units."""
        return float(self.bounds.max()) if self.bounds.size else 0.0

    def neighbors(self, a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The sample indices on either side of each abscissa of a, both the sample itself at a
        sample (so that the ends, where d(1) = 0, get their own bound)."""
        a = np.clip(np.asarray(a, float), 0.0, 1.0)
        last = len(self.a) - 1
        left = np.clip(np.searchsorted(self.a, a, side="right") - 1, 0, last)
        return left, np.clip(np.searchsorted(self.a, a, side="left"), 0, last)

    def envelope(self, a: np.ndarray) -> np.ndarray:
        """(len(a), m) the bound of ||d|| over a's sampling interval: the larger of the bounds
        at the samples on either side (the bound is smooth in a; exact at the samples)."""
        left, right = self.neighbors(a)
        return np.maximum(self.bounds[left], self.bounds[right])

    def along(self, a: np.ndarray, u: np.ndarray, point: int | None = None) -> np.ndarray:
        """(len(a), k) the 99 % bound of -u'd, the largest decrease of u'x for the unit (or
        any) directions u (len(a), k, 3): the noise's 1-D interval plus the box's worst corner
        (sum of |u'M_j|, exact for a linear function), the larger of the two neighboring
        samples'. u's k directions belong to the k = m points, or all to `point` when given."""
        def at(i):
            if point is None:
                return directional_bound(u, self.spread[i], self.moved[i])
            return directional_bound(u, self.spread[i, point], self.moved[i, point], shared=True)
        left, right = self.neighbors(a)
        return np.maximum(at(left), at(right))

    @property
    def largest(self) -> float:
        """The largest 99 % bound of any error it models: ||d_j|| and ||e_i|| (problem units),
        and the rotations w and omega (radians); below path_checks.NEGLIGIBLE nothing deviates."""
        rotations = [norm_bound(self.pose_spread[:, :3, :3], self.pose_moved[:, :3]).ravel(),
                     np.atleast_1d(norm_bound(self.normal_spread, self.normal_moved))]
        return float(max(np.max(part, initial=0.0) for part in
                         [self.bounds.ravel(), self.target_bounds.ravel()] + rotations))

    @property
    def target_bounds(self) -> np.ndarray:
        """(n,) the 99 % bound of ||e_i|| (noise along the worst direction plus the box's worst
        corner), problem units."""
        return norm_bound(self.target_spread, self.target_moved)

    @property
    def has_joint(self) -> bool:
        """Whether the bounds carry the joint error model of x_i (`deviation_bounds` always does;
        bounds built by hand without it get no depth or viewing-angle path checks)."""
        return self.pose_cross.size > 0

    def linear_bound(self, a: np.ndarray, u: np.ndarray, end: int | None = None,
                     v: np.ndarray | None = None) -> np.ndarray:
        """(len(a), n) the 99 % bound of |u'x_i(a)| (u: (len(a), n, 12)), x_i(a) interpolated
        linearly between its two neighboring samples (a combination of the two samples, with
        their cross covariance): the noise's 1-D interval plus the box's worst corner. x_i is
        smooth but not linear in a, so between samples this is approximate: a review measured
        it up to 9 % (1.1 mm of depth, 0.21 deg of viewing angle) below the bound evaluated at
        129 samples on 8 tight scenes; 33 samples and the neighbors' larger bound brought that
        to 1.2 % (docs/method.md).

        With `end` (a sample index) and v (len(a), n, 12), the bound of |u'x_i(a) - v'x_i(end)|
        instead: a combination of three samples of the same parameters, which vanishes at the
        end itself."""
        left, right = self.neighbors(a)
        gap = self.a[right] - self.a[left]
        weight = np.divide(np.clip(a, 0.0, 1.0) - self.a[left], gap, out=np.zeros(len(left)),
                           where=gap > 0)[:, None, None]
        terms = [(left, (1.0 - weight) * u), (right, weight * u)]
        if end is not None:
            terms.append((np.full_like(left, end), -np.asarray(v)))
        return self.combination_bound(terms)

    def combination_bound(self, terms: list[tuple[np.ndarray, np.ndarray]]) -> np.ndarray:
        """(A, n) the 99 % bound of |sum_k c_k'x_i(s_k)| for terms (s_k (A,) sample indices,
        c_k (A, n, 12) coefficients): the noise interval of the sum (every cross covariance,
        `_quadratic`) plus the box's worst corner (the blocks' moves)."""
        spread = sum(self._quadratic(s, c, t, d) for s, c in terms for t, d in terms)
        moved = sum((c[..., None, :6] @ self.pose_moved[s][:, None])[..., 0, :]
                    + (c[..., None, 6:9] @ self.target_moved)[..., 0, :] + c[..., 9:] @ self.normal_moved
                    for s, c in terms)
        return Z99 * np.sqrt(np.maximum(spread, 0.0)) + np.abs(moved).sum(axis=-1)

    def _quadratic(self, s: np.ndarray, u: np.ndarray, t: np.ndarray, v: np.ndarray) -> np.ndarray:
        """(A, n) u'C v, C the noise covariance of x_i(s) with x_i(t) (class docstring), block by
        block: [[pose_cross(s, t), pose_target_cross(s), pose_normal_cross(s)], [pose_target_cross(t)',
        target_spread, target_normal_cross], [pose_normal_cross(t)', target_normal_cross',
        normal_spread]]."""
        up, ue, un = u[..., :6], u[..., 6:9], u[..., 9:]
        vp, ve, vn = v[..., :6], v[..., 6:9], v[..., 9:]
        pt_s, pt_t = self.pose_target_cross[s], self.pose_target_cross[t]  # (A, n, 6, 3)
        pn_s = self.pose_normal_cross[s][:, None]  # (A, 1, 6, 3)
        pn_t = self.pose_normal_cross[t][:, None]
        tn = self.target_normal_cross
        out = (_form(up, self.pose_cross[s, t][:, None], vp) + _form(up, pt_s, ve) + _form(vp, pt_t, ue)
               + _form(ue, self.target_spread, ve))
        if un.any() or vn.any():  # the model rotation's terms (the depth has none)
            out += (_form(up, pn_s, vn) + _form(ue, tn, vn) + _form(vp, pn_t, un) + _form(ve, tn, un)
                    + _form(un, self.normal_spread, vn))
        return out


def _form(u: np.ndarray, M: np.ndarray, v: np.ndarray) -> np.ndarray:
    """u'M v over the last axes, u (..., p), M (..., p, q) broadcast, v (..., q)."""
    return np.sum(u * (M @ v[..., None])[..., 0], axis=-1)


def directional_bound(u: np.ndarray, spread: np.ndarray, moved: np.ndarray, shared: bool = False) -> np.ndarray:
    """The 99 % bound of -u'v for a vector v of covariance `spread` under the noise and move
    `moved` per unit of each box-scaled intrinsic error: the noise's 1-D interval plus the box's
    worst corner (sum_j |u'M_j|, exact for a linear function).

    Args:
        u: (..., k, 3) directions.
        spread, moved: (..., k, 3, 3) and (..., k, 3, 4), one per direction; with `shared`,
            (..., 3, 3) and (..., 3, 4), one for all k directions.
    """
    if shared:
        noise = np.sum(u * (u @ np.swapaxes(spread, -1, -2)), axis=-1)
        box = np.abs(u @ moved).sum(axis=-1)
    else:
        noise = np.sum(u * (spread @ u[..., None])[..., 0], axis=-1)
        box = np.abs((u[..., None, :] @ moved)[..., 0, :]).sum(axis=-1)
    return Z99 * np.sqrt(np.maximum(noise, 0.0)) + box


def deviation_bounds(problem: Problem, lin: Linearization | None, points_D: np.ndarray,
                     translation: np.ndarray, rotation: np.ndarray) -> DeviationBounds | None:
    """The 99 % bounds on how far the camera center and each camera point of the real run can be
    from their planned positions at the true scale, at SAMPLES abscissae (module docstring);
    None without an error model.

    Args:
        problem: the problem (views, K_hat, camera points).
        lin: the estimate's error model (vsplan.estimation.uncertainty.linearize).
        points_D: (n, 3) the estimated points, F_des.
        translation, rotation: the plan's coefficients of t(a) and r(a).
    """
    if lin is None:
        return None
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

    def scales(theta, P):
        """(lambda, scale): theta's geometry into problem units, and the true path t * scale."""
        unit = 1.0 if lin.unit is None else lin.unit(theta)
        return unit, (1.0 if size0 is None else lin.scene_scale(P) / size0)

    def deviation(theta, k):
        _, _, P = lin.geometry(theta)
        moved_views = (view_residuals(problem, lin.geometry, theta, k) - views0).reshape(2, n, 2)
        target = images + (1.0 - a)[:, None, None] * moved_views[1] + a[:, None, None] * moved_views[0]
        r = _residuals(intrinsics_of(k, problem.intrinsics[0, 1]), R, t, P, target)  # (S, 2n)
        x = -np.einsum("spr,sr->sp", steps, r)  # (S, 6): rotation vector, center move
        unit, scale = scales(theta, P)
        lever = np.einsum("sij,mj->smi", R, offsets)  # R(a) o_j, (S, m, 3), o_j physical
        points = (t * (unit - scale))[:, None] + unit * x[:, None, 3:] + np.cross(x[:, None, :3], lever)
        return np.concatenate([points, x[:, None, :3]], axis=1).ravel()  # the last "point": w

    def target_error(theta):
        _, _, P = lin.geometry(theta)
        unit, scale = scales(theta, P)
        return (unit * P - scale * points_D).ravel()

    shape = (len(a), len(offsets) + 1, 3, -1)
    G = jacobian(lambda th: deviation(th, lin.k0), lin.theta0).reshape(shape)
    H = (jacobian(lambda k: deviation(lin.theta0, k), lin.k0) * lin.box).reshape(shape)
    E = jacobian(target_error, lin.theta0).reshape(n, 3, -1)
    spread, moved = G @ lin.cov @ np.swapaxes(G, -1, -2), G @ lin.shift + H
    pose_G = np.concatenate([G[:, -1], G[:, 0]], axis=1)  # (S, 6, p): [w; d_0]
    pose_H = np.concatenate([H[:, -1], H[:, 0]], axis=1)
    N = _model_rotation_jacobian(problem, lin)  # (3, p)
    spread, moved = spread[:, :-1], moved[:, :-1]
    pose_cov, target_cov, normal_cov = pose_G @ lin.cov, E @ lin.cov, N @ lin.cov
    pose_cross = np.einsum("sap,tbp->stab", pose_cov, pose_G)
    return DeviationBounds(a=a, bounds=norm_bound(spread, moved), spread=spread, moved=moved,
                           target_spread=target_cov @ np.swapaxes(E, -1, -2), target_moved=E @ lin.shift,
                           pose_spread=pose_cross[np.arange(len(a)), np.arange(len(a))],
                           pose_moved=pose_G @ lin.shift + pose_H, pose_cross=pose_cross,
                           pose_target_cross=np.einsum("sap,ibp->siab", pose_cov, E),
                           normal_spread=normal_cov @ N.T, normal_moved=N @ lin.shift,
                           pose_normal_cross=pose_cov @ N.T, target_normal_cross=target_cov @ N.T)


def _model_rotation_jacobian(problem: Problem, lin: Linearization) -> np.ndarray:
    """(3, p) d omega / d theta: the rotation vector of R_DO(theta) R_DO(theta0)' of the model
    rotation fitted to the geometry of theta (vsplan.viewing.model_rotation, independent of the
    geometry's unit); zero without `model`-frame normals (those in `desired` are given in the
    true F_des)."""
    p = len(lin.theta0)
    view = problem.viewing_angle
    if view is None or view.frame != "model" or problem.model_points is None:
        return np.zeros((3, p))
    R0 = model_rotation(problem.model_points, lin.geometry(lin.theta0)[2])
    return jacobian(lambda th: Rotation.from_matrix(model_rotation(problem.model_points, lin.geometry(th)[2])
                                                    @ R0.T).as_rotvec(), lin.theta0)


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
