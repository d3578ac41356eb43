"""The whole-arm check on the path the arm really follows: the scale range and the pose deviation.

The controller tracks the planned images, so with the true geometry the camera is not on the
estimate's path: at the true scale s (inside the estimate's range, vsplan.robust) it follows
X_DC,s(a) = (R(a), t(a) / s) in F_des, and beyond the scale it deviates from that by the pose
deviation [w; d_0] of vsplan.path_deviation (its real orientation exp([w]x) R(a), its center
t(a) / s + d_0, F_des, meters), bounded to first order per abscissa sample (`DeviationBounds`:
noise covariance `pose_spread`, move per box-scaled intrinsic error `pose_moved`).

arm_check.check_arm_plan, given a RealPathModel (real_path_model), follows X_WC,s(a) = X_WD X_DC,s(a) with the arm (IK from q0) at every
verification scale (the range's ends and middle, robust.verification_scales) and bounds every
link's clearance to first order. In W the camera's displacement is
dX_WC = [R_WD w; R_WD d_0], in Drake's spatial-velocity order [omega; v] with v taken at the
camera frame's origin (its center), so the joints move by dq = J_cam(q)^-1 dX_WC (J_cam the 6x6
camera Jacobian; J_cam and J_p are built from the joint axes, column j of J_p being
axis_j x (p - o_j) for the joints that move the link). For a link-obstacle (or link-table) pair with witness point p on the link
and unit normal n from the obstacle toward the link, the signed distance changes by
n' J_p(q) dq = g' [w; d_0] with g' = n' J_p J_cam^-1 blkdiag(R_WD, R_WD), and its 99 % loss is
path_deviation.directional_bound of g (the noise's interval plus the calibration box's exact
worst corner), the larger of the two neighboring deviation samples' (as DeviationBounds.along).
Every pair at every sample that can come within reach is bounded so (the closest pair alone
could hide a farther one with a larger loss; pair_bounds says which cannot). The joint limits get the same bound for each joint (row j of
J_cam^-1 blkdiag(R_WD, R_WD)); the joint speeds and the singular values are checked on the
scaled paths without the deviation (they depend on its derivative, resp. not linearly on it).

The scaled path is not moved onto the true start as the nominal check's path is
(arm_check.corrected_path): the deviation at a = 0 is what takes it there, and the bound of d(a)
is not a bound of d(a) - (1 - a) d(0). This is a first-order bound on a grid, not a certificate.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.math import RigidTransform

from vsplan.estimation.uncertainty import uncertainty_of
from vsplan.path_checks import NEGLIGIBLE
from vsplan.path_deviation import DeviationBounds, deviation_bounds, directional_bound
from vsplan.plan_verification import recomputed_linearization
from vsplan.problem import Problem, problem_from_dict
from vsplan.robust import ROBUST_MODES, verification_scales


@dataclass(frozen=True)
class RealPathModel:
    """What the real path may be: the scales to check and the camera's pose deviation.

    Attributes:
        scales: the verification scales s (estimated length / true length).
        bounds: the plan's deviation bounds with the pose deviation (pose_spread, pose_moved).
    """

    scales: tuple[float, ...]
    bounds: DeviationBounds


@dataclass(frozen=True)
class PairBounds:
    """The first-order real clearances of every link-obstacle pair along one joint path.

    Attributes:
        sample: (K,) the abscissa sample of each pair.
        link: (K,) link names; other: (K,) obstacle index or "table".
        distance: (K,) the signed distance on the scaled path, meters.
        loss: (K,) its 99 % first-order loss under the pose deviation, meters.
    """

    sample: np.ndarray
    link: np.ndarray
    other: np.ndarray
    distance: np.ndarray
    loss: np.ndarray

    @property
    def lower(self) -> np.ndarray:
        """(K,) the lower bounds of the real clearances, meters."""
        return self.distance - self.loss


def real_path_model(plan, problem: dict | Problem) -> RealPathModel | None:
    """The real path's model of a metric plan made with a robust mode and an error model, the
    linearization and the deviation bounds recomputed from the plan and its problem (as
    vsplan.plan_verification does); None otherwise, or when the data are noise-free (one scale
    and a deviation below path_checks.NEGLIGIBLE: the real path is the planned one).

    Args:
        plan: the Plan.
        problem: the problem it was planned from (dictionary or Problem).
    """
    problem = problem_from_dict(problem) if isinstance(problem, dict) else problem
    if problem.planner.uncertainty not in ROBUST_MODES or getattr(plan, "units", "m") != "m":
        return None
    lin = recomputed_linearization(plan, problem)
    if lin is None:
        return None
    bounds = deviation_bounds(problem, lin, plan.points_D, plan.translation, plan.rotation)
    scales = verification_scales(problem, uncertainty_of(problem, lin, plan.translation[0]))
    if bounds is None or not bounds.pose_spread.size:
        return None
    if len(scales) == 1 and pose_allowance(bounds) < NEGLIGIBLE:
        return None
    return RealPathModel(scales, bounds)


def pose_allowance(bounds: DeviationBounds) -> float:
    """The largest 99 % bound of any component of the pose deviation [w; d_0] (rad, meters)."""
    unit = np.broadcast_to(np.eye(6), (len(bounds.a), 6, 6))
    return float(directional_bound(unit, bounds.pose_spread[:, None], bounds.pose_moved[:, None]).max())


def scaled_path(plan, X_WD: RigidTransform, s: float, abscissae: np.ndarray) -> list[RigidTransform]:
    """X_WC,s(a) = X_WD (R(a), t(a) / s): the camera path at the true scale s, W, meters."""
    return [X_WD.multiply(RigidTransform(X.rotation(), X.translation() / s))
            for X in plan.camera_pose(np.asarray(abscissae, float))]


def deviation_rows(bounds: DeviationBounds, abscissae: np.ndarray, rows: np.ndarray,
                   sample: np.ndarray) -> np.ndarray:
    """(K,) the 99 % bound of -g'[w; d_0] for rows g (K, 6) at abscissa samples `sample` (K,)
    of `abscissae`: the larger of the two neighboring deviation samples' bounds."""
    left, right = bounds.neighbors(np.asarray(abscissae, float)[sample])
    return np.maximum(directional_bound(rows, bounds.pose_spread[left], bounds.pose_moved[left]),
                      directional_bound(rows, bounds.pose_spread[right], bounds.pose_moved[right]))


