"""Freeing the rotation (gamma >= 2, eq. 23-25): certified sequential convex programming.

With r(a) = sum_k r_k a^k of degree gamma, r(0) = xi(R_ini) and r(1) = xi(R_des) exactly
(`trajectory.RotationFamily`), every constraint is polynomial in a but no longer affine in the
free coefficients: E(r(a)) is quadratic in the free rotation vectors y, times the translation.
Each iteration linearizes every family in y around the current trajectory
(`constraints.linearized_family`; exactly affine in the translation x), bounds the step by a
trust region on (x, y), solves the SOS program of the step with the planner's active set
(`convex_step.solve_step`) and accepts the new trajectory only when the exact verification
(`vsplan.verification.verify`) of the new (x, y) passes and every exact constraint polynomial,
with the program's backoff, is non-negative on [0, 1] (so that its certificate exists);
otherwise the trust region shrinks. So
every accepted iterate is a certified plan and the method can stop at any time.

It starts from the best certified gamma = 1 trajectory (written in degree gamma) when there is
one; otherwise a feasibility-restoration phase first maximizes the smallest normalized slack s
(every member h_i(a) - s >= 0) and accepts a step when the exact smallest slack grows, until the
verification passes. A guard r_k(a) . r(a) >= ||r_k(a)||^2 / 2 (affine in y, so exact) keeps
r(a) away from zero.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
from pydrake.solvers import MathematicalProgram

from vsplan.certificates import normalize, polynomial_minima
from vsplan.constraints import (PolynomialFamily, TrajectoryData, linearized_families,
                                obstacle_halfspace_polynomials, squared_norm_polynomial)
from vsplan.planner.convex_step import solve_step
from vsplan.planner.families import constraint_families
from vsplan.planner.separation import OBSTACLE_PIECES, initial_separation, reaimed_normals
from vsplan.planner.state import BACKOFF_UNITS, Planning, Step
from vsplan.polynomials import product
from vsplan.trajectory import RotationFamily, line_decision_vector, path_energy_factor, path_energy_matrix
from vsplan.verification import Verification, verify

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
#: Relative cost decrease below which an accepted step ends the run.
COST_TOLERANCE = 1e-4
#: The `detail` of the first iterate when it is the certified gamma = 1 trajectory.
START = "the certified gamma = 1 trajectory"
#: Smallest normalized slack (`_merit`) accepted for a certified iterate: the solver's own
#: accuracy on the coefficient-matching equalities (the SDP asks for the backoff on top).
MERIT_TOLERANCE = 1e-6
#: The guard keeps r(a) . r_k(a) >= NORM_GUARD ||r_k(a)||^2 (r_k the current rotation).
NORM_GUARD = 0.5


@dataclass
class RotationPlanning(Planning):
    """A planning run whose decision vector z = (x, y[, s]) also holds the free rotation
    coefficients y (and, while restoring feasibility, the slack s).

    Attributes:
        rotation_family: r(a; y) of degree gamma with exact end points (eq. 25).
        iterates: the accepted iterates (z, verification, cost), in order; each one passed the
            exact verification once the restoration phase is over (`certified` True).
        separation: the obstacles' (normals, breaks) the last certified iterate satisfies (None
            without obstacles).
    """

    rotation_family: RotationFamily | None = None
    iterates: list = field(default_factory=list)
    separation: tuple | None = None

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
        v = verify(self.problem, self.est.points_D, self.coefficients(z), self.rotation(z))
        self.timer.verify += time.perf_counter() - t0
        return v

    def linearize_at(self, z: np.ndarray, slack: bool) -> None:
        """Point `traj` at the trajectory of z, its gain over the whole decision vector (x, y[, s])
        (translation gain for x, zero for y and s), for the objective and the pointwise workspace."""
        C0, M = self.family.basis()
        width = self.n_x + self.n_y + int(slack)
        self.traj = TrajectoryData(C0, np.hstack([M, np.zeros((M.shape[0], width - M.shape[1]))]),
                                   self.rotation(z))


def free_rotation(run: Planning, degree: int, x_start: np.ndarray | None) -> tuple[Step | None, RotationPlanning]:
    """Certified sequential convex programs with the rotation freed to degree gamma.

    Args:
        run: the gamma = 1 run (problem, estimate, translation family, solver, timer).
        degree: gamma >= 2.
        x_start: translation decision vector of a certified gamma = 1 trajectory, or None
            (restore feasibility from the straight line first).

    Returns:
        (the last accepted certified step, or else the last program solved (None if none); the
        rotation run, whose `traj` holds the rotation of that step's trajectory (or of the last
        restoration iterate) and whose `steps` counts every program solved, gamma = 1 ones
        included).
    """
    r = run.traj.rotation
    rot = RotationPlanning(run.problem, run.est, run.family, run.traj, run.solver, run.timer,
                           run.steps, rotation_family=RotationFamily(r[0], r.sum(axis=0), degree))
    certified = x_start is not None
    x0 = x_start if certified else line_decision_vector(run.family)
    z = np.concatenate([x0, line_decision_vector(rot.rotation_family)])
    separation = _separation(rot, z)
    verification = rot.check(z)
    best, merit = None, _merit(rot, z, separation)
    if certified and verification.passed and merit >= -MERIT_TOLERANCE:
        best = Step("solved", START, z, _cost(rot, z), verification)
        rot.separation = separation
        rot.iterates.append(best)
    radius, last = TRUST_RADIUS, None
    for _ in range(SCP_ITERATIONS):
        if radius < MIN_TRUST_RADIUS:
            break
        restoring = best is None
        last = _solve(rot, z, separation, radius, restoring)
        if last.timed_out:
            break
        if last.status != "solved":
            radius *= 0.5
            continue
        z_new = last.x[:z.size]
        merit_new = _merit(rot, z_new, separation)
        certified = last.certified and merit_new >= -MERIT_TOLERANCE
        if restoring:
            better = certified or merit_new > merit
        else:
            better = certified and _cost(rot, z_new) < best.cost - _tolerance(best)
        if not better:
            if certified:
                break  # certified without a useful decrease: converged
            radius *= 0.5
            continue
        z, merit = z_new, merit_new
        last.x, last.cost = z, _cost(rot, z)
        if certified:
            best, rot.separation = last, separation
        rot.iterates.append(last)
        radius *= TRUST_GROWTH
        separation = _separation(rot, z, separation)
        if best is not None and rot.problem.planner.objective == "feasibility":
            break
    rot.linearize_at(z if best is None else best.x, slack=False)
    return best or last, rot


def _tolerance(best: Step) -> float:
    return COST_TOLERANCE * max(1e-9, abs(best.cost))


def _separation(rot: RotationPlanning, z: np.ndarray, previous=None):
    """(normals, breaks) of the obstacles' separating half-spaces, aimed at the trajectory of z
    where it satisfies them (`separation.reaimed_normals`), or None without obstacles."""
    if not rot.problem.obstacles:
        return None
    if previous is None:
        previous = initial_separation(rot, OBSTACLE_PIECES[0], 0)
    rot.linearize_at(z, slack=False)
    normals, breaks = previous
    return reaimed_normals(rot, z, normals, breaks), breaks


def _families(rot: RotationPlanning, rotation: np.ndarray, separation) -> list[PolynomialFamily]:
    """Every constraint family at the rotation coefficients `rotation`, affine in x, unnormalized."""
    C0, M = rot.family.basis()
    traj = TrajectoryData(C0, M, rotation)
    families = constraint_families(rot.problem, rot.est, traj)
    if separation is not None:
        o = rot.problem.planner
        for k, ob in enumerate(rot.problem.obstacles):
            families.append(obstacle_halfspace_polynomials(
                traj, k, np.asarray(ob.center), ob.radius + o.obstacle_clearance + BACKOFF_UNITS,
                separation[0][k], separation[1][k], np.reshape(o.camera_points, (-1, 3))))
    return families


def _merit(rot: RotationPlanning, z: np.ndarray, separation) -> float:
    """The exact smallest slack of the trajectory of z: the least minimum on [0, 1] of every
    constraint polynomial, each divided by its largest coefficient."""
    x = z[:rot.n_x]
    values = [polynomial_minima(normalize(PolynomialFamily(f.coefficients(x), f.gain[:, :, :0],
                                                           f.labels, f.kind)).offset)[0]
              for f in _families(rot, rot.rotation(z), separation) if len(f)]
    return float(min(v.min() for v in values))


def _solve(rot: RotationPlanning, z: np.ndarray, separation, radius: float, restoring: bool) -> Step:
    """One sequential convex program at z: linearized families (plus the slack while restoring),
    the norm guard, the trust region and the objective."""
    x0, y0 = z[:rot.n_x], z[rot.n_x:]
    linear = linearized_families(lambda r: _families(rot, r, separation),
                                 rot.rotation_family.coefficients, x0, y0)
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
        costs = [_length_cone(prog, v, *part) for part in parts]
        total = prog.NewContinuousVariables(1, "cost")[0]
        prog.AddLinearEqualityConstraint(np.array([[1.0, -1.0, -ROTATION_WEIGHT]]), [0.0],
                                         np.array([total, *costs]))
        return total

    return add


def _length_cone(prog: MathematicalProgram, v: np.ndarray, degree: int, C0: np.ndarray,
                 M: np.ndarray, weight: float):
    """s >= sqrt(int_0^1 ||c'(a)||^2 da) for c = C0 + M v (a Lorentz cone), cost weight * s."""
    L = path_energy_factor(degree, C0.shape[1])
    s = prog.NewContinuousVariables(1, "s")[0]
    prog.AddLorentzConeConstraint(np.block([[np.ones((1, 1)), np.zeros((1, v.size))],
                                            [np.zeros((L.shape[0], 1)), L @ M]]),
                                  np.concatenate([[0.0], L @ C0.reshape(-1)]), np.concatenate([[s], v]))
    prog.AddLinearCost([weight], 0.0, [s])
    return s


def _cost(rot: RotationPlanning, z: np.ndarray) -> float:
    """The `shortest` objective at z: path length of t plus ROTATION_WEIGHT times that of r
    (root of the path energy, as `_length_cone`)."""
    def length(degree: int, coefficients: np.ndarray) -> float:
        G = path_energy_matrix(degree)
        return float(np.sqrt(max(np.einsum("kl,kd,ld->", G, coefficients, coefficients), 0.0)))
    return length(rot.family.degree, rot.coefficients(z)) + \
        ROTATION_WEIGHT * length(rot.rotation_family.degree, rot.rotation(z))


#: Rotation degrees `rotation_degree: auto` tries, in order, when gamma = 1 is not certified.
AUTO_DEGREES = (2, 3)

#: (status, reason, decision vector, verification): how a run ends (planning.Outcome).
Outcome = tuple[str, str, np.ndarray, Verification]


def freed_rotation(run: Planning, outcome: Outcome) -> tuple[Planning, Outcome]:
    """The run and outcome of `planner.rotation_degree` (an integer gamma >= 2 or "auto") after
    the gamma = 1 outcome: unchanged for auto when gamma = 1 is certified (the reason says so);
    otherwise the certified sequential programs, from the gamma = 1 trajectory when it is
    certified.

    Returns:
        (the run the plan is made from, its outcome); the gamma = 1 run and outcome (its status
        kept, the reason extended) when no freed rotation was certified.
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
        step, rot = free_rotation(run, degree, start)
        if step is not None and step.timed_out:
            limit = (f"the solver stopped at the time limit of {run.solver.time_limit_s:g} s "
                     f"(planner.time_limit_s) with the rotation freed to degree {degree}: nothing "
                     "is certified")
            run.steps = rot.steps
            return run, ("error", limit, x, verification)
        final = _certify(rot, step.x, rot.separation) if step is not None and step.certified else None
        if final is not None and final.certified:
            rot.certificates = final.certificates
            accepted = sum(it.detail != START for it in rot.iterates)
            certified = (f"every constraint has a certificate ({final.certificates['sos']} SOS from the "
                         f"SDP, {final.certificates['bernstein']} Bernstein) and the independent check "
                         f"passed (translation degree {run.family.degree}, rotation freed to degree "
                         f"{degree}{why}; {rot.steps} convex programs, {accepted} accepted sequential "
                         "steps)")
            return rot, ("certified", certified, final.x, final.verification)
        tried.append(str(degree))
        run.steps = rot.steps
    failed = (f"{reason}; with the rotation freed to degree {' and '.join(tried)} no trajectory was "
              "certified either (sequential convex programs)")
    return run, (status, failed, x, verification)


def _certify(rot: RotationPlanning, z: np.ndarray, separation) -> Step:
    """The certificate of the trajectory of z itself: the program of `_solve` with a zero trust
    radius, where every linearized family equals the exact polynomial (SOS or Bernstein
    certificates of the exact constraints, then the exact verification)."""
    step = _solve(rot, z, separation, 0.0, restoring=False)
    if step.status == "solved":
        step.x = z
        step.verification = rot.check(z)
    rot.linearize_at(z, slack=False)
    return step
