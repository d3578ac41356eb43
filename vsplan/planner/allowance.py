"""The path deviation of a certified plan (vsplan.path_deviation) in the robust modes: its
checks (vsplan.path_checks) added to the plan's, and the plan re-made with wider margins until
they pass.

- `robust`: the real run's obstacle, sight-line and workspace margins with the deviation are
  checked along the path. When one falls short, the plan is re-made with the obstacle clearance
  (or the workspace distances) widened by GROWTH times the shortfall, at most ROUNDS times; a
  plan that still falls short is not certified, and the reason names the margin.
- `robust_path`: the obstacle clearance is widened by the whole path allowance (the largest
  deviation bound) until the plan's own allowance is within it; the checks are added as well.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace

from vsplan.estimation.uncertainty import Linearization
from vsplan.path_checks import NEGLIGIBLE, path_checks, path_checks_apply
from vsplan.path_deviation import DeviationBounds, deviation_bounds
from vsplan.planner.state import Outcome, Planning
from vsplan.robust import with_allowance
from vsplan.verification import Check, Verification

#: Re-plans tried with the widened margins.
ROUNDS = 3
#: Margins are widened by this times the shortfall (or allowance) last measured (the new path moves).
GROWTH = 1.1
#: Kinds of the path checks that the obstacle clearance widens (the workspace's is widened apart).
OBSTACLE_KINDS = ("obstacle_path", "occlusion_path")


def path_allowance_step(run: Planning, outcome: Outcome, base: Planning,
                        resolve: Callable[[Planning], tuple[Planning, Outcome]]
                        ) -> tuple[Planning, Outcome, float | None]:
    """(run, outcome, allowance) of a plan in a robust mode with obstacles or a workspace: the
    outcome's verification with the path checks, the plan re-made by `resolve` from `base`
    with wider margins when they fall short (module docstring), and the path allowance (None
    when nothing metric is uncertain or the plan is not certified)."""
    p = base.problem
    lin = base.est.linearization
    if outcome[0] != "certified" or not path_checks_apply(p, lin):
        return run, outcome, None
    bounds = measured(run, outcome, lin)
    if bounds.allowance < NEGLIGIBLE:
        return run, outcome, 0.0
    if p.planner.uncertainty == "robust_path" and p.obstacles:
        run, outcome, bounds = whole_path_allowance(run, outcome, base, resolve, bounds)
        if outcome[0] != "certified":
            return run, outcome, bounds.allowance
    return checked_along_path(run, outcome, base, resolve, bounds)


def checked_along_path(run: Planning, outcome: Outcome, base: Planning,
                       resolve: Callable[[Planning], tuple[Planning, Outcome]], bounds: DeviationBounds
                       ) -> tuple[Planning, Outcome, float]:
    """The outcome with the path checks; while one fails, the plan re-made with the obstacle
    clearance and the workspace distances widened by GROWTH times their shortfalls."""
    p, units = base.problem, base.est.units
    widen_obstacles = widen_workspace = 0.0
    for attempt in range(ROUNDS + 1):
        checks = path_checks(p, base.est.uncertainty, bounds, run.est.points_D, run.coefficients(outcome[2]),
                             run.traj.rotation)
        outcome = with_checks(outcome, checks)
        failed = [c for c in checks if not c.passed]
        if not failed:
            note = (f"; with the path deviation (up to {length(bounds.allowance, units)}, linearized 99 %) "
                    f"the real run keeps its margins ({describe_widening(widen_obstacles, widen_workspace, units)})")
            return run, (outcome[0], outcome[1] + note, *outcome[2:]), bounds.allowance
        ends = [c for c in failed if c.at in (0.0, 1.0)]
        if ends:
            view = "initial" if ends[0].at == 0.0 else "desired"
            return run, ("infeasible", f"at the {view} view the real camera may already break a margin "
                         f"({ends[0].describe()}, with the path deviation, linearized 99 %): no plan moves "
                         "its end points", *outcome[2:]), bounds.allowance
        if attempt == ROUNDS:
            break
        widen_obstacles += GROWTH * shortfall(failed, OBSTACLE_KINDS)
        widen_workspace += GROWTH * shortfall(failed, ("workspace_path",))
        run, outcome = resolve(replace(base, problem=with_allowance(p, widen_obstacles, widen_workspace),
                                       separation=None))
        if outcome[0] != "certified":
            return run, ("infeasible", f"the real path may break a margin ({failed[0].describe()}, with the "
                         "path deviation, linearized 99 %) and no plan was certified with "
                         f"{describe_widening(widen_obstacles, widen_workspace, units)}: {outcome[1]}",
                         *outcome[2:]), bounds.allowance
        bounds = measured(run, outcome, base.est.linearization)
    return run, ("infeasible", f"the real path may break a margin after {ROUNDS} re-plans with wider margins "
                 f"({failed[0].describe()}, with the path deviation, linearized 99 %)", *outcome[2:]), bounds.allowance


def whole_path_allowance(run: Planning, outcome: Outcome, base: Planning,
                         resolve: Callable[[Planning], tuple[Planning, Outcome]], bounds: DeviationBounds
                         ) -> tuple[Planning, Outcome, DeviationBounds]:
    """robust_path: the plan re-made with the obstacle clearance widened by GROWTH times its
    allowance until the plan's own allowance is within it (at most ROUNDS times)."""
    p, units = base.problem, base.est.units
    for _ in range(ROUNDS):
        asked = GROWTH * bounds.allowance
        run, outcome = resolve(replace(base, problem=with_allowance(p, asked), separation=None))
        if outcome[0] != "certified":
            return run, (outcome[0], f"with a path allowance of {length(asked, units)} added to the "
                         f"obstacle clearance (planner.uncertainty: robust_path): {outcome[1]}",
                         *outcome[2:]), bounds
        bounds = measured(run, outcome, base.est.linearization)
        if bounds.allowance <= asked:
            return run, (outcome[0], f"{outcome[1]}; the obstacle clearance includes a path allowance of "
                         f"{length(asked, units)} ({length(bounds.allowance, units)} needed)",
                         *outcome[2:]), bounds
    return run, ("infeasible", f"the path allowance did not settle within {ROUNDS} re-plans "
                 f"(last {length(bounds.allowance, units)}; planner.uncertainty: robust_path)",
                 *outcome[2:]), bounds


