"""Problem -> Plan: estimation, polynomial family, SOS program, solve, verify (paper §3).

With gamma = 1 every constraint is affine in the free translation coefficients x, so each step is
one convex SDP (DESIGN.md). Sphere obstacles are non-convex ("stay outside"): they are handled by
separating half-spaces n_k'(t(a) - c) >= rho, one per sub-interval of a, certified like every
other constraint. Their normals start from the straight line bent around the sphere and are then
re-aimed at the previous solution (sequential convex programming: each step is certified, and a
normal is only re-aimed when the current solution satisfies the new half-space, so the cost never
increases). Sub-intervals are doubled when a first step is infeasible.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass, field

import numpy as np
from pydrake.solvers import (ClarabelSolver, CsdpSolver, MathematicalProgram, MosekSolver,
                             ScsSolver, SolutionResult)

from vsplan.certificates import (add_nonnegative_on_unit_interval, bernstein_certified,
                                 bernstein_matrix, normalize, polynomial_minima)
from vsplan.constraints import (PolynomialFamily, TrajectoryData, depth_polynomials,
                                fixed_obstacle_polynomials, halfspace_polynomial,
                                obstacle_halfspace_polynomials,
                                visibility_polynomials, workspace_polynomials)
from vsplan.errors import VsplanError
from vsplan.estimation import Estimate, estimate
from vsplan.geometry import aligned_euler_parameters
from vsplan.plans import Plan
from vsplan.problem import Problem
from vsplan.trajectory import (TranslationFamily, evaluate, linear_rotation_coefficients,
                               path_energy_matrix)
from vsplan.verification import Verification, verify

#: The SDP asks for slightly more than the user's margins so that the floating-point check of the
#: extracted trajectory passes against the user's own numbers (pixels / problem units).
BACKOFF_PX = 1e-3
BACKOFF_UNITS = 1e-6
#: Degree of the Bernstein test for constraints kept outside the SDP (even), and the fraction
#: of its largest Bernstein coefficient that its smallest must exceed at the reference
#: trajectory for a constraint to start outside.
BERNSTEIN_DEGREE = 24
COMFORT = 0.05
#: Sub-interval counts tried for the separating half-spaces of each obstacle.
OBSTACLE_PIECES = (16, 32)
_SOLVERS = {"clarabel": ClarabelSolver, "scs": ScsSolver, "csdp": CsdpSolver, "mosek": MosekSolver}
_INFEASIBLE = {SolutionResult.kInfeasibleConstraints, SolutionResult.kInfeasibleOrUnbounded,
               SolutionResult.kDualInfeasible}


@dataclass
class _Timer:
    estimate: float = 0.0
    build: float = 0.0
    solve: float = 0.0
    verify: float = 0.0

    def as_ms(self, total: float) -> dict:
        d = {k: 1e3 * v for k, v in asdict(self).items()}
        d["total"] = 1e3 * total
        return d


@dataclass
class _Step:
    """One solved program: status, decision vector, cost and the check of its trajectory."""

    status: str  # "solved", "infeasible" or "error"
    detail: str
    x: np.ndarray | None = None
    cost: float = np.inf
    verification: Verification | None = None
    certificates: dict = field(default_factory=dict)

    @property
    def certified(self) -> bool:
        return self.status == "solved" and self.verification is not None and self.verification.passed


@dataclass
class _Planning:
    """Everything one planning run shares: data, trajectory family, solver and timings."""

    problem: Problem
    est: Estimate
    family: TranslationFamily
    traj: TrajectoryData
    solver: object
    timer: _Timer = field(default_factory=_Timer)
    steps: int = 0
    certificates: dict = field(default_factory=dict)

    def coefficients(self, x: np.ndarray) -> np.ndarray:
        return self.family.coefficients(x)

    def check(self, x: np.ndarray) -> Verification:
        t0 = time.perf_counter()
        v = verify(self.problem, self.est.points_D, self.coefficients(x), self.traj.rotation)
        self.timer.verify += time.perf_counter() - t0
        return v


def plan(problem: Problem) -> Plan:
    """Plan a certified camera trajectory for a validated problem.

    Returns:
        A Plan whose status is "certified" only if an SDP solved accurately and the independent
        verification of the extracted trajectory passed; "infeasible" when no trajectory of the
        family was found (the reason names a constraint); "error" when the solver failed.

    Raises:
        VsplanError: the data cannot be planned from (degenerate estimation, solver unavailable).
    """
    start = time.perf_counter()
    solver = _solver(problem.planner.solver)
    est = estimate(problem)
    run = _Planning(problem, est, *_trajectory_family(problem, est), solver)
    run.timer.estimate = time.perf_counter() - start
    x0 = np.zeros(run.family.n_free)
    failure = _endpoint_failure(problem, est, run.traj)
    if failure is not None:
        status, reason, x, verification = "infeasible", failure, x0, run.check(x0)
    elif run.family.n_free == 0:
        status, reason, x, verification = _certify_fixed(run)
    else:
        status, reason, x, verification = _optimize(run)
    return _make_plan(run, x, status, reason, verification, time.perf_counter() - start)


def _solver(name: str):
    solver = _SOLVERS[name]()
    if not solver.available():
        raise VsplanError(f"solver '{name}' is not available in this Drake build")
    if not solver.enabled():
        raise VsplanError(f"solver '{name}' is not enabled (MOSEK needs a licence: set MOSEKLM_LICENSE_FILE)")
    return solver


def _trajectory_family(problem: Problem, est: Estimate) -> tuple[TranslationFamily, TrajectoryData]:
    xi_ini, xi_des = aligned_euler_parameters(est.R_ini, np.eye(3))
    degree = 1 if est.method == "rotation" else problem.planner.translation_degree
    family = TranslationFamily(est.t_ini, np.zeros(3), degree)
    C0, M = family.basis()
    return family, TrajectoryData(C0, M, linear_rotation_coefficients(xi_ini, xi_des))


def _endpoint_failure(problem: Problem, est: Estimate, traj: TrajectoryData) -> str | None:
    """The first constraint that already fails at a = 0 or a = 1, where the trajectory is fixed."""
    for name, a in (("a = 0 (initial view)", 0.0), ("a = 1 (desired view)", 1.0)):
        failure = _failure_at(problem, est, traj, a)
        if failure:
            return f"{failure} already fails at {name}"
    return None


def _failure_at(problem: Problem, est: Estimate, traj: TrajectoryData, a: float) -> str | None:
    """Compared with the margins the SDP asks for (the user's plus the tiny backoff): at a = 0
    and 1 nothing can move, so a margin met only within the backoff is reported here."""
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
    return None


def _fixed_families(run: _Planning) -> list[PolynomialFamily]:
    """Visibility, depth and workspace families (they do not change between SCP steps)."""
    p, o, est = run.problem, run.problem.planner, run.est
    families = [
        visibility_polynomials(run.traj, p.intrinsics, est.points_D, p.points_initial,
                               p.points_desired, p.screen, o.margin_px + BACKOFF_PX),
        depth_polynomials(run.traj, p.intrinsics, est.points_D, o.min_depth + BACKOFF_UNITS),
        workspace_polynomials(run.traj, list(p.workspace), BACKOFF_UNITS),
    ]
    return [normalize(f) for f in families if len(f)]


def _certify_fixed(run: _Planning) -> tuple[str, str, np.ndarray, Verification]:
    """A trajectory without free coefficients (degree 1, or a pure rotation): certify each
    constraint polynomial as it is, obstacles included (their exact distance polynomials)."""
    o = run.problem.planner
    obstacles = fixed_obstacle_polynomials(run.traj, list(run.problem.obstacles),
                                           o.obstacle_clearance + BACKOFF_UNITS,
                                           np.reshape(o.camera_points, (-1, 3)))
    families = _fixed_families(run) + ([normalize(obstacles)] if len(obstacles) else [])
    step = _solve_step(run, families, np.zeros(0))
    if step.certified:
        return _conclude(run, step)
    verification = run.check(np.zeros(0))
    if step.status == "error":
        return "error", f"solver failed: {step.detail}", np.zeros(0), verification
    return ("infeasible", "the fixed trajectory (no free coefficients) violates "
            + _first_failure(verification), np.zeros(0), verification)


def _optimize(run: _Planning) -> tuple[str, str, np.ndarray, Verification]:
    """Solve the convex program; with obstacles, refine separating planes step by step."""
    fixed = _fixed_families(run)
    if not run.problem.obstacles:
        return _conclude(run, _solve_step(run, fixed, np.zeros(run.family.n_free)))
    best, last = None, None
    for pieces in OBSTACLE_PIECES:
        for bend in range(4):
            separation = _initial_separation(run, pieces, bend)
            best, last = _refine(run, fixed, separation, last)
            if best is not None:
                return _conclude(run, best)
            if separation is None:
                break
    return _conclude(run, last)


def _refine(run: _Planning, fixed: list[PolynomialFamily], separation, last):
    """Sequential convex steps from one initial set of separating planes."""
    if separation is None:
        return None, last
    normals, breaks = separation
    best = None
    x_ref = np.zeros(run.family.n_free)
    for _ in range(run.problem.planner.max_iterations):
        step = _solve_step(run, fixed + _obstacle_families(run, normals, breaks), x_ref)
        last = step
        if not step.certified:
            break
        improved = best is None or step.cost < best.cost - 1e-4 * max(1e-9, abs(best.cost))
        if best is None or step.cost <= best.cost:
            best = step
        if not improved or run.problem.planner.objective == "feasibility":
            break
        x_ref = step.x
        normals = _reaimed_normals(run, step.x, normals, breaks)
    return best, last


def _conclude(run: _Planning, step: _Step) -> tuple[str, str, np.ndarray, Verification]:
    family = run.family
    if step.certified:
        run.certificates = step.certificates
        return ("certified", f"every constraint has a certificate ({step.certificates['sos']} SOS from "
                f"the SDP, {step.certificates['bernstein']} Bernstein) and the independent check "
                f"passed (translation degree {family.degree}, {run.steps} convex "
                f"program{'s' * (run.steps != 1)})", step.x, step.verification)
    x0 = np.zeros(family.n_free)
    line = run.check(x0)
    hint = f"; the straight line violates {_first_failure(line)}" if not line.passed else ""
    if step.status == "infeasible":
        return ("infeasible", f"no trajectory of translation degree {family.degree} was certified "
                f"({step.detail}){hint}", x0, line)
    if step.status == "solved":
        return ("error", "the solver's solution failed the independent check: "
                + _first_failure(step.verification), step.x, step.verification)
    return "error", f"solver failed: {step.detail}", x0, line


def _solve_step(run: _Planning, families: list[PolynomialFamily], x_ref: np.ndarray) -> _Step:
    """One convex step, with an active set: every constraint gets a certificate.

    Members whose Bernstein coefficients are comfortably positive at the reference x_ref start
    outside the SDP; after each solve, any outside member without a Bernstein certificate at
    the new solution joins the SDP and the program is solved again. At the end each member has
    either an SOS certificate from the solver or an explicit Bernstein one
    (`certificates.bernstein_certified`), and the SDP stays small where most constraints are
    far from active.
    """
    active = [~_comfortable(fam, x_ref) for fam in families]
    while True:
        step, xs = _solve_program(run, [fam.subset(mask) for fam, mask in zip(families, active)])
        if step.status != "solved":
            return step
        joined = [~mask & ~bernstein_certified(fam.coefficients(xs), _bernstein_degree(fam))
                  for fam, mask in zip(families, active)]
        if not any(j.any() for j in joined):
            break
        active = [mask | j for mask, j in zip(active, joined)]
    step.certificates = {"sos": int(sum(m.sum() for m in active)),
                         "bernstein": int(sum((~m).sum() for m in active))}
    step.verification = run.check(xs)
    return step


def _comfortable(family: PolynomialFamily, x: np.ndarray) -> np.ndarray:
    """Members whose Bernstein coefficients at x all exceed a fraction of their largest one."""
    degree = _bernstein_degree(family)
    c = np.zeros((len(family), degree + 1))
    c[:, :family.degree + 1] = family.coefficients(x)
    b = c @ bernstein_matrix(degree).T
    return b.min(axis=1) >= COMFORT * np.abs(b).max(axis=1)


def _bernstein_degree(family: PolynomialFamily) -> int:
    """BERNSTEIN_DEGREE, or the family's own degree rounded up to even when that is higher."""
    return max(BERNSTEIN_DEGREE, family.degree + family.degree % 2)


def _solve_program(run: _Planning, families: list[PolynomialFamily]) -> tuple[_Step, np.ndarray]:
    t0 = time.perf_counter()
    prog = MathematicalProgram()
    x = prog.NewContinuousVariables(run.traj.n_free, "x")
    for fam in families:
        add_nonnegative_on_unit_interval(prog, x, fam)
    _add_pointwise_workspace(prog, x, run)
    cost = _add_objective(prog, x, run)
    t1 = time.perf_counter()
    run.timer.build += t1 - t0
    if prog.num_vars() == 0:  # nothing to decide or certify by SDP (solvers may crash on it)
        return _Step("solved", "no SDP needed", x, 0.0), np.zeros(0)
    result = run.solver.Solve(prog)
    run.timer.solve += time.perf_counter() - t1
    run.steps += 1
    status, detail = _solution_status(result)
    if status != "solved":
        return _Step(status, detail), None
    xs = result.GetSolution(x)
    value = float(result.GetSolution(cost)) if cost is not None else 0.0
    return _Step(status, detail, xs, value), xs


def _solution_status(result) -> tuple[str, str]:
    """("solved" | "infeasible" | "error", detail); inaccurate solutions count as errors."""
    name = result.get_solver_id().name()
    code = result.get_solution_result()
    if code in _INFEASIBLE:
        return "infeasible", f"{name}: {code.name}"
    if not result.is_success():
        return "error", f"{name}: {code.name}"
    details = result.get_solver_details()
    if name == "Clarabel" and details.status != "Solved":
        return "error", f"Clarabel: {details.status} (inaccurate solutions are never certified)"
    if name == "SCS" and details.scs_status != 1:
        return "error", f"SCS: status {details.scs_status} (inaccurate solutions are never certified)"
    if name == "CSDP" and details.return_code != 0:
        return "error", f"CSDP: return code {details.return_code} (inaccurate solutions are never certified)"
    return "solved", f"{name}: {code.name}"


def _add_pointwise_workspace(prog: MathematicalProgram, x: np.ndarray, run: _Planning) -> None:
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


def _add_objective(prog: MathematicalProgram, x: np.ndarray, run: _Planning):
    """Shortest smooth path: minimize s >= sqrt(int_0^1 ||t'(a)||^2 da) (a Lorentz cone)."""
    if run.problem.planner.objective == "feasibility" or x.size == 0:
        return None
    G = np.kron(path_energy_matrix(run.family.degree), np.eye(3))
    w, V = np.linalg.eigh(G)
    keep = w > 1e-12 * w.max()
    L = (V[:, keep] * np.sqrt(w[keep])).T
    s = prog.NewContinuousVariables(1, "s")[0]
    A = np.zeros((1 + L.shape[0], 1 + x.size))
    A[0, 0] = 1.0
    A[1:, 1:] = L @ run.traj.M
    b = np.concatenate([[0.0], L @ run.traj.C0.reshape(-1)])
    prog.AddLorentzConeConstraint(A, b, np.concatenate([[s], x]))
    prog.AddLinearCost([1.0], 0.0, [s])
    return s


def _obstacle_families(run: _Planning, normals: list[np.ndarray], breaks: list[np.ndarray]
                       ) -> list[PolynomialFamily]:
    clearance = run.problem.planner.obstacle_clearance + BACKOFF_UNITS
    return [normalize(_obstacle_family(run, k, ob.radius + clearance, normals[k], breaks[k]))
            for k, ob in enumerate(run.problem.obstacles)]


def _obstacle_family(run: _Planning, k: int, radius: float, normals, breaks) -> PolynomialFamily:
    """Half-spaces of obstacle k for the camera center and the planner's camera points."""
    return obstacle_halfspace_polynomials(run.traj, k, np.asarray(run.problem.obstacles[k].center), radius,
                                          normals, breaks, np.reshape(run.problem.planner.camera_points, (-1, 3)))


def _initial_separation(run: _Planning, pieces: int, bend: int):
    """Normals for every sub-interval, from the straight line bent around each sphere.

    For a point w = t(a) - c of the straight line, written w = alpha d + beta b with d along the
    line and b the perpendicular from the center to the line, the normal is turned from -d
    through b to +d: n = cos(phi) d + sin(phi) b with phi = atan2(beta + rho, alpha). `bend`
    selects b: 0 the natural side, 1 its opposite, 2 and 3 the two sides at right angles. Returns
    None for bends beyond the natural one when no sphere lies near the line (nothing to choose).
    """
    t_ini, t_des = run.family.t_ini, run.family.t_des
    d = (t_des - t_ini) / np.linalg.norm(t_des - t_ini)
    breaks = np.linspace(0.0, 1.0, pieces + 1)
    mid = 0.5 * (breaks[:-1] + breaks[1:])
    line = t_ini + np.outer(mid, t_des - t_ini)
    normals, any_near = [], False
    for ob in run.problem.obstacles:
        c, rho = np.asarray(ob.center), ob.radius + run.problem.planner.obstacle_clearance
        foot = t_ini + np.clip(np.dot(c - t_ini, d), 0, np.linalg.norm(t_des - t_ini)) * d
        perpendicular = foot - c - np.dot(foot - c, d) * d
        any_near |= np.linalg.norm(foot - c) < 2 * rho
        b = _side(perpendicular, d, rho, bend)
        w = line - c
        alpha, beta = w @ d, w @ b
        phi = np.arctan2(beta + rho, alpha)
        normals.append(np.cos(phi)[:, None] * d + np.sin(phi)[:, None] * b)
    if bend > 0 and not any_near:
        return None
    return normals, [breaks] * len(normals)


def _side(perpendicular: np.ndarray, d: np.ndarray, rho: float, bend: int) -> np.ndarray:
    """Unit vector perpendicular to d: the natural detour side, turned by bend * 90 degrees."""
    if np.linalg.norm(perpendicular) > 1e-3 * rho:
        b = perpendicular / np.linalg.norm(perpendicular)
    else:  # the line goes through the center: start from "up" in F_des (camera -y)
        up = np.array([0.0, -1.0, 0.0])
        b = up - np.dot(up, d) * d
        if np.linalg.norm(b) < 1e-6:
            b = np.cross(d, [1.0, 0.0, 0.0])
        b /= np.linalg.norm(b)
    quarter = np.cross(d, b)
    return (b, -b, quarter, -quarter)[bend]


def _reaimed_normals(run: _Planning, x: np.ndarray, normals: list[np.ndarray],
                     breaks: list[np.ndarray]) -> list[np.ndarray]:
    """Aim each normal at the current solution on its sub-interval (the mean direction from the
    center to five points of the piece), when the current solution (camera center and camera
    points) satisfies the re-aimed half-space on the whole sub-interval, so that it stays
    feasible and the cost cannot increase."""
    C = run.coefficients(x)
    radius_extra = run.problem.planner.obstacle_clearance
    new = []
    for k, ob in enumerate(run.problem.obstacles):
        rel = C.copy()
        rel[0] -= np.asarray(ob.center)
        lo, hi = breaks[k][:-1], breaks[k][1:]
        samples = evaluate(rel, np.linspace(lo, hi, 5).T.reshape(-1)).reshape(len(lo), 5, 3)
        candidates = (samples / np.linalg.norm(samples, axis=2, keepdims=True)).sum(axis=1)
        candidates /= np.linalg.norm(candidates, axis=1, keepdims=True)
        family = _obstacle_family(run, k, ob.radius + radius_extra, candidates, breaks[k])
        slack = polynomial_minima(family.coefficients(x))[0].reshape(len(lo), -1)
        keep = slack.min(axis=1) >= BACKOFF_UNITS  # ||r(a)||^2 <= 1, so this covers the backoff
        new.append(np.where(keep[:, None], candidates, normals[k]))
    return new


def _first_failure(v: Verification) -> str:
    failures = v.failures()
    return failures[0].describe() if failures else "nothing"


def _make_plan(run: _Planning, x: np.ndarray, status: str, reason: str,
               verification: Verification, total: float) -> Plan:
    est, p = run.est, run.problem
    return Plan(
        status=status, reason=reason, translation=run.coefficients(x), rotation=run.traj.rotation,
        points_D=est.points_D, K_hat=p.intrinsics, image_size=p.image_size,
        points_initial=p.points_initial, points_desired=p.points_desired, units=est.units,
        estimation={"method": est.method, "reason": est.reason, "assumptions": est.assumptions,
                    "reprojection_rms_px": est.reprojection_rms_px,
                    "homography_rms_px": est.homography_rms_px},
        margins=verification.margins(),
        checks=[c.to_dict() for c in verification.checks],
        timings_ms=run.timer.as_ms(total),
        solver={"name": p.planner.solver, "steps": run.steps, "certificates": run.certificates},
        planner=asdict(p.planner) | {"translation_degree": run.family.degree},
    )
