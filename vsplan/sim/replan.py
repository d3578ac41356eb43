"""Planning around the arm: feed what the whole-arm check found back into the planner.

When check_arm_plan refuses a plan (or the first plan is not certified), the problem is changed
and planned again, a bounded number of times (REPLAN_ATTEMPTS), by what failed:

* collision of a link rigid with the camera: its points (arm.camera_link_points) join
  `planner.camera_points` when they are not there (then it is certified); when they are (the
  real path differs from the planned one by the estimation error), the planner's
  `obstacle_clearance` grows by the missing amount plus CLEARANCE_STEP_M (at most
  MAX_EXTRA_CLEARANCE_M in all); the check keeps the scenario's clearance;
* a link's bound on the real path that falls short (failure "collision_path", robust plans,
  sim.real_path): the same, its points first for a camera-rigid link, and the larger
  clearance for any link (the camera's detour grows with it, and the links near it follow);
  when no larger clearance is left, as any other refusal;
* a point seen too obliquely (sight_check), first: a workspace half-space at the failing
  abscissa moves the camera center NORMAL_STEP_M along the point's surface normal
  (_toward_normal);
* any other refusal (a link not rigid with the camera, a point seen too obliquely or hidden,
  sight_check): another detour side. A workspace half-space at one abscissa (side_halfspace)
  puts the camera center beyond the sphere on one of SIDES - 1 directions about the straight
  line (the planner's own choice is the natural one), tried in the order of ranked_sides (for a
  link that trails the camera, the sides toward the arm's base first); each replaces the
  previous one;
* a plan that is not certified (first), or no side left (then): a translation degree one
  higher (a longer detour becomes possible).

Changes that gave a certified plan accumulate (each new problem is the last certified one plus
one change). Only the dense
check decides: every new plan is checked again, at the scenario's clearance. Every attempt is
recorded (what changed, the plan's status, the check's sentence).
"""

from __future__ import annotations

import copy
import json
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from pydrake.math import RigidTransform

from vsplan.problem import planner_options
from vsplan.sim.arm import camera_link_points
from vsplan.sim.arm_check import ArmCheck, ArmCollisionModel
from vsplan.sim.sight_check import SightTargets

#: How far a viewing refusal moves the camera along the point's normal, meters.
NORMAL_STEP_M = 0.03
#: Largest number of plans tried after the first one.
REPLAN_ATTEMPTS = 8
#: Largest translation degree tried.
MAX_TRANSLATION_DEGREE = 4
#: The planner's clearance grows by the missing amount plus this, meters.
CLEARANCE_STEP_M = 0.005
#: Largest growth of the planner's clearance over the scenario's, meters.
MAX_EXTRA_CLEARANCE_M = 0.03
#: Detour sides tried around an obstacle (directions about the straight line).
SIDES = 8
#: A detour side's half-space keeps the camera center this much beyond the planner's clearance.
SIDE_MARGIN_M = 0.01


@dataclass(frozen=True)
class Scene:
    """What the replanner knows of the true scene besides the problem.

    Attributes:
        model: the arm collision model (camera poses along a joint path, camera-rigid links).
        X_WD: the desired camera pose in W (the problem's F_des).
        sight: the object points the camera must keep seeing, W (None: not checked).
    """

    model: ArmCollisionModel
    X_WD: RigidTransform
    sight: SightTargets | None = None


@dataclass
class Replanning:
    """The outcome of plan_around_arm: the plan to run or refuse, its check (None: not
    certified), its problem, and every attempt."""

    plan: object
    check: ArmCheck | None
    problem: dict
    attempts: list[dict] = field(default_factory=list)


def covers_camera_links(problem: dict) -> bool:
    """Whether the problem's `planner.camera_points` hold every arm.camera_link_points vertex
    (as make_problem and next_problem add them): the plan then certifies the camera-rigid links."""
    given = {tuple(p) for p in np.round(np.asarray(
        problem.get("planner", {}).get("camera_points", []), float).reshape(-1, 3), 9).tolist()}
    return all(tuple(p) in given for p in np.round(camera_link_points(), 9).tolist())


def detour_sides(plan, problem: dict, obstacle: int) -> list[np.ndarray]:
    """Unit vectors perpendicular to the plan's straight line (its start t_ini to the goal,
    F_des): the natural detour side b (from the obstacle's center toward the line) turned by
    k * 360 / SIDES degrees about the line, k = 1 .. SIDES - 1 (the natural side is the planner's
    own first choice)."""
    t0 = np.asarray(plan.camera_pose(0.0).translation(), float)
    d = t0 / np.linalg.norm(t0)
    c = np.asarray(problem["obstacles"][obstacle]["center"], float)
    b = np.dot(c, d) * d - c
    if np.linalg.norm(b) < 1e-9:  # the line goes through the center
        b = np.cross(d, [1.0, 0.0, 0.0] if abs(d[0]) < 0.9 else [0.0, 1.0, 0.0])
    b /= np.linalg.norm(b)
    q = np.cross(d, b)
    turns = 2.0 * np.pi * np.arange(1, SIDES) / SIDES
    return [np.cos(t) * b + np.sin(t) * q for t in turns]


