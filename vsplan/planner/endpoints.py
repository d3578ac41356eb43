"""Constraints that already fail where nothing can move: at a = 0 and a = 1 every trajectory of
the family has the initial and the desired pose, so a failure there is infeasible for all."""

from __future__ import annotations

import numpy as np

from vsplan.constraints import TrajectoryData
from vsplan.estimation import Estimate
from vsplan.planner.state import BACKOFF_PX, BACKOFF_UNITS
from vsplan.problem import Problem
from vsplan.robust import certified_scales, scaled_problem
from vsplan.sight_lines import blocked_sight_line
from vsplan.trajectory import evaluate
from vsplan.viewing import trajectory_ends, viewing_failure_at


def endpoint_failure(problem: Problem, est: Estimate, traj: TrajectoryData) -> str | None:
    """The first constraint that already fails at a = 0 or a = 1, described, or None; the metric
    ones at every certified scale (vsplan.robust)."""
    scales = certified_scales(problem, est.uncertainty)
    for name, a in (("a = 0 (initial view)", 0.0), ("a = 1 (desired view)", 1.0)):
        for s in scales:
            failure = failure_at(scaled_problem(problem, s), est, traj, a)
            if failure:
                where = f" (the problem as seen at scale {s:.4g} of the estimate's range)" if len(scales) > 1 else ""
                return f"{failure} already fails at {name}{where}"
    return None


def failure_at(problem: Problem, est: Estimate, traj: TrajectoryData, a: float) -> str | None:
    """The first constraint failing at a = 0 or 1, compared with the margins the SDP asks for
    (the user's plus the tiny backoff): at a = 0 and 1 nothing can move, so a margin met only
    within the backoff is reported here."""
    o = problem.planner
    p = problem.points_initial if a == 0 else problem.points_desired
    for i, point in enumerate(p):
        for j, axis in enumerate("uv"):
            lo, hi = problem.screen[j]
            if min(point[j] - lo, hi - point[j]) < o.margin_px + BACKOFF_PX:
                return (f"visibility of point {i} ({axis} = {point[j]:.1f} px is within the "
                        f"{o.margin_px:g} px margin of the screen [{lo:g}, {hi:g}])")
    t = evaluate(traj.C0, a)
    R = est.R_ini if a == 0 else np.eye(3)
    depth = (est.points_D - t) @ R[:, 2]
    if depth.min() < o.min_depth + BACKOFF_UNITS:
        i = int(np.argmin(depth))
        return f"depth of point {i} ({depth[i]:.4g} < min_depth {o.min_depth:g})"
    for k, h in enumerate(problem.workspace):
        if h.at is None or h.at == a:
            slack = float(np.dot(h.direction, t - np.asarray(h.origin)))
            if slack < h.distance + BACKOFF_UNITS:
                return f"workspace {k} ({slack:.4g} < {h.distance:g})"
    points = t + np.vstack([np.zeros(3), np.reshape(o.camera_points, (-1, 3))]) @ R.T
    for k, ob in enumerate(problem.obstacles):
        clearance = np.linalg.norm(points - np.asarray(ob.center), axis=1) - ob.radius
        if clearance.min() < o.obstacle_clearance + BACKOFF_UNITS:
            j = int(np.argmin(clearance))
            what = "" if j == 0 else f", camera point {j - 1}"
            return f"obstacle {k} (clearance {clearance[j]:.4g} < {o.obstacle_clearance:g}{what})"
    blocked = blocked_sight_line(t, est.points_D, problem.obstacles, o.sight_clearance + BACKOFF_UNITS) \
        if o.occlusion else None
    if blocked:
        k, i, gap = blocked
        where = f"{gap:.4g} from obstacle {k}'s surface" if gap >= 0 else f"{-gap:.4g} inside obstacle {k}"
        return f"sight line to point {i} (it passes {where}; sight-line clearance {o.sight_clearance:g}, planner.occlusion)"
    return viewing_failure_at(problem, est.points_D, t, trajectory_ends(traj.C0))
