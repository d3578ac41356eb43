"""The path deviation of a certified plan (vsplan.path_deviation) in the robust modes: its
checks (vsplan.path_checks) added to the plan's, and the plan re-made with wider margins until
they pass.

- `robust`: the real run's obstacle, sight-line, workspace, depth and viewing-angle margins with
  the deviation are checked along the path. When one falls short, the plan is re-made with that
  margin (the camera's obstacle clearance, the sight lines' clearance, the workspace distances,
  min_depth) widened by what the plan already keeps beyond it on its exact check, plus GROWTH
  times the shortfall plus MIN_WIDENING (so that the plan must move), or the viewing limits
  lowered mid-path by what `viewing_lowering` asks, at most ROUNDS times; a shortfall at an end
  point is refused at once (no plan moves it), and a plan that still falls short is not
  certified: the reason names the margin.
- `robust_path`: the obstacle clearance is widened by the whole path allowance (the largest
  deviation bound) until the plan's own allowance is within it; the checks are added as well.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace

import numpy as np

from vsplan.estimation.uncertainty import Linearization
from vsplan.path_checks import EXACT_KIND, NEGLIGIBLE, PATH_KINDS, path_checks, path_checks_apply
from vsplan.path_deviation import DeviationBounds, deviation_bounds
from vsplan.planner.endpoints import endpoint_failure
from vsplan.planner.state import Outcome, Planning
from vsplan.polynomials import evaluate
from vsplan.trajectory import line_decision_vector
from vsplan.robust import with_allowance
from vsplan.verification import Check, Verification, verify
from vsplan.viewing import angle_deg, lowering_profile, trajectory_ends, viewing_limits

#: Re-plans tried with the widened margins.
ROUNDS = 3
#: Margins are widened by this times the shortfall (or allowance) last measured (the new path moves).
GROWTH = 1.1
#: The least widening of a margin that falls short, problem units (1 mm in meters): a plan that
#: rides its widened margin must not fall short again by the solver's round-off.
MIN_WIDENING = 1e-3
#: The least lowering of the viewing limit that falls short, degrees.
MIN_WIDENING_DEG = 0.1


def solve_with_path_checks(base: Planning, solve: Callable[[Planning], tuple[Planning, Outcome]]
                           ) -> tuple[Planning, Outcome, float | None]:
    """(run, outcome, allowance): `solve` of the base run and, in the robust modes, its path
    checks (`path_allowance_step`). With `robust` the first plan is made with the camera's
    clearance already widened by what the straight line predicts (`predicted_widening`), which
    spares most plans a re-plan; when that plan is not certified, the base is solved as it is."""
    predicted = predicted_widening(base)
    if predicted > 0.0:
        run, outcome = solve(replace(base, problem=with_allowance(base.problem, predicted), separation=None))
        if outcome[0] == "certified":
            return path_allowance_step(run, outcome, base, solve, predicted)
    run, outcome = solve(base)
    return path_allowance_step(run, outcome, base, solve)


def predicted_widening(base: Planning) -> float:
    """The camera clearance the path deviation is expected to need (`robust`, obstacles): for
    each sphere that the straight line passes closer than its clearance plus the bound of ||d||
    where it comes closest, that bound; the largest, or 0 (problem units)."""
    p, lin = base.problem, base.est.linearization
    if (p.planner.uncertainty != "robust" or not p.obstacles or not path_checks_apply(p, lin)
            or base.family.n_free == 0):
        return 0.0
    line = base.coefficients(line_decision_vector(base.family))
    bounds = deviation_bounds(p, lin, base.est.points_D, line, base.traj.rotation)
    t = evaluate(line, bounds.a)
    widening = 0.0
    for ob in p.obstacles:
        distance = np.linalg.norm(t - np.asarray(ob.center), axis=1)
        i = int(np.argmin(distance))
        if distance[i] - ob.radius - p.planner.obstacle_clearance < bounds.bounds[i, 0]:
            widening = max(widening, float(bounds.bounds[i, 0]))
    return widening if widening >= NEGLIGIBLE else 0.0


def path_allowance_step(run: Planning, outcome: Outcome, base: Planning,
                        resolve: Callable[[Planning], tuple[Planning, Outcome]], widened: float = 0.0
                        ) -> tuple[Planning, Outcome, float | None]:
    """(run, outcome, allowance) of a plan in a robust mode with obstacles or a workspace: the
    outcome's verification with the path checks, the plan re-made by `resolve` from `base`
    with wider margins when they fall short (module docstring), and the path allowance (None
    when nothing metric is uncertain or the plan is not certified). `widened`: the camera's
    clearance the outcome was already planned with beyond the base's."""
    p = base.problem
    lin = base.est.linearization
    if outcome[0] != "certified" or not path_checks_apply(p, lin):
        return run, outcome, None
    bounds = measured(run, outcome, lin)
    if bounds.largest < NEGLIGIBLE:
        return run, on_users_problem(base, run, outcome), 0.0
    widen = {kind: 0.0 for kind in PATH_KINDS} | {"obstacle_path": widened}
    if p.planner.uncertainty == "robust_path" and p.obstacles:
        run, outcome, bounds, asked = whole_path_allowance(run, outcome, base, resolve, bounds)
        if outcome[0] != "certified":
            return run, on_users_problem(base, run, outcome), bounds.allowance
        widen |= {"obstacle_path": asked, "occlusion_path": asked}
    run, outcome, allowance = checked_along_path(run, outcome, base, resolve, bounds, widen)
    return run, on_users_problem(base, run, outcome), allowance