def side_halfspace(plan, problem: dict, obstacle: int, side: np.ndarray) -> dict:
    """A workspace half-space at one abscissa (docs/formats.md): where the plan's straight line
    comes closest to the obstacle (a*, within [0.2, 0.8]), the camera center lies beyond the
    sphere on `side`: side'(t(a*) - c) >= radius + planner clearance + SIDE_MARGIN_M."""
    t0 = np.asarray(plan.camera_pose(0.0).translation(), float)
    sphere = problem["obstacles"][obstacle]
    c = np.asarray(sphere["center"], float)
    at = float(np.clip(1.0 - np.dot(c, t0) / np.dot(t0, t0), 0.2, 0.8))
    distance = sphere["radius"] + planner_options(problem.get("planner")).obstacle_clearance + SIDE_MARGIN_M
    return {"direction": np.asarray(side, float).tolist(), "origin": c.tolist(),
            "distance": round(float(distance), 9), "at": round(at, 6)}


def ranked_sides(sides: list[np.ndarray], check: ArmCheck | None, scene: Scene) -> list[np.ndarray]:
    """The order in which detour sides are tried.

    A point seen too obliquely or hidden (check.point): the sides that move the camera most
    along that point's surface normal first (the viewing angle falls fastest that way). A link
    that is not rigid with the camera in a sphere (the forearm or a wrist trailing the camera
    through it): the sides toward the arm's base first, `sphere_side_toward_base` (the camera
    then passes between the base and the sphere, and the links between the base and the camera
    stay on the base's side). Any other refusal: the sides nearest to the natural one first
    (the shortest detours).
    """
    if check is not None and check.point is not None and scene.sight is not None \
            and not np.isnan(scene.sight.normals_W[check.point]).any():
        normal = scene.X_WD.rotation().inverse().multiply(scene.sight.normals_W[check.point])
        return sorted(sides, key=lambda side: -float(np.dot(side, normal)))
    toward_base = sphere_side_toward_base(check, scene)
    if toward_base is not None:
        return sorted(sides, key=lambda side: -float(np.dot(side, toward_base)))
    turn = np.arange(1, len(sides) + 1)
    return [sides[k] for k in np.argsort(np.minimum(turn, len(sides) + 1 - turn), kind="stable")]


def sphere_side_toward_base(check: ArmCheck | None, scene: Scene) -> np.ndarray | None:
    """The unit direction (F_des) from the center of the sphere a trailing link came too close
    to toward the arm's base, or None when the refusal is not such a collision (no check, a
    camera-rigid link, the table, another failure)."""
    if check is None or check.failure not in ("collision", "collision_path"):
        return None
    link, obstacle, _ = check.offending()
    if not isinstance(obstacle, int) or link in scene.model.camera_rigid_links():
        return None
    center_W = np.asarray(scene.model.obstacle_centers_W[obstacle], float)
    away = scene.model.X_WBase.translation() - center_W
    if np.linalg.norm(away) < 1e-9:
        return None
    return scene.X_WD.rotation().inverse().multiply(away / np.linalg.norm(away))


def next_problem(problem: dict, plan, check: ArmCheck | None, scene: Scene, tried: set[str],
                 clearance_m: float) -> tuple[dict, str] | None:
    """The next problem to plan after `plan` was refused by `check` (None: the plan was not
    certified), and what changed; None when nothing is left to try.

    Args:
        problem: the problem of the last plan tried (its side half-space, if any, is replaced).
        plan: the last certified plan (for its straight line and estimated points).
        check: its whole-arm check, or None when the last plan was not certified.
        scene: the true scene.
        tried: the changes already made (updated).
        clearance_m: the scenario's clearance, meters.
    """
    new = copy.deepcopy(problem)
    new.setdefault("planner", {})
    failure = None if check is None else check.failure
    if failure in ("collision", "collision_path"):
        step = _around_link(new, check, scene.model, tried, clearance_m)
        if step is not None:
            return step
    steps = (_other_side, _higher_degree) if check is not None else (_higher_degree, _other_side)
    if failure == "viewing":
        steps = (_toward_normal,) + steps
    for step in steps:
        found = step(new, plan, check, scene, tried)
        if found is not None:
            return found
    return None


def _toward_normal(new: dict, plan, check: ArmCheck, scene: Scene,
                   tried: set[str]) -> tuple[dict, str] | None:
    """A point seen too obliquely at a_f: a workspace half-space at a_f moves the camera center
    NORMAL_STEP_M along the point's surface normal from where the refused plan had it:
    n'(t(a_f) - t_plan(a_f)) >= NORMAL_STEP_M (F_des; each point and abscissa once)."""
    key = f"normal of point {check.point} at a = {check.point_abscissa:.2f}"
    if key in tried or scene.sight is None or getattr(plan, "units", "m") != "m":
        return None
    tried.add(key)
    normal = scene.X_WD.rotation().inverse().multiply(scene.sight.normals_W[check.point])
    at = float(check.point_abscissa)
    new.setdefault("workspace", []).append(
        {"direction": (normal / np.linalg.norm(normal)).tolist(),
         "origin": np.asarray(plan.camera_pose(at).translation(), float).round(9).tolist(),
         "distance": NORMAL_STEP_M, "at": round(at, 6)})
    return new, (f"camera moved {1e3 * NORMAL_STEP_M:.0f} mm along the normal of point "
                 f"{check.point} at a = {at:.2f}")