def measured(run: Planning, outcome: Outcome, lin: Linearization) -> DeviationBounds:
    """The deviation bounds of the outcome's trajectory."""
    return deviation_bounds(run.problem, lin, run.est.points_D, run.coefficients(outcome[2]), run.traj.rotation)


def with_checks(outcome: Outcome, checks: list[Check]) -> Outcome:
    """The outcome whose verification has the path checks (replacing any earlier ones)."""
    kept = [c for c in outcome[3].checks if c.kind not in PATH_KINDS]
    return (*outcome[:3], Verification(kept + checks))


#: Kinds of the checks made here.
PATH_KINDS = OBSTACLE_KINDS + ("workspace_path",)


def shortfall(failed: list[Check], kinds: tuple[str, ...]) -> float:
    """The largest required - value among the failed checks of the kinds (0 without one)."""
    return max([c.required - c.value for c in failed if c.kind in kinds], default=0.0)


def describe_widening(obstacles: float, workspace: float, units: str) -> str:
    """The margins' widening in words."""
    parts = ([f"the obstacle clearance widened by {length(obstacles, units)}"] if obstacles else []) + (
        [f"the workspace distances widened by {length(workspace, units)}"] if workspace else [])
    return " and ".join(parts) or "as planned"


def length(value: float, units: str) -> str:
    """A length for a reason: millimeters in a metric plan, else problem units."""
    return f"{1e3 * value:.1f} mm" if units == "m" else f"{value:.4g} (problem units)"
