"""Problem -> Plan: estimation, polynomial family, convex steps, verification, conclusion (§3).

A trajectory without free coefficients (degree 1, or a pure rotation) is certified as it is.
Otherwise one convex step (`convex_step`) solves for the free coefficients; with obstacles, the
separating planes (`separation`) are refined step by step from several initial detour sides and
sub-interval counts until a step is certified. The plan is "certified" only when an SDP solved
accurately (`solvers`) and the independent verification of its trajectory passed.
"""

from __future__ import annotations

import time
from dataclasses import asdict

import numpy as np

from vsplan.certificates import normalize
from vsplan.constraints import PolynomialFamily, TrajectoryData
from vsplan.errors import drake_guard
from vsplan.estimation import Estimate, estimate
from vsplan.geometry import aligned_euler_parameters
from vsplan.planner.allowance import solve_with_path_checks
from vsplan.planner.convex_step import solve_step
from vsplan.planner.endpoints import endpoint_failure
from vsplan.planner.families import (constraint_families, fixed_trajectory_families, scaled_problems,
                                     sight_line_families)
from vsplan.planner.occlusion import clear_sides_first, initial_sight_lines, occluding, reaimed_sight_lines
from vsplan.planner.rotation_scp import freed_rotation
from vsplan.planner.separation import (BENDS, OBSTACLE_PIECES, initial_separation,
                                       obstacle_families, reaimed_normals)
from vsplan.planner.solvers import make_solver
from vsplan.planner.state import Outcome, Planning, Step, decreases
from vsplan.plans import Plan
from vsplan.problem import Problem
from vsplan.robust import ROBUST_MODES
from vsplan.trajectory import TranslationFamily, line_decision_vector, linear_rotation_coefficients
from vsplan.verification import Verification


@drake_guard("planning")
def plan(problem: Problem) -> Plan:
    """Plan a certified camera trajectory for a validated problem.

    Returns:
        A Plan whose status is "certified" only if an SDP solved accurately and the independent
        verification of the extracted trajectory passed; "ambiguous" when the data fit several
        distinct poses within the noise (unless planner.on_ambiguity is "best"); "infeasible" when no trajectory of the
        family was found (the reason names a constraint); "error" when the solver failed or
        stopped at the time limit (`planner.time_limit_s`).

    Raises:
        VsplanError: the data cannot be planned from (degenerate estimation, solver unavailable),
            or Drake stopped on an internal check (its DRAKE_DEMAND ends as SystemExit, never
            let out of vsplan).
    """
    start = time.perf_counter()
    base = start_planning(problem)
    refuse = base.est.ambiguity is not None and problem.planner.on_ambiguity == "refuse"
    if refuse:
        x_line = line_decision_vector(base.family)
        run, outcome = base, ("ambiguous", f"{base.est.ambiguity}: nothing is certified (planner."
                              "on_ambiguity: best plans for the best-fitting pose)", x_line, base.check(x_line))
    else:
        run, outcome, allowance = solve_with_path_checks(base, solve)
    if base.est.ambiguity is not None and not refuse:
        outcome = (outcome[0], "planned for the best-fitting of several poses (planner.on_ambiguity: "
                   f"best; {base.est.ambiguity}): {outcome[1]}", *outcome[2:])
    return make_plan(run, problem, *outcome, time.perf_counter() - start,
                     None if refuse else allowance)


def solve(run: Planning) -> tuple[Planning, Outcome]:
    """The outcome of a run's problem: infeasible at an end point, the fixed trajectory's
    certificate or the convex steps, then the rotation freed when asked (rotation_scp)."""
    failure = endpoint_failure(run.problem, run.est, run.traj)
    if failure is not None:
        x_line = line_decision_vector(run.family)
        outcome = "infeasible", failure, x_line, run.check(x_line)
    elif run.family.n_free == 0:
        outcome = certify_fixed(run)
    else:
        outcome = optimize(run)
    if run.problem.planner.rotation_degree != 1 and failure is None:
        run, outcome = freed_rotation(run, outcome)
    return run, outcome


def start_planning(problem: Problem) -> Planning:
    """The run state of a problem: its solver (with the time limit), the estimate and the
    trajectory family (degree 1 for a pure rotation)."""
    start = time.perf_counter()
    solver = make_solver(problem.planner.solver, problem.planner.time_limit_s)
    est = estimate(problem)
    run = Planning(problem, est, *trajectory_family(problem, est), solver)
    run.timer.estimate = time.perf_counter() - start
    return run