def on_users_problem(base: Planning, run: Planning, outcome: Outcome) -> Outcome:
    """The outcome with its exact checks evaluated on the problem as the user gave it (a re-plan
    with wider margins records them against its own; the slack of a widened workspace differs),
    its path checks kept: what `vsplan verify` recomputes from the plan file."""
    if run.problem is base.problem:
        return outcome
    exact = verify(base.problem, run.est.points_D, run.coefficients(outcome[2]), run.traj.rotation,
                   run.est.uncertainty)
    return (*outcome[:3], Verification(exact.checks + [c for c in outcome[3].checks if c.kind in PATH_KINDS]))


def checked_along_path(run: Planning, outcome: Outcome, base: Planning,
                       resolve: Callable[[Planning], tuple[Planning, Outcome]], bounds: DeviationBounds,
                       widen: dict) -> tuple[Planning, Outcome, float]:
    """The outcome with the path checks; while one fails, the plan re-made with each margin that
    falls short widened (module docstring) beyond `widen`, the widening it was planned with."""
    p, units = base.problem, base.est.units
    for attempt in range(ROUNDS + 1):
        checks = path_checks(p, base.est.uncertainty, bounds, run.est.points_D, run.coefficients(outcome[2]),
                             run.traj.rotation)
        outcome = with_checks(outcome, checks)
        failed = [c for c in checks if not c.passed]
        if not failed:
            note = (f"; with the path deviation (up to {length(bounds.allowance, units)}, linearized 99 %) "
                    f"the real run keeps its margins ({describe_widening(widen, units)})")
            return run, (outcome[0], outcome[1] + note, *outcome[2:]), bounds.allowance
        ends = [c for c in failed if c.at in (0.0, 1.0)]
        if ends:
            view = "initial" if ends[0].at == 0.0 else "desired"
            return run, ("infeasible", f"at the {view} view the real camera may already break a margin "
                         f"({ends[0].describe()}, linearized 99 %): no plan moves "
                         "its end points", *outcome[2:]), bounds.allowance
        if attempt == ROUNDS:
            break
        wanted = dict(widen)
        for kind in PATH_KINDS:
            missing = shortfall(failed, kind)
            if kind == "viewing_path" and missing > 0:
                wanted[kind] += viewing_lowering(run, outcome, failed, widen[kind])
            elif missing > 0:  # beyond what the plan already keeps, so that it must move
                wanted[kind] += exact_slack(outcome[3], failed, kind) + GROWTH * missing + MIN_WIDENING
        widen = within_end_points(base, widen, wanted)
        if widen is None:
            return run, ("infeasible", f"the real path may break a margin ({failed[0].describe()}, linearized "
                         "99 %), and the end views leave no room to widen it", *outcome[2:]), bounds.allowance
        run, outcome = resolve(replace(base, problem=widened_problem(p, widen), separation=None))
        if outcome[0] != "certified":
            return run, ("infeasible", f"the real path may break a margin ({failed[0].describe()}, "
                         "linearized 99 %) and no plan was certified with "
                         f"{describe_widening(widen, units)}: {outcome[1]}",
                         *outcome[2:]), bounds.allowance
        bounds = measured(run, outcome, base.est.linearization)
    return run, ("infeasible", f"the real path may break a margin after {ROUNDS} re-plans with wider margins "
                 f"({failed[0].describe()}, linearized 99 %)", *outcome[2:]), bounds.allowance


