"""Freeing the rotation (gamma >= 2, eq. 23-25): certified sequential convex programming.

With r(a) = sum_k r_k a^k of degree gamma, r(0) = xi(R_ini) and r(1) = xi(R_des) exactly
(`trajectory.RotationFamily`), every constraint is polynomial in a but no longer affine in the
free coefficients: E(r(a)) is quadratic in the free rotation vectors y, times the translation.
Each iteration linearizes every family that depends on y around the current trajectory
(`constraints.linearized_families`; exactly affine in the translation x), bounds the step by a
trust region on (x, y) and solves the SOS program of the step with the planner's active set
(`convex_step.solve_step`). A new trajectory is accepted as certified only when its own exact
constraint polynomials, fixed at the new (x, y), get SOS or Bernstein certificates in a program
without decision variables (as a trajectory without free coefficients is certified,
`families.fixed_trajectory_families`: obstacles by their exact distance polynomials) and the
exact verification (`vsplan.verification.verify`) of that trajectory passes; otherwise the
trust region shrinks. So every accepted certified iterate is a certified plan, with its
certificate counts, and the method can stop at any time (a time-out keeps the last one).

It starts from the certified gamma = 1 trajectory (written in degree gamma), and its separating
planes, when there is one; otherwise a feasibility-restoration phase first maximizes the
smallest normalized slack s (every member h_i(a) - s >= 0) and accepts a step when the exact
smallest slack grows, until a step is certified. A guard r_k(a) . r(a) >= ||r_k(a)||^2 / 2
(affine in y, so exact) keeps r(a) away from zero. Without translation freedom (zero parallax:
t fixed) the obstacles enter the steps by their exact distance polynomials instead of planes.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
from pydrake.solvers import MathematicalProgram

from vsplan.certificates import normalize, polynomial_minima
from vsplan.constraints import (PolynomialFamily, TrajectoryData, concatenated, linearized_families,
                                squared_norm_polynomial, workspace_polynomials)
from vsplan.planner.convex_step import add_path_length, solve_step
from vsplan.planner.families import (exact_obstacle_family, fixed_trajectory_families, image_families,
                                     labeled, scaled_problems, sight_line_families)
from vsplan.planner.occlusion import initial_sight_lines, reaimed_sight_lines
from vsplan.planner.separation import OBSTACLE_PIECES, initial_separation, obstacle_family, reaimed_normals
from vsplan.planner.state import BACKOFF_UNITS, FixedPlanning, Outcome, Planning, Step, decreases
from vsplan.polynomials import product
from vsplan.trajectory import RotationFamily, line_decision_vector, path_energy_matrix
from vsplan.verification import Verification, verify
from vsplan.viewing import viewing_polynomials

#: Most sequential convex programs of one run (accepted or rejected).
SCP_ITERATIONS = 40
#: Initial trust radius on every free rotation coefficient (Euler-parameter units, ||xi|| = 1),
#: its growth after an accepted step, and the radius below which the run stops.
TRUST_RADIUS = 0.3
TRUST_GROWTH = 1.5
MIN_TRUST_RADIUS = 1e-2
#: Weight of the rotation's path length int ||r'(a)||^2 (square root) against the translation's
#: in the `shortest` objective, problem units per Euler-parameter unit.
ROTATION_WEIGHT = 0.1
#: The `detail` of the first iterate when it is the certified gamma = 1 trajectory.
START = "the certified gamma = 1 trajectory"
#: The guard keeps r(a) . r_k(a) >= NORM_GUARD ||r_k(a)||^2 (r_k the current rotation).
NORM_GUARD = 0.5


@dataclass
class RotationPlanning(Planning):
    """A planning run whose decision vector z = (x, y[, s]) also holds the free rotation
    coefficients y (and, while restoring feasibility, the slack s).

    Attributes:
        rotation_family: r(a; y) of degree gamma with exact end points (eq. 25).
        iterates: the accepted iterates (z, verification, cost), in order; once the
            restoration phase is over each one is certified exactly (`certified` True, its
            `certificates` those of its own constraint polynomials).
        timed_out: a program stopped at the solver's time limit, which ended the run.
        separation (from Planning): the planes the last certified iterate's step was solved
            with (None without planes).
    """

    rotation_family: RotationFamily | None = None
    iterates: list = field(default_factory=list)
    timed_out: bool = False

    @property
    def n_x(self) -> int:
        return self.family.n_free

    @property
    def n_y(self) -> int:
        return self.rotation_family.n_free

    def coefficients(self, z: np.ndarray) -> np.ndarray:
        """(delta + 1, 3) translation coefficients of z."""
        return self.family.coefficients(z[:self.n_x])

    def rotation(self, z: np.ndarray) -> np.ndarray:
        """(gamma + 1, 4) rotation coefficients of z."""
        return self.rotation_family.coefficients(z[self.n_x:self.n_x + self.n_y])

    def check(self, z: np.ndarray) -> Verification:
        """The exact verification of the trajectory (x, y) of z (timed)."""
        t0 = time.perf_counter()
        v = verify(self.problem, self.est.points_D, self.coefficients(z), self.rotation(z), self.est.uncertainty)
        self.timer.verify += time.perf_counter() - t0
        return v

    def linearize_at(self, z: np.ndarray, slack: bool) -> None:
        """Point `traj` at the trajectory of z, its gain over the whole decision vector (x, y[, s])
        (translation gain for x, zero for y and s), for the objective and the pointwise workspace."""
        C0, M = self.family.basis()
        width = self.n_x + self.n_y + int(slack)
        self.traj = TrajectoryData(C0, np.hstack([M, np.zeros((M.shape[0], width - M.shape[1]))]),
                                   self.rotation(z))


def free_rotation(run: Planning, degree: int, x_start: np.ndarray | None,
                  start_check: Verification | None = None) -> tuple[Step | None, RotationPlanning]:
    """Certified sequential convex programs with the rotation freed to degree gamma.

    Args:
        run: the gamma = 1 run (problem, estimate, translation family, solver, timer; its
            `separation` and `certificates` those of the certified gamma = 1 step).
        degree: gamma >= 2.
        x_start: translation decision vector of a certified gamma = 1 trajectory, or None
            (restore feasibility from the straight line first).
        start_check: the verification of that trajectory (checked again when None).

    Returns:
        (the last accepted certified step (the gamma = 1 start, detail START, when no step
        improved on it), or else the last program solved (None if none); the rotation run,
        whose `traj` holds the rotation of that step's trajectory (or of the last restoration
        iterate) and whose `steps` counts every program solved, gamma = 1 ones included).
    """
    r = run.traj.rotation
    rot = RotationPlanning(run.problem, run.est, run.family, run.traj, run.solver, run.timer,
                           run.steps, rotation_family=RotationFamily(r[0], r.sum(axis=0), degree))
    x0 = line_decision_vector(run.family) if x_start is None else x_start
    z = np.concatenate([x0, line_decision_vector(rot.rotation_family)])
    best = None
    if x_start is not None:  # certified with gamma = 1 (and its planes, when it has some)
        best = Step("solved", START, z, _cost(rot, z), start_check or rot.check(z), dict(run.certificates))
        rot.iterates.append(best)
    separation = _separation(rot, z) if best is None or run.separation is None else run.separation
    rot.separation = separation if best is not None else None
    merit = _merit(rot, z, separation) if best is None else None  # only while restoring
    radius, last = TRUST_RADIUS, None
    for _ in range(SCP_ITERATIONS):
        if radius < MIN_TRUST_RADIUS:
            break
        restoring = best is None
        last = _solve(rot, z, separation, radius, restoring)
        if not last.timed_out and last.status == "solved":
            z_new, cost = last.x[:z.size], _cost(rot, last.x[:z.size])
            if not restoring and last.certified and not decreases(cost, best.cost):
                break  # certified without a useful decrease: converged
            exact = certify(rot, z_new) if last.certified else None
            last = exact if exact is not None and exact.timed_out else last
        if last.timed_out:
            rot.timed_out = True
            break
        if last.status != "solved":
            radius *= 0.5
            continue
        certified = exact is not None and exact.certified
        merit_new = _merit(rot, z_new, separation) if restoring else merit
        if not (certified or (restoring and merit_new > merit)):
            radius *= 0.5
            continue
        z, merit = z_new, merit_new
        accepted = exact if certified else last
        accepted.x, accepted.cost = z, cost
        if certified:
            best, rot.separation = accepted, separation
        rot.iterates.append(accepted)
        radius *= TRUST_GROWTH
        separation = _separation(rot, z, separation)
        if best is not None and rot.problem.planner.objective == "feasibility":
            break
    rot.linearize_at(z if best is None else best.x, slack=False)
    return best or last, rot


def certify(rot: RotationPlanning, z: np.ndarray) -> Step:
    """The certificate of the trajectory of z itself: every constraint polynomial fixed at z
    (obstacles by their exact distance polynomials), certified in a program without decision
    variables, and the exact verification of that trajectory (`solve_step`, once)."""
    C = rot.coefficients(z)
    fixed = FixedPlanning(rot.problem, rot.est, rot.family, TrajectoryData(C, np.zeros((C.size, 0)), rot.rotation(z)),
                          rot.solver, rot.timer, rot.steps)
    step = solve_step(fixed, fixed_trajectory_families(rot.problem, rot.est, fixed.traj), np.zeros(0))
    rot.steps = fixed.steps
    step.x = z
    return step


def _uses_planes(rot: RotationPlanning) -> bool:
    """Obstacles enter the steps through separating planes when the translation is free; with
    no translation freedom through their exact distance polynomials."""
    return bool(rot.problem.obstacles) and rot.n_x > 0


def _separation(rot: RotationPlanning, z: np.ndarray, previous=None):
    """(normals, breaks, sight lines) of the obstacles' separating half-spaces and of the sight
    lines' (`occlusion`; None unless planner.occlusion), aimed at the trajectory of z where it
    satisfies them (`separation.reaimed_normals`, `occlusion.reaimed_sight_lines`), or None
    without planes."""
    if not _uses_planes(rot):
        return None
    rot.linearize_at(z, slack=False)
    problems = [q for _, q, _ in scaled_problems(rot.problem, rot.est)]
    if previous is None:
        normals, breaks = initial_separation(rot, OBSTACLE_PIECES[0], 0)
        return normals, breaks, initial_sight_lines(problems, rot.est.points_D, rot.coefficients(z), breaks)
    normals, breaks, sight = previous
    return (reaimed_normals(rot, z, normals, breaks), breaks,
            reaimed_sight_lines(problems, rot.traj, rot.est.points_D, z, sight))


def _rotation_families(rot: RotationPlanning, rotation: np.ndarray, separation) -> list[PolynomialFamily]:
    """The constraint families that depend on the rotation, at the rotation coefficients
    `rotation`, affine in x, unnormalized: visibility, depth and obstacles (the planes' only
    with camera points)."""
    C0, M = rot.family.basis()
    traj = TrajectoryData(C0, M, rotation)
    families = image_families(rot.problem, rot.est, traj)
    camera_points = np.reshape(rot.problem.planner.camera_points, (-1, 3))
    if rot.problem.obstacles and separation is None:
        families.append(exact_obstacle_family(rot.problem, rot.est, traj))
    elif rot.problem.obstacles and len(camera_points):
        families += _planes(rot, traj, separation)
    return families


def _fixed_families(rot: RotationPlanning, separation) -> list[PolynomialFamily]:
    """The constraint families that do not depend on the rotation: workspace, viewing angles,
    the sight lines' half-spaces and, without camera points, the camera center's separating
    planes."""
    C0, M = rot.family.basis()
    traj = TrajectoryData(C0, M, rot.traj.rotation)
    families = [labeled(workspace_polynomials(traj, list(q.workspace), BACKOFF_UNITS), s, count)
                for s, q, count in scaled_problems(rot.problem, rot.est)]
    families.append(viewing_polynomials(traj, rot.problem, rot.est.points_D, BACKOFF_UNITS))
    if separation is not None and not len(np.reshape(rot.problem.planner.camera_points, (-1, 3))):
        families += _planes(rot, traj, separation)
    if separation is not None:  # the sight lines start at the camera center: no rotation in them
        families += sight_line_families(rot.problem, rot.est, traj, separation[2])
    return families


def _planes(rot: RotationPlanning, traj: TrajectoryData, separation) -> list[PolynomialFamily]:
    return [concatenated([labeled(obstacle_family(q, traj, k, separation[0][k], separation[1][k]), s, count)
                          for s, q, count in scaled_problems(rot.problem, rot.est)])
            for k in range(len(rot.problem.obstacles))]


def _merit(rot: RotationPlanning, z: np.ndarray, separation) -> float:
    """The exact smallest slack of the trajectory of z: the least minimum on [0, 1] of every
    constraint polynomial of the steps, each divided by its largest coefficient."""
    x = z[:rot.n_x]
    families = _rotation_families(rot, rot.rotation(z), separation) + _fixed_families(rot, separation)
    values = [polynomial_minima(normalize(PolynomialFamily(f.coefficients(x), f.gain[:, :, :0],
                                                           f.labels, f.kind)).offset)[0]
              for f in families if len(f)]
    return float(min(v.min() for v in values))


def _solve(rot: RotationPlanning, z: np.ndarray, separation, radius: float, restoring: bool) -> Step:
    """One sequential convex program at z: linearized families (plus the slack while restoring),
    the norm guard, the trust region and the objective."""
    x0, y0 = z[:rot.n_x], z[rot.n_x:]
    linear = linearized_families(lambda r: _rotation_families(rot, r, separation),
                                 rot.rotation_family.coefficients, x0, y0,
                                 independent=_fixed_families(rot, separation))
    families = [normalize(f) for f in linear if len(f)] + [_norm_guard(rot, rot.rotation(z))]
    if restoring:
        families = [_with_slack(f, f.kind != "rotation") for f in families]
    rot.linearize_at(z, slack=restoring)
    z_ref = np.concatenate([z, [0.0]]) if restoring else z
    return solve_step(rot, families, z_ref, _objective(z, radius, restoring))


def _norm_guard(rot: RotationPlanning, current: np.ndarray) -> PolynomialFamily:
    """r_k(a) . r(a; y) - NORM_GUARD ||r_k(a)||^2 >= 0, affine in y (exact), normalized."""
    R0, N = rot.rotation_family.basis()
    N = N.reshape(R0.shape[0], 4, -1)
    offset = product(current, R0).sum(axis=1) - NORM_GUARD * squared_norm_polynomial(current)
    gain_y = product(current[:, :, None], N).sum(axis=1)
    gain = np.hstack([np.zeros((offset.size, rot.n_x)), gain_y])
    return normalize(PolynomialFamily(offset[None], gain[None], ["rotation norm"], "rotation"))


def _with_slack(family: PolynomialFamily, slack: bool) -> PolynomialFamily:
    """The family over (x, y, s): h_i(a) - s when `slack`, else h_i(a)."""
    column = np.zeros((*family.offset.shape, 1))
    if slack:
        column[:, 0, 0] = -1.0
    return PolynomialFamily(family.offset, np.concatenate([family.gain, column], axis=2),
                            family.labels, family.kind)


def _objective(z: np.ndarray, radius: float, restoring: bool):
    """The program's extra terms: the trust region on (x, y) and the cost, maximize s while
    restoring, else the path lengths of the translation and (weighted) the rotation."""

    def add(prog: MathematicalProgram, v: np.ndarray, run: RotationPlanning):
        scale = np.concatenate([np.full(run.n_x, max(1.0, float(np.linalg.norm(run.family.t_ini)))),
                                np.ones(run.n_y)])
        prog.AddBoundingBoxConstraint(z - radius * scale, z + radius * scale, v[:z.size])
        if restoring:
            prog.AddBoundingBoxConstraint(-np.inf, 1.0, v[-1])
            prog.AddLinearCost([-1.0], 0.0, [v[-1]])
            return v[-1]
        if run.problem.planner.objective == "feasibility":
            return None
        C0, M = run.family.basis()
        R0, N = run.rotation_family.basis()
        parts = [(run.family.degree, C0, np.hstack([M, np.zeros((M.shape[0], run.n_y))]), 1.0),
                 (run.rotation_family.degree, R0, np.hstack([np.zeros((N.shape[0], run.n_x)), N]),
                  ROTATION_WEIGHT)]
        costs = [add_path_length(prog, v, *part) for part in parts]
        total = prog.NewContinuousVariables(1, "cost")[0]
        prog.AddLinearEqualityConstraint(np.array([[1.0, -1.0, -ROTATION_WEIGHT]]), [0.0],
                                         np.array([total, *costs]))
        return total

    return add


def _cost(rot: RotationPlanning, z: np.ndarray) -> float:
    """The `shortest` objective at z: path length of t plus ROTATION_WEIGHT times that of r
    (root of the path energy, as `convex_step.add_path_length`)."""
    def length(degree: int, coefficients: np.ndarray) -> float:
        G = path_energy_matrix(degree)
        return float(np.sqrt(max(np.einsum("kl,kd,ld->", G, coefficients, coefficients), 0.0)))
    return length(rot.family.degree, rot.coefficients(z)) + \
        ROTATION_WEIGHT * length(rot.rotation_family.degree, rot.rotation(z))


#: Rotation degrees `rotation_degree: auto` tries, in order, when gamma = 1 is not certified.
AUTO_DEGREES = (2, 3)

def freed_rotation(run: Planning, outcome: Outcome) -> tuple[Planning, Outcome]:
    """The run and outcome of `planner.rotation_degree` (an integer gamma >= 2 or "auto") after
    the gamma = 1 outcome: unchanged for auto when gamma = 1 is certified (the reason says so);
    otherwise the certified sequential programs, from the gamma = 1 trajectory when it is
    certified.

    Returns:
        (the run the plan is made from, its outcome); the gamma = 1 run and outcome (its status
        kept, the reason extended) when no freed rotation improved on a certified gamma = 1
        plan or none was certified; "error" when the solver stopped at the time limit before
        anything was certified.
    """
    status, reason, x, verification = outcome
    setting = run.problem.planner.rotation_degree
    if setting == "auto" and status == "certified":
        return run, (status, reason + "; rotation_degree auto: gamma = 1 is certified, so the "
                     "rotation stays the straight line in Euler parameters", x, verification)
    why = "" if status == "certified" else f" because gamma = 1 was not certified ({reason})"
    start = x if status == "certified" else None
    tried = []
    for degree in (AUTO_DEGREES if setting == "auto" else (setting,)):
        step, rot = free_rotation(run, degree, start, verification if start is not None else None)
        run.steps = rot.steps
        limit = (f"the solver stopped at the time limit of {run.solver.time_limit_s:g} s "
                 f"(planner.time_limit_s) with the rotation freed to degree {degree}")
        if step is not None and step.certified and step.detail != START:
            rot.certificates = step.certificates
            accepted = sum(it.detail != START for it in rot.iterates)
            stopped = f"; {limit}, so the last certified iterate is kept" if rot.timed_out else ""
            certified = (f"every constraint has a certificate ({step.certificates['sos']} SOS from the "
                         f"SDP, {step.certificates['bernstein']} Bernstein) and the independent check "
                         f"passed (translation degree {run.family.degree}, rotation freed to degree "
                         f"{degree}{why}; {rot.steps} convex programs, {accepted} accepted sequential "
                         f"steps{stopped})")
            return rot, ("certified", certified, step.x, step.verification)
        if status == "certified":
            kept = limit if rot.timed_out else f"the rotation freed to degree {degree} did not improve it"
            return run, (status, f"{reason}; {kept}, so the gamma = 1 plan is kept", x, verification)
        if rot.timed_out:
            return run, ("error", f"{limit}: nothing is certified", x, verification)
        tried.append(str(degree))
    failed = (f"{reason}; with the rotation freed to degree {' and '.join(tried)} no trajectory was "
              "certified either (sequential convex programs)")
    return run, (status, failed, x, verification)