def trajectory_family(problem: Problem, est: Estimate) -> tuple[TranslationFamily, TrajectoryData]:
    """The translation family from t_ini to t_des = 0 (eq. 25) and the rotation from R_ini to I
    (eq. 26, gamma = 1)."""
    xi_ini, xi_des = aligned_euler_parameters(est.R_ini, np.eye(3))
    degree = 1 if est.method == "rotation" else problem.planner.translation_degree
    family = TranslationFamily(est.t_ini, np.zeros(3), degree)
    C0, M = family.basis()
    return family, TrajectoryData(C0, M, linear_rotation_coefficients(xi_ini, xi_des))


def fixed_families(run: Planning) -> list[PolynomialFamily]:
    """Visibility, depth and workspace families (they do not change between convex steps)."""
    return [normalize(f) for f in constraint_families(run.problem, run.est, run.traj) if len(f)]


def certify_fixed(run: Planning) -> Outcome:
    """A trajectory without free coefficients (degree 1, or a pure rotation): certify each
    constraint polynomial as it is, obstacles included (their exact distance polynomials)."""
    step = solve_step(run, fixed_trajectory_families(run.problem, run.est, run.traj), np.zeros(0))
    if step.certified or step.status == "error":
        return conclude(run, step)
    verification = run.check(np.zeros(0))
    return ("infeasible", "the fixed trajectory (no free coefficients) violates "
            + first_failure(verification), np.zeros(0), verification)


def optimize(run: Planning) -> Outcome:
    """Solve the convex program; with obstacles, refine separating planes step by step from
    each initial separation (finer sub-intervals, other detour sides) until one is certified."""
    fixed = fixed_families(run)
    if not run.problem.obstacles:
        return conclude(run, solve_step(run, fixed, np.zeros(run.family.n_free)))
    last = None
    for pieces in OBSTACLE_PIECES:
        sides = [s for s in (initial_separation(run, pieces, bend) for bend in range(BENDS)) if s is not None]
        for separation in clear_sides_first(run.problem, run.family, run.est.points_D, sides):
            best, last = refine(run, fixed, *separation)
            if best is not None or last.timed_out:
                return conclude(run, best or last)
    return conclude(run, last)


def refine(run: Planning, fixed: list[PolynomialFamily], normals: list[np.ndarray],
           breaks: list[np.ndarray]) -> tuple[Step | None, Step]:
    """Sequential convex steps from one initial set of separating planes.

    Returns:
        (best certified step or None, last step solved).
    """
    best, last = None, None
    x_ref = np.zeros(run.family.n_free)
    points, sight = run.est.points_D, None
    if occluding(run.problem):  # the sight lines' planes are aimed at the camera's own detour
        last = solve_step(run, fixed + obstacle_families(run, normals, breaks), x_ref, verified=False)
        if last.status != "solved":
            return None, last
        x_ref, sight = last.x, initial_sight_lines(
            [q for _, q, _ in scaled_problems(run.problem, run.est)], points, run.coefficients(last.x), breaks)
    for _ in range(run.problem.planner.max_iterations):
        last = solve_step(run, fixed + obstacle_families(run, normals, breaks)
                          + sight_line_families(run.problem, run.est, run.traj, sight), x_ref,
                          warm=None if last is None else last.active)
        if not last.certified:
            break
        improved = best is None or decreases(last.cost, best.cost)
        if best is None or last.cost <= best.cost:
            best, run.separation = last, (normals, breaks, sight)
        if not improved or run.problem.planner.objective == "feasibility":
            break
        x_ref = last.x
        sight = reaimed_sight_lines([q for _, q, _ in scaled_problems(run.problem, run.est)], run.traj,
                                    points, last.x, sight)
        normals = reaimed_normals(run, last.x, normals, breaks)
    return best, last