def widened_problem(problem, widen: dict):
    """The problem with each margin widened by its entry of `widen` (problem units; the viewing
    limit's in degrees)."""
    return with_allowance(problem, widen["obstacle_path"], widen["workspace_path"], widen["occlusion_path"],
                          widen["depth_path"], widen["viewing_path"])


#: Bisection steps that fit a widening within what the end views keep.
END_BISECTIONS = 8


def within_end_points(base: Planning, current: dict, wanted: dict) -> dict | None:
    """The widening `wanted`, each margin's increase over `current` cut back (by bisection)
    until the end views still meet it (vsplan.planner.endpoints: an end view that fails a
    margin makes every re-plan infeasible); None when no margin that falls short can grow."""
    def fits(widen):
        return endpoint_failure(widened_problem(base.problem, widen), base.est, base.traj) is None

    def grown(kind, fraction):
        return current | {kind: current[kind] + fraction * (wanted[kind] - current[kind])}

    out = dict(current)
    for kind in (k for k in PATH_KINDS if wanted[k] > current[k]):
        fraction = 1.0
        if not fits(grown(kind, 1.0)):
            lo, hi = 0.0, 1.0
            for _ in range(END_BISECTIONS):
                mid = 0.5 * (lo + hi)
                lo, hi = (mid, hi) if fits(grown(kind, mid)) else (lo, mid)
            fraction = lo
        out[kind] = grown(kind, fraction)[kind]
    return None if out == current or not fits(out) else out


def whole_path_allowance(run: Planning, outcome: Outcome, base: Planning,
                         resolve: Callable[[Planning], tuple[Planning, Outcome]], bounds: DeviationBounds
                         ) -> tuple[Planning, Outcome, DeviationBounds, float]:
    """robust_path: the plan re-made with the obstacle and sight-line clearances widened by
    GROWTH times its allowance until the plan's own allowance is within it (at most ROUNDS
    times); also the widening last asked."""
    p, units = base.problem, base.est.units
    for _ in range(ROUNDS):
        asked = GROWTH * bounds.allowance
        run, outcome = resolve(replace(base, problem=with_allowance(p, asked, sight=asked), separation=None))
        if outcome[0] != "certified":
            return run, (outcome[0], f"with a path allowance of {length(asked, units)} added to the "
                         f"obstacle clearance (planner.uncertainty: robust_path): {outcome[1]}",
                         *outcome[2:]), bounds, asked
        bounds = measured(run, outcome, base.est.linearization)
        if bounds.allowance <= asked:
            return run, (outcome[0], f"{outcome[1]}; the obstacle clearance includes a path allowance of "
                         f"{length(asked, units)} ({length(bounds.allowance, units)} needed)",
                         *outcome[2:]), bounds, asked
    return run, ("infeasible", f"the path allowance did not settle within {ROUNDS} re-plans "
                 f"(last {length(bounds.allowance, units)}; planner.uncertainty: robust_path)",
                 *outcome[2:]), bounds, asked


