"""Planning around the arm: feed what the whole-arm check found back into the planner.

When check_arm_plan refuses a plan (or the first plan is not certified), the problem is changed
and planned again, a bounded number of times (REPLAN_ATTEMPTS), by what failed:

* collision of a link rigid with the camera that the planner did not know about: its points
  (arm.camera_link_points) join `planner.camera_points` (then it is certified);
* collision of any other link, the first time: its capsules, frozen in the camera frame C at the
  configuration where it failed, join `planner.camera_points`. Wrist 2 moves relative to C with
  the last joint only and wrist 1 with the last two, which turn little along a plan, so the
  planner keeps these points, and with them roughly the link, away from the obstacle;
* collision of a link whose points the planner already has (the real path differs from the
  planned one by the estimation error, or the frozen points moved): the planner's
  `obstacle_clearance` grows by the missing amount plus CLEARANCE_STEP_M (at most
  MAX_EXTRA_CLEARANCE_M in all); the check keeps the scenario's clearance;
* a point seen too obliquely (sight_check): a workspace half-space (viewing_halfspace) keeps the
  camera center on the side of a cone about the point's normal where it was leaving it;
* otherwise (a plan that is not certified, an occluded point, or nothing left above), a
  translation degree one higher (a longer detour becomes possible).

Only the dense check decides: every new plan is checked again, at the scenario's clearance.
Every attempt is recorded (what changed, the plan's status, the check's sentence).
"""

from __future__ import annotations

import copy
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import ConvexHull

from pydrake.math import RigidTransform

from vsplan.problem import planner_options
from vsplan.sim.arm import LINK_CAPSULES, ball_polytope, camera_link_points
from vsplan.sim.arm_check import ArmCheck, ArmCollisionModel
from vsplan.sim.sight_check import SightTargets, view_angles_deg

#: Largest number of plans tried after the first one.
REPLAN_ATTEMPTS = 4
#: Largest translation degree tried.
MAX_TRANSLATION_DEGREE = 4
#: The planner's clearance grows by the missing amount plus this, meters.
CLEARANCE_STEP_M = 0.005
#: Largest growth of the planner's clearance over the scenario's, meters.
MAX_EXTRA_CLEARANCE_M = 0.03
#: A viewing half-space is tangent to the cone this much inside the detector's limit, degrees.
VIEW_MARGIN_DEG = 1.0


@dataclass(frozen=True)
class Scene:
    """What the replanner knows of the true scene besides the problem.

    Attributes:
        model: the arm collision model (frozen link points, camera poses).
        X_WD: the desired camera pose in W (the problem's F_des).
        sight: the object points the camera must keep seeing, W (None: not checked).
    """

    model: ArmCollisionModel
    X_WD: RigidTransform
    sight: SightTargets | None = None


@dataclass
class Replanning:
    """The outcome of plan_around_arm: the last plan and check, and every attempt."""

    plan: object
    check: ArmCheck
    problem: dict
    attempts: list[dict] = field(default_factory=list)


def frozen_link_points(model: ArmCollisionModel, q: np.ndarray, link: str) -> np.ndarray:
    """Vertices enclosing the capsules of `link` (arm.LINK_CAPSULES), in the camera frame C at
    joint positions q, meters: (m, 3), the hull vertices of ball_polytope around every end."""
    model.plant.SetPositions(model.plant_context, q)
    X_CL = model.plant.GetFrameByName(link).CalcPose(model.plant_context, model.frame_C)
    points = np.vstack([X_CL.multiply(np.asarray(end, float)) + ball_polytope(r)
                        for name, a, b, r in LINK_CAPSULES if name == link for end in (a, b)])
    return points[np.sort(ConvexHull(points).vertices)]


def covers_camera_links(problem: dict) -> bool:
    """Whether the problem's `planner.camera_points` hold every arm.camera_link_points vertex
    (as make_problem and next_problem add them): the plan then certifies the camera-rigid links."""
    given = {tuple(p) for p in np.round(np.asarray(
        problem.get("planner", {}).get("camera_points", []), float).reshape(-1, 3), 9).tolist()}
    return all(tuple(p) in given for p in np.round(camera_link_points(), 9).tolist())


def viewing_halfspace(point: np.ndarray, normal: np.ndarray, center: np.ndarray,
                      max_deg: float) -> dict:
    """A workspace half-space {direction h, origin p, distance 0} (docs/formats.md, F_des) inside
    the cone of half-angle max_deg about `normal` at `point`: tangent to it along the edge nearest
    to `center` (where the camera saw the point too obliquely), so h'(t - p) >= 0 keeps the
    camera on that side within max_deg of the normal.

    Args:
        point, normal: the object point and its unit surface normal, F_des.
        center: a camera center that sees the point beyond the limit, F_des.
        max_deg: the cone's half-angle, degrees.
    """
    n = np.asarray(normal, float) / np.linalg.norm(normal)
    u = np.asarray(center, float) - np.asarray(point, float)
    e = u - np.dot(u, n) * n
    e = e / np.linalg.norm(e) if np.linalg.norm(e) > 1e-12 else np.cross(n, [1.0, 0.0, 0.0])
    theta = np.deg2rad(max_deg)
    h = np.sin(theta) * n - np.cos(theta) * e
    return {"direction": (h / np.linalg.norm(h)).tolist(), "origin": np.asarray(point, float).tolist(),
            "distance": 0.0}