def conclude(run: Planning, step: Step) -> Outcome:
    """The run's status and reason from its concluding step. When nothing was certified, the
    plan carries the straight line and its checks (the reason names what it violates)."""
    family = run.family
    if step.status == "solved" and step.verification is None:  # an aim step: checked before judging
        step.verification = run.check(step.x)
    if step.certified:
        run.certificates = step.certificates
        return ("certified", f"every constraint has a certificate ({step.certificates['sos']} SOS from "
                f"the SDP, {step.certificates['bernstein']} Bernstein) and the independent check "
                f"passed (translation degree {family.degree}, {run.steps} convex "
                f"program{'s' * (run.steps != 1)})", step.x, step.verification)
    x_line = line_decision_vector(family)
    line = run.check(x_line)
    if step.status == "solved":
        return ("error", "the solver's solution failed the independent check: "
                + first_failure(step.verification), step.x, step.verification)
    if step.timed_out:
        return ("error", f"the solver stopped at the time limit of {run.solver.time_limit_s:g} s "
                f"(planner.time_limit_s; {step.detail}): nothing is certified", x_line, line)
    if step.status == "error":
        return "error", f"solver failed: {step.detail}", x_line, line
    hint = f"; the straight line violates {first_failure(line)}" if not line.passed else ""
    return ("infeasible", f"no trajectory of translation degree {family.degree} was certified "
            f"({step.detail}){hint}", x_line, line)


def first_failure(v: Verification) -> str:
    """The first failed check, described (or "nothing")."""
    failures = v.failures()
    return failures[0].describe() if failures else "nothing"


#: What a certificate takes as exact (certificate_assumptions): K_hat (robust modes without a
#: calibration box), the estimate (nominal), the rotation (zero parallax: no error model).
K_HAT_AS_GIVEN = ("K_hat is taken as exact: no calibration_uncertainty is declared, so the "
                  "certificate (and the path checks, where they apply) cover the image noise "
                  "(noise_px) but not an error of K_hat; declare calibration_uncertainty "
                  "{focal_rel, principal_px} for a rough K_hat")
ESTIMATE_AS_TRUE = ("the estimate is taken as the true geometry (planner.uncertainty: nominal): the "
                    "certificate holds for the estimated pose and points, and neither the image noise "
                    "nor an error of K_hat is in its margins")
ROTATION_AS_TRUE = ("the estimated rotation is taken as exact (zero parallax: no error model): the "
                    "certificate holds for it, and neither the image noise nor an error of K_hat is in "
                    "the image margins")


def certificate_assumptions(p: Problem, est: Estimate) -> list[str]:
    """What the certificate takes as exact, in words: the estimate itself (nominal, or an estimate
    without an error model: zero parallax), K_hat (robust modes without a calibration box), or
    nothing."""
    if p.planner.uncertainty not in ROBUST_MODES:
        return [ESTIMATE_AS_TRUE]
    if est.linearization is None:
        return [ROTATION_AS_TRUE]
    return [] if any(p.calibration_uncertainty) else [K_HAT_AS_GIVEN]


def make_plan(run: Planning, p: Problem, status: str, reason: str, x: np.ndarray,
              verification: Verification, total: float, allowance: float | None = None) -> Plan:
    """The Plan of a run of the problem p (as the user gave it: a robust_path run's own problem
    has its clearance widened): trajectory of x, its checks and margins, estimate (with the
    path allowance), timings, solver."""
    est = run.est
    return Plan(
        status=status, reason=reason, translation=run.coefficients(x), rotation=run.traj.rotation,
        points_D=est.points_D, K_hat=p.intrinsics, image_size=p.image_size,
        points_initial=p.points_initial, points_desired=p.points_desired, units=est.units,
        estimation={"method": est.method, "reason": est.reason,
                    "assumptions": est.assumptions + certificate_assumptions(p, est),
                    "warnings": list(est.warnings), "t_ini": est.t_ini.tolist(),
                    "xi_ini": aligned_euler_parameters(est.R_ini, np.eye(3))[0].tolist(),
                    "reprojection_rms_px": est.reprojection_rms_px,
                    "homography_rms_px": est.homography_rms_px,
                    "uncertainty": est.uncertainty.to_dict() | {"path_allowance": allowance}},
        margins=verification.margins(),
        checks=[c.to_dict() for c in verification.checks],
        timings_ms=run.timer.as_ms(total),
        solver={"name": p.planner.solver, "steps": run.steps, "certificates": run.certificates},
        planner=asdict(p.planner) | {"translation_degree": run.family.degree,
                                     "rotation_degree": run.traj.rotation.shape[0] - 1},
        problem=p.to_dict(),
    )