def measured(run: Planning, outcome: Outcome, lin: Linearization) -> DeviationBounds:
    """The deviation bounds of the outcome's trajectory."""
    return deviation_bounds(run.problem, lin, run.est.points_D, run.coefficients(outcome[2]), run.traj.rotation)


def with_checks(outcome: Outcome, checks: list[Check]) -> Outcome:
    """The outcome whose verification has the path checks (replacing any earlier ones)."""
    kept = [c for c in outcome[3].checks if c.kind not in PATH_KINDS]
    return (*outcome[:3], Verification(kept + checks))


def viewing_lowering(run: Planning, outcome: Outcome, failed: list[Check], lowering: float) -> float:
    """The further mid-path lowering of the viewing limits (degrees, vsplan.robust.with_allowance)
    that each failed viewing-angle path check asks: at its abscissa a, the planned angle's slack
    to its limit (as lowered so far) plus GROWTH times the shortfall plus MIN_WIDENING_DEG,
    divided by the lowering's profile 4 a (1 - a) there; the largest, at most what brings the
    limit to 0 deg half way."""
    C = run.coefficients(outcome[2])
    limits = {i: (q, n, limit) for i, q, n, limit in viewing_limits(run.problem, run.est.points_D, trajectory_ends(C))}
    asked = []
    for check in (c for c in failed if c.kind == "viewing_path" and c.index in limits):
        q, n, limit = limits[check.index]
        profile = lowering_profile(check.at)
        slack = max(limit - lowering * profile - float(angle_deg(evaluate(C, check.at) - q, n)), 0.0)
        asked.append((slack + GROWTH * (check.required - check.value) + MIN_WIDENING_DEG) / max(profile, 1e-3))
    # at most down to 0 deg half way (the profile's peak)
    return min(max(asked, default=MIN_WIDENING_DEG), max(run.problem.viewing_angle.max_deg - lowering, 0.0))


def exact_slack(verification: Verification, failed: list[Check], kind: str) -> float:
    """How much more than its (widened) requirement the plan keeps, on the exact checks of the
    sphere or half-space of each failed path check of the kind (the tightest of them), the
    largest over those (0 without one)."""
    slacks = []
    for check in (c for c in failed if c.kind == kind):
        same = [c.value - c.required for c in verification.checks
                if c.kind == EXACT_KIND[kind] and c.index == check.index]
        slacks.append(max(min(same), 0.0) if same else 0.0)
    return max(slacks, default=0.0)


def shortfall(failed: list[Check], kind: str) -> float:
    """The largest required - value among the failed checks of the kind (0 without one)."""
    return max([c.required - c.value for c in failed if c.kind == kind], default=0.0)


#: The margin each kind widens, in words.
MARGIN_NAMES = {"obstacle_path": "the obstacle clearance", "occlusion_path": "the sight-line clearance",
                "workspace_path": "the workspace distances", "depth_path": "min_depth",
                "viewing_path": "the viewing limits"}


def describe_widening(widen: dict, units: str) -> str:
    """The margins' widening in words."""
    parts = [f"{MARGIN_NAMES[kind]} lowered mid-path by up to {value:.2f} deg" if kind == "viewing_path" else
             f"{MARGIN_NAMES[kind]} {'raised' if kind == 'depth_path' else 'widened'} by {length(value, units)}"
             for kind, value in widen.items() if value]
    return " and ".join(parts) or "as planned"


def length(value: float, units: str) -> str:
    """A length for a reason: millimeters in a metric plan, else problem units."""
    return f"{1e3 * value:.1f} mm" if units == "m" else f"{value:.4g} (problem units)"
