"""One convex step: the SDP of the current constraint families, with an active set.

With gamma = 1 every constraint is affine in the free translation coefficients x, so each step
is one convex SDP. Each constraint polynomial must be non-negative on [0, 1]: either through an
SOS certificate in the SDP (`certificates.add_nonnegative_on_unit_interval`) or through explicit
non-negative Bernstein coefficients (`certificates.bernstein_certified`). Workspace half-spaces at
a given abscissa are linear inequalities; the objective is the path energy (a Lorentz cone).
"""

from __future__ import annotations

import time

import numpy as np
from pydrake.solvers import MathematicalProgram

from vsplan.certificates import add_nonnegative_on_unit_interval, bernstein_certified
from vsplan.constraints import PolynomialFamily, halfspace_polynomial
from vsplan.fileformat import one_line
from vsplan.polynomials import bernstein_coefficients
from vsplan.planner.solvers import read_result
from vsplan.planner.state import BACKOFF_UNITS, Planning, Step
from vsplan.trajectory import path_energy_factor

#: Degree of the Bernstein test for constraints kept outside the SDP (even), and the fraction
#: of its largest Bernstein coefficient that its smallest must exceed at the reference
#: trajectory for a constraint to start outside.
BERNSTEIN_DEGREE = 24
COMFORT = 0.05


def solve_step(run: Planning, families: list[PolynomialFamily], x_ref: np.ndarray,
               objective=None, warm: list[np.ndarray] | None = None, verified: bool = True) -> Step:
    """One convex step, with an active set: every constraint gets a certificate.

    Members whose Bernstein coefficients are comfortably positive at the reference x_ref start
    outside the SDP; after each solve, any outside member without a Bernstein certificate at
    the new solution joins the SDP and the program is solved again. At the end each member has
    either an SOS certificate from the solver or an explicit Bernstein one, and the SDP stays
    small where most constraints are far from active.

    Args:
        run: the planning run (problem, trajectory family, solver, timings).
        families: constraint polynomials, affine in x, each to be non-negative on [0, 1].
        x_ref: decision vector of the reference trajectory that chooses the first active set.
        objective: (prog, x, run) -> cost variable or None, adding the cost and any extra
            constraints (default `add_objective`; the rotation's sequential programs pass theirs).
        warm: the active set of a previous step (`Step.active`): its members start in the SDP
            too, family by family where the family has as many members (a refinement's next
            step: the members that were active stay so, rather than all leaving at once and
            joining again after a program that ignored them).
        verified: check the solution independently (run.check). A step whose solution only
            aims the next one (never a plan) skips it: it then has no verification and is not
            `certified`.
    """
    active = [~comfortable(fam, x_ref) for fam in families]
    for j, mask in enumerate((warm or [])[:len(families)]):
        if mask.shape == active[j].shape:
            active[j] = active[j] | mask
    while True:
        step = solve_program(run, [fam.subset(mask) for fam, mask in zip(families, active)], objective)
        if step.status != "solved":
            return step
        joined = [~mask & ~bernstein_certified(fam.coefficients(step.x), bernstein_degree(fam))
                  for fam, mask in zip(families, active)]
        if not any(j.any() for j in joined):
            break
        active = [mask | j for mask, j in zip(active, joined)]
    step.active = active
    step.certificates = {"sos": int(sum(m.sum() for m in active)),
                         "bernstein": int(sum((~m).sum() for m in active))}
    step.verification = run.check(step.x) if verified else None
    return step


def comfortable(family: PolynomialFamily, x: np.ndarray) -> np.ndarray:
    """(m,) bool: members whose Bernstein coefficients at x all exceed COMFORT times their
    largest one (they start outside the SDP)."""
    b = bernstein_coefficients(family.coefficients(x), bernstein_degree(family), axis=1)
    return b.min(axis=1) >= COMFORT * np.abs(b).max(axis=1)


