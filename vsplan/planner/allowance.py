"""The path allowance of a certified plan (vsplan.path_deviation), and with
`planner.uncertainty: robust_path` the plan re-made with the obstacle clearance widened by it.

The allowance depends on the trajectory, so it is measured on the plan, the plan is re-made with
the clearance widened by GROWTH times it, and measured again, at most ROUNDS times, until the
plan's own allowance is within the one it was certified with.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace

from vsplan.estimation.uncertainty import Linearization
from vsplan.path_deviation import path_allowance
from vsplan.planner.state import Outcome, Planning
from vsplan.robust import ROBUST_MODES, with_allowance

#: Allowances below this are round-off of noise-free data, problem units.
NEGLIGIBLE = 1e-6
#: Re-plans tried with the widened clearance.
ROUNDS = 3
#: The clearance is widened by this times the allowance last measured (the new path moves).
GROWTH = 1.1


def path_allowance_step(run: Planning, outcome: Outcome, base: Planning,
                        resolve: Callable[[Planning], tuple[Planning, Outcome]]
                        ) -> tuple[Planning, Outcome, float | None]:
    """(run, outcome, allowance): the allowance of a certified plan with obstacles (robust
    modes; None otherwise), noted in the reason; with robust_path the plan re-made by
    `resolve` from `base` with the clearance widened until the allowance is covered."""
    p = base.problem
    if outcome[0] != "certified" or not p.obstacles or p.planner.uncertainty not in ROBUST_MODES:
        return run, outcome, None
    est = base.est
    lin = est.linearization
    allowance = measured(run, outcome, lin)
    if allowance < NEGLIGIBLE:
        return run, outcome, 0.0
    if p.planner.uncertainty == "robust":
        note = (f"; beyond the scale range the real path may stray up to {length(allowance, est.units)} "
                "(linearized 99 %, not certified: planner.uncertainty: robust_path adds it to the "
                "obstacle clearance)")
        return run, (outcome[0], outcome[1] + note, *outcome[2:]), allowance
    for _ in range(ROUNDS):
        asked = GROWTH * allowance
        run, outcome = resolve(replace(base, problem=with_allowance(p, asked), separation=None))
        if outcome[0] != "certified":
            return run, (outcome[0], f"with a path allowance of {length(asked, est.units)} added to the "
                         f"obstacle clearance (planner.uncertainty: robust_path): {outcome[1]}",
                         *outcome[2:]), allowance
        allowance = measured(run, outcome, lin)
        if allowance <= asked:
            return run, (outcome[0], f"{outcome[1]}; the obstacle clearance includes a path allowance of "
                         f"{length(asked, est.units)} ({length(allowance, est.units)} needed)",
                         *outcome[2:]), allowance
    return run, ("infeasible", f"the path allowance did not settle within {ROUNDS} re-plans "
                 f"(last {length(allowance, est.units)}; planner.uncertainty: robust_path)",
                 *outcome[2:]), allowance


def measured(run: Planning, outcome: Outcome, lin: Linearization | None) -> float:
    """The path allowance of the outcome's trajectory."""
    return path_allowance(run.problem, lin, run.est.points_D, run.coefficients(outcome[2]), run.traj.rotation)


def length(value: float, units: str) -> str:
    """A length for a reason: millimeters in a metric plan, else problem units."""
    return f"{1e3 * value:.1f} mm" if units == "m" else f"{value:.4g} (problem units)"
