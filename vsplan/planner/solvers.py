"""The SDP solvers: how each is made (with the planner's time limit) and how its result is read.

The reading is an explicit table per solver, in the style of cvxpy's status maps: the solver's
own status (Clarabel's `status`, SCS's `scs_status`, CSDP's `return_code`, MOSEK's
`solution_status`, as Drake reports them in the solver details) -> what it means for the
planner. Only ACCURATE can lead to a certificate; inaccurate solutions are never certified.
A solve that stops at the time limit is an error naming the limit.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

from pydrake.solvers import (ClarabelSolver, CsdpSolver, MathematicalProgram,
                             MathematicalProgramResult, MosekSolver, ScsSolver, SolverOptions)

from vsplan.errors import VsplanError

#: What a solver's own status means for the planner.
ACCURATE = "accurate"
INACCURATE = "inaccurate"
INFEASIBLE = "infeasible"
TIME_LIMIT = "time limit"
FAILED = "failed"


@dataclass(frozen=True)
class SolverEntry:
    """How to make one solver and read its result.

    Attributes:
        make: the Drake solver class.
        time_limit_option: the solver's own option for a wall-time limit in seconds (None: the
            solver has none, as CSDP).
        status_field: attribute of the solver details that holds the solver's own status.
        statuses: the solver's own status -> ACCURATE, INACCURATE, INFEASIBLE, TIME_LIMIT or
            FAILED; a status missing from the table reads as FAILED.
    """

    make: type
    time_limit_option: str | None
    status_field: str
    statuses: dict


SOLVER_TABLE = {
    "clarabel": SolverEntry(ClarabelSolver, "time_limit", "status", {
        "Solved": ACCURATE, "AlmostSolved": INACCURATE,
        "PrimalInfeasible": INFEASIBLE, "DualInfeasible": INFEASIBLE,
        "AlmostPrimalInfeasible": INACCURATE, "AlmostDualInfeasible": INACCURATE,
        "MaxTime": TIME_LIMIT, "MaxIterations": FAILED, "NumericalError": FAILED,
        "InsufficientProgress": FAILED}),
    # SCS 3: 1 solved, 2 solved inaccurate, -1 unbounded, -2 infeasible, -6 / -7 their
    # inaccurate forms, 0 unfinished, -3 indeterminate, -4 failed, -5 interrupted.
    "scs": SolverEntry(ScsSolver, "time_limit_secs", "scs_status", {
        1: ACCURATE, 2: INACCURATE, -2: INFEASIBLE, -1: INFEASIBLE, -7: INACCURATE,
        -6: INACCURATE, 0: FAILED, -3: FAILED, -4: FAILED, -5: FAILED}),
    # CSDP: 0 success, 1 primal infeasible, 2 dual infeasible, 3 partial success, 4 iteration
    # limit, 5-9 stuck or numerical trouble. CSDP has no time-limit option.
    "csdp": SolverEntry(CsdpSolver, None, "return_code", {
        0: ACCURATE, 1: INFEASIBLE, 2: INFEASIBLE, 3: INACCURATE, 4: FAILED, 5: FAILED,
        6: FAILED, 7: FAILED, 8: FAILED, 9: FAILED}),
    # MOSEK solution status: 1 optimal, 2-4 feasible but not optimal, 5 / 6 certificates of
    # primal / dual infeasibility, 0 unknown (e.g. stopped at MSK_DPAR_OPTIMIZER_MAX_TIME).
    "mosek": SolverEntry(MosekSolver, "MSK_DPAR_OPTIMIZER_MAX_TIME", "solution_status", {
        1: ACCURATE, 2: INACCURATE, 3: INACCURATE, 4: INACCURATE, 5: INFEASIBLE,
        6: INFEASIBLE, 0: FAILED}),
}


@dataclass
class Solver:
    """A Drake solver with the planner's options (the time limit).

    Attributes:
        name: the planner's solver name ("clarabel", "scs", "csdp" or "mosek").
        solver: the Drake solver instance.
        options: its SolverOptions.
        time_limit_s: wall-time limit of every solve, seconds (not enforced by CSDP).
    """

    name: str
    solver: object
    options: SolverOptions
    time_limit_s: float

    def solve(self, prog: MathematicalProgram) -> tuple[MathematicalProgramResult, float]:
        """Solve the program; returns the result and the wall time of the solve, seconds."""
        t0 = time.perf_counter()
        result = self.solver.Solve(prog, None, self.options)
        return result, time.perf_counter() - t0


def make_solver(name: str, time_limit_s: float) -> Solver:
    """The named solver with its own time-limit option set to time_limit_s seconds.

    Raises:
        VsplanError: the solver is not in this Drake build, or MOSEK has no licence.
    """
    entry = SOLVER_TABLE[name]
    solver = entry.make()
    if not solver.available():
        raise VsplanError(f"solver '{name}' is not available in this Drake build")
    if not solver.enabled():
        raise VsplanError(f"solver '{name}' is not enabled (MOSEK needs a licence: set MOSEKLM_LICENSE_FILE)")
    options = SolverOptions()
    if entry.time_limit_option is not None:
        options.SetOption(solver.solver_id(), entry.time_limit_option, float(time_limit_s))
    return Solver(name, solver, options, time_limit_s)


def verdict(name: str, own_status) -> str:
    """What a solver's own status means: ACCURATE, INACCURATE, INFEASIBLE, TIME_LIMIT or FAILED."""
    return SOLVER_TABLE[name].statuses.get(own_status, FAILED)


def read_result(result: MathematicalProgramResult, elapsed_s: float, time_limit_s: float
                ) -> tuple[str, str, bool]:
    """The planner's reading of a solve: (status, detail, timed_out).

    status is "solved" (accurate: may lead to a certificate), "infeasible" or "error". A solve
    that is not accurate and took at least the time limit (or says so itself) is an error with
    timed_out set.
    """
    name = result.get_solver_id().name().lower()
    entry = SOLVER_TABLE[name]
    own = getattr(result.get_solver_details(), entry.status_field)
    meaning = verdict(name, own)
    label = f"{result.get_solver_id().name()}: {own}"
    if meaning == ACCURATE and not result.is_success():
        meaning = FAILED
    if meaning != ACCURATE and (meaning == TIME_LIMIT or elapsed_s >= time_limit_s):
        return "error", label, True
    if meaning == ACCURATE:
        return "solved", label, False
    if meaning == INFEASIBLE:
        return "infeasible", f"{label} ({result.get_solution_result().name})", False
    why = " (inaccurate solutions are never certified)" if meaning == INACCURATE else ""
    return "error", f"{label}{why}", False