def bernstein_degree(family: PolynomialFamily) -> int:
    """BERNSTEIN_DEGREE, or the family's own degree rounded up to even when that is higher."""
    return max(BERNSTEIN_DEGREE, family.degree + family.degree % 2)


def solve_program(run: Planning, families: list[PolynomialFamily], objective=None) -> Step:
    """Build and solve one SDP: an SOS certificate for every member of the families, the
    pointwise workspace half-spaces and the objective. Counts the step and times it."""
    t0 = time.perf_counter()
    prog = MathematicalProgram()
    x = prog.NewContinuousVariables(run.traj.n_free, "x")
    for fam in families:
        add_nonnegative_on_unit_interval(prog, x, fam)
    add_pointwise_workspace(prog, x, run)
    cost = (objective or add_objective)(prog, x, run)
    run.timer.build += time.perf_counter() - t0
    if prog.num_vars() == 0:  # nothing to decide or certify by SDP (solvers may crash on it)
        return Step("solved", "no SDP needed", np.zeros(0), 0.0)
    try:
        result, elapsed = run.solver.solve(prog)
    except (SystemExit, RuntimeError) as exc:  # Drake's DRAKE_DEMAND ends as SystemExit
        run.steps += 1
        return Step("error", f"{run.solver.name} failed: {one_line(exc, 200)}")
    run.timer.solve += elapsed
    run.steps += 1
    status, detail, timed_out = read_result(result, elapsed, run.solver.time_limit_s)
    if status != "solved":
        return Step(status, detail, timed_out=timed_out)
    value = float(result.GetSolution(cost)) if cost is not None else 0.0
    return Step(status, detail, result.GetSolution(x), value)


def add_pointwise_workspace(prog: MathematicalProgram, x: np.ndarray, run: Planning) -> None:
    """Workspace half-spaces at a given abscissa a_i (eq. 31): linear inequalities in x. Without
    free coefficients they are plain numbers, checked by the verification."""
    if x.size == 0:
        return
    for h in run.problem.workspace:
        if h.at is None:
            continue
        offset, gain = halfspace_polynomial(run.traj, h.direction, h.origin, h.distance + BACKOFF_UNITS)
        powers = h.at ** np.arange(offset.size)
        row = powers @ gain
        scale = max(np.abs(row).max(initial=0.0), abs(powers @ offset), 1e-12)
        prog.AddLinearConstraint(row[None, :] / scale, [-powers @ offset / scale], [np.inf], x)


def add_objective(prog: MathematicalProgram, x: np.ndarray, run: Planning):
    """Shortest smooth path: minimize s >= sqrt(int_0^1 ||t'(a)||^2 da) (a Lorentz cone).

    Returns:
        The variable s, or None for the feasibility objective (or nothing to decide).
    """
    if run.problem.planner.objective == "feasibility" or x.size == 0:
        return None
    return add_path_length(prog, x, run.family.degree, run.traj.C0, run.traj.M)


def add_path_length(prog: MathematicalProgram, x: np.ndarray, degree: int, C0: np.ndarray,
                    M: np.ndarray, weight: float = 1.0):
    """A variable s >= sqrt(int_0^1 ||c'(a)||^2 da) (a Lorentz cone) with the cost weight * s,
    for the curve c of degree `degree` with stacked coefficients C0 + M x ((degree + 1, dim)
    and ((degree + 1) dim, n_x), row-major), e.g. t(a) (dim 3) or r(a) (dim 4).

    Returns:
        The variable s.
    """
    L = path_energy_factor(degree, C0.shape[1])
    s = prog.NewContinuousVariables(1, "s")[0]
    A = np.zeros((1 + L.shape[0], 1 + x.size))
    A[0, 0] = 1.0
    A[1:, 1:] = L @ M
    b = np.concatenate([[0.0], L @ C0.reshape(-1)])
    prog.AddLorentzConeConstraint(A, b, np.concatenate([[s], x]))
    prog.AddLinearCost([weight], 0.0, [s])
    return s