def pair_bounds(model, q: np.ndarray, abscissae: np.ndarray, bounds: DeviationBounds,
                R_WD: np.ndarray, reach: float) -> tuple[PairBounds, np.ndarray, np.ndarray]:
    """The link-obstacle pairs' distances and first-order losses along the joint path q, each
    joint's 99 % move (N, 6) in radians (module docstring), and the smallest singular value of
    the camera Jacobian (N,) (that of J_cam^-1 blkdiag(R_WD, R_WD) inverted, the block being a
    rotation).

    Only the pairs whose lower bound can be below `reach` are kept: a link body B at a sample
    loses at most cap_B = sum_j (||o_B - o_j|| + extent_B) B_j over the joints j that move it
    (o_B its origin, B_j the joint's 99 % move; the triangle inequality on the rows
    n' J_p J_cam^-1 = sum_j n.(axis_j x (p - o_j)) row_j), so the pairs farther than reach plus
    the largest cap are not queried.

    Args:
        model: the arm collision model (arm_check.ArmCollisionModel).
        q: (N, 6) the joint path at `abscissae`, radians.
        abscissae: (N,) its abscissae.
        bounds: the deviation bounds (pose_spread, pose_moved).
        R_WD: (3, 3) the rotation of F_des in W.
        reach: the lower bounds of interest, meters (the clearance and a reporting margin).
    """
    block = np.zeros((6, 6))
    block[:3, :3] = block[3:, 3:] = R_WD
    frames = [model.joint_axes(qk) for qk in q]
    axes_all, origins_all, bodies = (np.array([f[i] for f in frames]) for i in range(3))  # (N, 6|B, 3)
    camera = bodies[:, model.row_of[model.camera_body]]
    J_cam = np.concatenate([np.swapaxes(axes_all, 1, 2),
                            np.swapaxes(np.cross(axes_all, camera[:, None] - origins_all), 1, 2)], axis=1)
    maps = np.linalg.solve(J_cam, np.broadcast_to(block, J_cam.shape))  # (N, 6 joints, 6)
    joint_move = deviation_rows(bounds, abscissae, maps.reshape(-1, 6), np.repeat(np.arange(len(q)), 6)
                                ).reshape(len(q), 6)
    lever = np.linalg.norm(bodies[:, :, None] - origins_all[:, None], axis=-1) + model.extent[None, :, None]
    cap = np.max(np.sum(lever * model.moved_by[None] * joint_move[:, None], axis=-1), axis=1)  # (N,)
    sample, links, others, distance, points, normals, moved = ([] for _ in range(7))
    for k, qk in enumerate(q):
        for link, other, d, body, p_W, n_W in model.witnesses(qk, reach + cap[k]):
            sample.append(k)
            links.append(link)
            others.append(other)
            distance.append(d)
            points.append(p_W)
            normals.append(n_W)
            moved.append(model.moved_by[model.row_of[body]])
    sample = np.asarray(sample, int)
    axes, origins = axes_all[sample], origins_all[sample]
    n, p = np.asarray(normals).reshape(-1, 3), np.asarray(points).reshape(-1, 3)
    # n' J_p e_j = n . (axis_j x (p - o_j)) for the joints that move the link, then J_cam^-1 R.
    along_joints = np.einsum("ki,kji->kj", n, np.cross(axes, p[:, None] - origins)) \
        * np.asarray(moved, bool).reshape(-1, 6)
    loss = deviation_rows(bounds, abscissae, np.einsum("kj,kjl->kl", along_joints, maps[sample]), sample)
    return (PairBounds(sample, np.asarray(links, object), np.asarray(others, object), np.asarray(distance, float),
                       loss), joint_move, 1.0 / np.linalg.norm(maps, 2, axis=(1, 2)))