def _higher_degree(new: dict, plan, check, scene, tried: set[str]) -> tuple[dict, str] | None:
    """A translation degree one higher than any tried (at most MAX_TRANSLATION_DEGREE)."""
    planner = new["planner"]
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
    """A camera-rigid link: its points, the first time; then (the real path differs from the
    planned one) a larger planner clearance. Any other link on the real path (its bound falls
    short by the estimate's error): the larger clearance. None for the other links on the
    planned path."""
    planner = new["planner"]
    link, _, closest = check.offending()
    rigid = link in model.camera_rigid_links()
    if not rigid and not check.on_real_path:
        return None
    if rigid and "points of the camera-rigid links" not in tried:
        tried.add("points of the camera-rigid links")
        given = {tuple(p) for p in np.round(np.asarray(planner.get("camera_points", []), float)
                                            .reshape(-1, 3), 9).tolist()}
        extra = [p for p in np.round(camera_link_points(), 9).tolist() if tuple(p) not in given]
        if extra:
            planner["camera_points"] = [list(map(float, p)) for p in planner.get("camera_points", [])] + extra
            return new, "points of the camera-rigid links"
    current = planner_options(planner).obstacle_clearance
    wanted = round(current + (clearance_m - closest) + CLEARANCE_STEP_M, 6)
    if wanted > clearance_m + MAX_EXTRA_CLEARANCE_M + 1e-9 or f"clearance {wanted}" in tried:
        return None
    tried.add(f"clearance {wanted}")
    planner["obstacle_clearance"] = wanted
    return new, f"planner clearance {1e3 * wanted:.1f} mm"


def _other_side(new: dict, plan, check: ArmCheck | None, scene: Scene,
                tried: set[str]) -> tuple[dict, str] | None:
    """The best-ranked detour side not tried yet, replacing the previous side half-space (the
    half-spaces added are remembered in `tried` as JSON); metric plans with obstacles only."""
    if not new.get("obstacles") or getattr(plan, "units", "m") != "m":
        return None
    failed = check.offending()[1] if check is not None else None
    obstacle = failed if isinstance(failed, int) else _nearest_obstacle(plan, new)
    for side in ranked_sides(detour_sides(plan, new, obstacle), check, scene):
        key = f"side {np.round(side, 3).tolist()} of obstacle {obstacle}"
        if key in tried:
            continue
        tried.add(key)
        halfspace = side_halfspace(plan, new, obstacle, side)
        new["workspace"] = [w for w in new.get("workspace", [])
                            if json.dumps(w, sort_keys=True) not in tried]  # the previous side
        new["workspace"].append(halfspace)
        tried.add(json.dumps(halfspace, sort_keys=True))
        return new, (f"detour side {np.round(side, 2).tolist()} (F_des) around obstacle {obstacle}")
    return None


def _nearest_obstacle(plan, problem: dict) -> int:
    """The obstacle whose center is nearest to the plan's straight line."""
    t0 = np.asarray(plan.camera_pose(0.0).translation(), float)
    centers = np.array([o["center"] for o in problem["obstacles"]], float)
    s = np.clip(centers @ t0 / np.dot(t0, t0), 0.0, 1.0)
    return int(np.argmin(np.linalg.norm(centers - s[:, None] * t0, axis=1)))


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
        The first plan that passes, its check and problem; when none does, the refused plan
        given (or, when the given plan was not certified, the last certified plan refused),
        with its check and problem; and the attempts, each {"change", "plan_status",
        "arm_check"}. Changes that gave a certified plan accumulate: each new problem is the
        last certified one plus one change.
    """
    attempts, tried, base = [], set(), problem
    last = Replanning(plan, check, problem, attempts)
    original = problem.get("planner", {})
    clearance = planner_options(original).obstacle_clearance
    for _ in range(REPLAN_ATTEMPTS):
        step = next_problem(base, last.plan, last.check, scene, tried, clearance)
        if step is None:
            break
        candidate, change = step
        new_plan = plan_fn(candidate)
        record = {"change": change, "plan_status": new_plan.status, "arm_check": None}
        attempts.append(record)
        if not new_plan.certified:
            continue
        base = candidate  # a change that was certified stays; the next comes on top of it
        checked = copy.deepcopy(candidate)
        checked["planner"].pop("obstacle_clearance", None)
        if "obstacle_clearance" in original:
            checked["planner"]["obstacle_clearance"] = original["obstacle_clearance"]
        new_check = check_fn(new_plan, checked)
        record["arm_check"] = new_check.reason
        last = Replanning(new_plan, new_check, candidate, attempts)
        if new_check.ok:
            return last
    return last if check is None else Replanning(plan, check, problem, attempts)
