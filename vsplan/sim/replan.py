"""Planning around the arm: feed what the whole-arm check found back into the planner.

When check_arm_plan refuses a plan because a link comes too close to an obstacle, the problem is
changed and planned again, a bounded number of times (REPLAN_ATTEMPTS):

* a link rigid with the camera that the planner did not know about: its points
  (arm.camera_link_points) join `planner.camera_points` (then it is certified);
* any other link: its capsules, frozen in the camera frame C at the configuration where it
  failed, join `planner.camera_points`. Wrist 2 moves relative to C with the last joint only and
  wrist 1 with the last two, which turn little along a plan, so the planner keeps these points,
  and with them roughly the link, away from the obstacle. Only the dense check certifies
  nothing: every new plan is checked again;
* otherwise (or when that did not help), a translation degree one higher (a longer detour
  becomes possible).

Every attempt is recorded (what changed, the plan's status, the check's sentence).
"""

from __future__ import annotations

import copy
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import ConvexHull

from vsplan.sim.arm import LINK_CAPSULES, ball_polytope, camera_link_points
from vsplan.sim.arm_check import ArmCheck, ArmCollisionModel

#: Largest number of plans tried after the first one.
REPLAN_ATTEMPTS = 3
#: Largest translation degree tried.
MAX_TRANSLATION_DEGREE = 4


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


def next_problem(problem: dict, check: ArmCheck, model: ArmCollisionModel,
                 tried: set[str]) -> tuple[dict, str] | None:
    """The next problem to plan after a refused check, and what changed; None when nothing is
    left to try. `tried` collects the changes already made."""
    new = copy.deepcopy(problem)
    planner = new.setdefault("planner", {})
    points = [list(map(float, p)) for p in planner.get("camera_points", [])]
    if check.failure == "collision" and f"points of {check.link}" not in tried:
        tried.add(f"points of {check.link}")
        if check.link in model.camera_rigid_links():
            extra, change = camera_link_points(), "points of the camera-rigid links"
        else:
            k = int(np.argmin(np.abs(check.abscissae - check.abscissa)))
            extra = frozen_link_points(model, check.q[k], check.link)
            change = f"points of {check.link} frozen in the camera frame at a = {check.abscissa:.2f}"
        planner["camera_points"] = points + np.round(extra, 9).tolist()
        return new, change
    degree = int(planner.get("translation_degree", 2)) + 1
    while f"degree {degree}" in tried:
        degree += 1
    if degree > MAX_TRANSLATION_DEGREE:
        return None
    tried.add(f"degree {degree}")
    planner["translation_degree"] = degree
    return new, f"translation degree {degree}"


def plan_around_arm(problem: dict, plan, check: ArmCheck, model: ArmCollisionModel,
                    plan_fn: Callable[[dict], object],
                    check_fn: Callable[[object, dict], ArmCheck]) -> Replanning:
    """Replans until the whole-arm check passes or REPLAN_ATTEMPTS are spent.

    Args:
        problem: the problem dictionary that gave `plan`.
        plan, check: the refused plan and its check.
        model: the arm collision model (for the frozen link points).
        plan_fn: problem dictionary -> Plan.
        check_fn: (certified Plan, its problem dictionary) -> ArmCheck.

    Returns:
        The last certified plan that was checked (the first one if none), its check, its
        problem and the attempts, each {"change", "plan_status", "arm_check"}.
    """
    out, tried = Replanning(plan, check, problem), set()
    for _ in range(REPLAN_ATTEMPTS):
        step = next_problem(out.problem, out.check, model, tried)
        if step is None:
            break
        candidate, change = step
        new_plan = plan_fn(candidate)
        record = {"change": change, "plan_status": new_plan.status, "arm_check": None}
        out.attempts.append(record)
        if not new_plan.certified:
            continue
        new_check = check_fn(new_plan, candidate)
        record["arm_check"] = new_check.reason
        out.plan, out.check, out.problem = new_plan, new_check, candidate
        if new_check.ok:
            break
    return out