def next_problem(problem: dict, check: ArmCheck | None, scene: Scene, tried: set[str],
                 clearance_m: float) -> tuple[dict, str] | None:
    """The next problem to plan after a refused check (None: the plan was not certified), and
    what changed; None when nothing is left to try. `tried` collects the changes already made;
    clearance_m is the scenario's clearance (meters)."""
    new = copy.deepcopy(problem)
    planner = new.setdefault("planner", {})
    failure = None if check is None else check.failure
    if failure == "collision":
        step = _around_link(new, check, scene.model, tried, clearance_m)
        if step is not None:
            return step
    if failure == "viewing" and scene.sight is not None:
        step = _viewing_step(new, check, scene, tried)
        if step is not None:
            return step
    degree = int(planner.get("translation_degree", 2)) + 1
    while f"degree {degree}" in tried:
        degree += 1
    if degree > MAX_TRANSLATION_DEGREE:
        return None
    tried.add(f"degree {degree}")
    planner["translation_degree"] = degree
    return new, f"translation degree {degree}"


def _around_link(new: dict, check: ArmCheck, model: ArmCollisionModel, tried: set[str],
                 clearance_m: float) -> tuple[dict, str] | None:
    """The link's points, the first time; then a larger planner clearance."""
    planner = new["planner"]
    if f"points of {check.link}" not in tried:
        tried.add(f"points of {check.link}")
        points = [list(map(float, p)) for p in planner.get("camera_points", [])]
        if check.link in model.camera_rigid_links():
            extra, change = camera_link_points(), "points of the camera-rigid links"
        else:
            k = int(np.argmin(np.abs(check.abscissae - check.abscissa)))
            extra = frozen_link_points(model, check.q[k], check.link)
            change = f"points of {check.link} frozen in the camera frame at a = {check.abscissa:.2f}"
        planner["camera_points"] = points + np.round(extra, 9).tolist()
        return new, change
    current = planner_options(planner).obstacle_clearance
    wanted = current + (clearance_m - check.min_clearance_m) + CLEARANCE_STEP_M
    if wanted > clearance_m + MAX_EXTRA_CLEARANCE_M + 1e-9:
        return None
    planner["obstacle_clearance"] = round(wanted, 6)
    return new, f"planner clearance {1e3 * wanted:.1f} mm"


def _viewing_step(new: dict, check: ArmCheck, scene: Scene, tried: set[str]) -> tuple[dict, str] | None:
    """A viewing half-space for the point the check found, where it found it."""
    key = f"view {check.point} at a = {check.point_abscissa:.2f}"
    if key in tried:
        return None
    tried.add(key)
    X_DW = scene.X_WD.inverse()
    k = int(np.argmin(np.abs(check.abscissae - check.point_abscissa)))
    center = X_DW.multiply(scene.model.camera_pose(check.q[k]).translation())
    point = X_DW.multiply(scene.sight.points_W[check.point])
    normal = X_DW.rotation().multiply(scene.sight.normals_W[check.point])
    ends = [scene.model.camera_pose(check.q[i]).translation() for i in (0, -1)]
    end_angle = np.nanmax(view_angles_deg(np.array(ends), scene.sight.points_W[[check.point]],
                                          scene.sight.normals_W[[check.point]]))
    limit = max(scene.sight.max_view_deg - VIEW_MARGIN_DEG, end_angle + 0.5)
    new.setdefault("workspace", []).append(viewing_halfspace(point, normal, center, limit))
    return new, f"point {check.point} kept within {limit:.1f} deg of its normal (half-space at a = " \
                f"{check.point_abscissa:.2f})"


def plan_around_arm(problem: dict, plan, check: ArmCheck | None, scene: Scene,
                    plan_fn: Callable[[dict], object],
                    check_fn: Callable[[object, dict], ArmCheck]) -> Replanning:
    """Replans until the whole-arm check passes or REPLAN_ATTEMPTS are spent.

    Args:
        problem: the problem dictionary that gave `plan`.
        plan, check: the refused plan and its check (None: the plan is not certified).
        scene: the arm collision model, the desired camera pose and the sight targets.
        plan_fn: problem dictionary -> Plan.
        check_fn: (certified Plan, a problem dictionary) -> ArmCheck; it is given each new
            problem with the original `planner.obstacle_clearance`, so that every plan is
            checked at the scenario's clearance.

    Returns:
        The last certified plan that was checked (the first one if none), its check, its
        problem and the attempts, each {"change", "plan_status", "arm_check"}. Changes
        accumulate: each new problem is the last one tried plus one change.
    """
    out, tried, base = Replanning(plan, check, problem), set(), problem
    original = problem.get("planner", {})
    clearance = planner_options(original).obstacle_clearance
    for _ in range(REPLAN_ATTEMPTS):
        step = next_problem(base, out.check, scene, tried, clearance)
        if step is None:
            break
        candidate, change = step
        new_plan = plan_fn(candidate)
        record = {"change": change, "plan_status": new_plan.status, "arm_check": None}
        out.attempts.append(record)
        base = candidate  # what was added stays; the next change comes on top of it
        if not new_plan.certified:
            continue
        checked = copy.deepcopy(candidate)
        checked["planner"].pop("obstacle_clearance", None)
        checked["planner"].update({k: original[k] for k in ("obstacle_clearance",) if k in original})
        new_check = check_fn(new_plan, checked)
        record["arm_check"] = new_check.reason
        out.plan, out.check, out.problem = new_plan, new_check, candidate
        if new_check.ok:
            break
    return out
