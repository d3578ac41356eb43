"""The solver table read against real solves: tiny programs with known answers in Clarabel, SCS
and CSDP (all in the Drake wheel), and the entries for statuses that must never certify."""

import pytest
from pydrake.solvers import MathematicalProgram, SolverOptions

from vsplan.planner.solvers import (ACCURATE, FAILED, INACCURATE, INFEASIBLE, SOLVER_TABLE,
                                    TIME_LIMIT, make_solver, read_result, verdict)

SOLVERS = ["clarabel", "scs", "csdp"]


def small_sdp(feasible: bool, n: int = 2) -> MathematicalProgram:
    """min X01 over n x n PSD X with trace 1 (optimum -1/2), or that plus X00 <= -1/2 (infeasible)."""
    prog = MathematicalProgram()
    X = prog.NewSymmetricContinuousVariables(n, "X")
    prog.AddPositiveSemidefiniteConstraint(X)
    prog.AddLinearConstraint(sum(X[i, i] for i in range(n)) == 1)
    if not feasible:
        prog.AddLinearConstraint(X[0, 0] <= -0.5)
    prog.AddLinearCost(X[0, 1])
    return prog


@pytest.mark.parametrize("name", SOLVERS)
def test_a_feasible_program_reads_as_solved(name):
    solver = make_solver(name, 60.0)
    result, elapsed = solver.solve(small_sdp(feasible=True))
    assert read_result(result, elapsed, solver.time_limit_s) == ("solved", result_label(result), False)
    assert result.get_optimal_cost() == pytest.approx(-0.5, abs=1e-5)


@pytest.mark.parametrize("name", SOLVERS)
def test_an_infeasible_program_reads_as_infeasible(name):
    solver = make_solver(name, 60.0)
    result, elapsed = solver.solve(small_sdp(feasible=False))
    status, detail, timed_out = read_result(result, elapsed, solver.time_limit_s)
    assert (status, timed_out) == ("infeasible", False)
    assert detail.startswith(result_label(result))


def result_label(result) -> str:
    d = result.get_solver_details()
    own = next(getattr(d, f) for f in ("status", "scs_status", "return_code") if hasattr(d, f))
    return f"{result.get_solver_id().name()}: {own}"


def test_an_inaccurate_scs_solution_is_an_error():
    """SCS stopped after a few iterations reports "solved inaccurate" (status 2), which Drake
    counts as a success: the table never certifies it."""
    result = scs_after_five_iterations()
    assert result.get_solver_details().scs_status == 2 and result.is_success()
    assert read_result(result, 0.01, 60.0) == (
        "error", "SCS: 2 (inaccurate solutions are never certified)", False)


def scs_after_five_iterations():
    solver = make_solver("scs", 60.0)
    options = SolverOptions()
    options.SetOption(solver.solver.solver_id(), "max_iters", 5)
    return solver.solver.Solve(small_sdp(feasible=True, n=6), None, options)


def test_a_clarabel_iteration_limit_is_an_error():
    solver = make_solver("clarabel", 60.0)
    options = SolverOptions()
    options.SetOption(solver.solver.solver_id(), "max_iter", 1)
    result = solver.solver.Solve(small_sdp(feasible=True, n=6), None, options)
    assert result.get_solver_details().status == "MaxIterations"
    assert read_result(result, 0.01, 60.0) == ("error", "Clarabel: MaxIterations", False)


def test_a_slow_inaccurate_solve_is_a_time_limit():
    """A solve that is not accurate and took the whole limit is reported as timed out."""
    result = scs_after_five_iterations()
    assert read_result(result, 60.0, 60.0) == ("error", "SCS: 2", True)


@pytest.mark.parametrize("name, own, meaning", [
    ("clarabel", "Solved", ACCURATE), ("clarabel", "AlmostSolved", INACCURATE),
    ("clarabel", "PrimalInfeasible", INFEASIBLE), ("clarabel", "MaxTime", TIME_LIMIT),
    ("clarabel", "NumericalError", FAILED), ("clarabel", "a status never seen", FAILED),
    ("scs", 1, ACCURATE), ("scs", 2, INACCURATE), ("scs", -2, INFEASIBLE), ("scs", -7, INACCURATE),
    ("scs", 0, FAILED), ("csdp", 0, ACCURATE), ("csdp", 1, INFEASIBLE), ("csdp", 3, INACCURATE),
    ("csdp", 4, FAILED), ("mosek", 1, ACCURATE), ("mosek", 2, INACCURATE), ("mosek", 5, INFEASIBLE),
    ("mosek", 0, FAILED)])
def test_table_entries(name, own, meaning):
    assert verdict(name, own) == meaning


def test_only_the_solved_statuses_certify():
    accurate = {name: [s for s, m in entry.statuses.items() if m == ACCURATE]
                for name, entry in SOLVER_TABLE.items()}
    assert accurate == {"clarabel": ["Solved"], "scs": [1], "csdp": [0], "mosek": [1]}


def test_time_limit_goes_to_each_solver_option():
    assert {n: e.time_limit_option for n, e in SOLVER_TABLE.items()} == {
        "clarabel": "time_limit", "scs": "time_limit_secs", "csdp": None,
        "mosek": "MSK_DPAR_OPTIMIZER_MAX_TIME"}
    assert make_solver("scs", 2.5).options.options == {"SCS": {"time_limit_secs": 2.5}}
    assert make_solver("clarabel", 2.5).options.options == {"Clarabel": {"time_limit": 2.5}}
    assert make_solver("csdp", 2.5).options.options == {}  # CSDP has no time limit
