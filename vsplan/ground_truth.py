"""A plan measured against the true scene it was made from (known-answer scenes, batches, tests).

Nothing here is available to the planner: these compare what it estimated with the truth.
"""

from __future__ import annotations

import cv2
import numpy as np

from vsplan.examples import Scene
from vsplan.plans import Plan
from vsplan.problem import Problem


def scene_size(points_D: np.ndarray) -> float:
    """RMS distance of points from the desired camera center (the scene's size in
    vsplan.estimation.uncertainty), problem units."""
    return float(np.sqrt(np.mean(np.sum(np.asarray(points_D, float) ** 2, axis=1))))


def true_scale(points_estimated_D: np.ndarray, points_true_D: np.ndarray) -> float:
    """s = estimated / true size of the scene: what the estimate's scale range should hold."""
    return scene_size(points_estimated_D) / scene_size(points_true_D)


def tracked_centers(plan: Plan, problem: Problem, scene: Scene, samples: int = 41) -> tuple[np.ndarray, np.ndarray]:
    """(a, centers): the camera centers (samples, 3) in the true F_des, meters, that see the
    tracked image trajectory through the true geometry at the abscissae a (`tracked_poses`)."""
    a, _, centers = tracked_poses(plan, problem, scene, samples)
    return a, centers


def tracked_poses(plan: Plan, problem: Problem, scene: Scene, samples: int = 41
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(a, rotations, centers): the poses (samples, 3, 3) and (samples, 3) in the true F_des,
    meters, of the camera that sees the tracked image trajectory through the true geometry at the
    abscissae a.

    The tracked trajectory is the planned one with its end points moved onto the true views (as
    the controller tracks it); the camera that sees it is the PnP pose of the true points through
    the true K, started from the planned pose.
    """
    a = np.linspace(0.0, 1.0, samples)
    true_ini, true_des = scene.image_points(scene.X_WC_initial), scene.image_points(scene.X_WC_desired)
    images = (plan.image_points(a) + (1 - a)[:, None, None] * (true_ini - problem.points_initial)
              + a[:, None, None] * (true_des - problem.points_desired))
    P = scene.points_D()
    rotations, centers = [], []
    for ak, p in zip(a, images):
        R, t = plan.rotation_at(ak), plan.translation_at(ak)
        rvec, tvec = cv2.Rodrigues(R.T)[0], -R.T @ t
        _, rvec, tvec = cv2.solvePnP(P, p.astype(float), scene.K, None, rvec, tvec, True,
                                     flags=cv2.SOLVEPNP_ITERATIVE)
        R_CD = cv2.Rodrigues(rvec)[0]
        rotations.append(R_CD.T)
        centers.append(-R_CD.T @ tvec.ravel())
    return a, np.array(rotations), np.array(centers)


def tracked_path_deviation(plan: Plan, problem: Problem, scene: Scene, samples: int = 41) -> float:
    """Largest distance between the camera that sees the tracked image trajectory through the
    true geometry (`tracked_centers`) and the planned path at the true scale, meters: what the
    plan's deviation bounds (vsplan.path_deviation) bound."""
    a, centers = tracked_centers(plan, problem, scene, samples)
    scale = true_scale(plan.points_D, scene.points_D())
    return float(np.linalg.norm(centers - plan.translation_at(a) / scale, axis=1).max())


def tracked_clearance(plan: Plan, problem: Problem, scene: Scene, samples: int = 81) -> float:
    """Smallest distance of the camera that sees the tracked images (`tracked_centers`) to any
    obstacle's surface, meters: the real run's clearance, which a certified plan keeps."""
    _, centers = tracked_centers(plan, problem, scene, samples)
    return float(min((np.linalg.norm(centers - np.asarray(ob.center), axis=1) - ob.radius).min()
                     for ob in problem.obstacles))


def tracked_workspace_slack(plan: Plan, problem: Problem, scene: Scene, samples: int = 81) -> float:
    """Smallest d'(t - o) - w of the camera that sees the tracked images (`tracked_centers`)
    over the problem's half-spaces that hold for every a (F_des, meters): the real run's
    workspace slack, which a certified plan keeps at least 0."""
    _, centers = tracked_centers(plan, problem, scene, samples)
    return float(min(((centers - np.asarray(h.origin)) @ np.asarray(h.direction)).min() - h.distance
                     for h in problem.workspace if h.at is None))


def tracked_depth(plan: Plan, problem: Problem, scene: Scene, samples: int = 81) -> float:
    """Smallest depth along the optical axis of any true point from the camera that sees the
    tracked images (`tracked_poses`), meters: the real run's depth, which a certified plan keeps
    at least planner.min_depth."""
    _, R, centers = tracked_poses(plan, problem, scene, samples)
    return float(np.einsum("snj,sj->sn", scene.points_D()[None] - centers[:, None], R[:, :, 2]).min())


def tracked_viewing_angles(plan: Plan, problem: Problem, scene: Scene, normals_W: np.ndarray,
                           samples: int = 81) -> np.ndarray:
    """(samples, n) the angles, degrees, between each true point's true normal (normals_W, (n, 3)
    in the world frame) and its line of sight from the camera that sees the tracked images
    (`tracked_poses`): the real run's viewing angles, which a certified plan keeps within
    viewing_angle.max_deg."""
    from vsplan.viewing import angle_deg

    _, _, centers = tracked_poses(plan, problem, scene, samples)
    normals_D = np.asarray(normals_W, float) @ scene.X_DW().rotation().matrix().T
    return angle_deg(centers[:, None] - scene.points_D()[None], normals_D[None])
