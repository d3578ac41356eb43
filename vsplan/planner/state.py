"""What one planning run shares: data, trajectory family, solver, timings and the solved steps."""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass, field

import numpy as np

from vsplan.constraints import TrajectoryData
from vsplan.estimation import Estimate
from vsplan.planner.solvers import Solver
from vsplan.problem import Problem
from vsplan.trajectory import TranslationFamily
from vsplan.verification import Verification, verify

#: The SDP asks for slightly more than the user's margins so that the floating-point check of the
#: extracted trajectory passes against the user's own numbers (pixels / problem units).
BACKOFF_PX = 1e-3
BACKOFF_UNITS = 1e-6
#: Relative cost decrease below which a certified step does not count as an improvement.
COST_TOLERANCE = 1e-4

#: (status, reason, decision vector, verification of its trajectory): how a run ends.
Outcome = tuple[str, str, np.ndarray, Verification]


def decreases(cost: float, best_cost: float) -> bool:
    """Whether `cost` improves on `best_cost` by more than COST_TOLERANCE of it (relative)."""
    return cost < best_cost - COST_TOLERANCE * max(1e-9, abs(best_cost))


@dataclass
class Timer:
    """Wall time spent in each phase of a run, seconds."""

    estimate: float = 0.0
    build: float = 0.0
    solve: float = 0.0
    verify: float = 0.0

    def as_ms(self, total: float) -> dict:
        """The phases and the total (seconds) in milliseconds, as in the plan's `timings_ms`."""
        d = {k: 1e3 * v for k, v in asdict(self).items()}
        d["total"] = 1e3 * total
        return d


@dataclass
class Step:
    """One solved program: status, decision vector, cost and the check of its trajectory.

    Attributes:
        status: "solved", "infeasible" or "error".
        detail: the solver's own words, e.g. "Clarabel: Solved".
        x: decision vector of the solution (None unless solved).
        cost: objective value (inf unless solved).
        verification: independent check of the extracted trajectory (None unless solved, and
            for a step solved only to aim the next one: convex_step.solve_step's `verified`).
        certificates: {"sos": count, "bernstein": count} of the constraints.
        timed_out: the solver stopped at the planner's time limit.
        active: per family, the members certified in the SDP (the others by Bernstein), once
            certified by `convex_step.solve_step`.
    """

    status: str
    detail: str
    x: np.ndarray | None = None
    cost: float = np.inf
    verification: Verification | None = None
    certificates: dict = field(default_factory=dict)
    timed_out: bool = False
    active: list | None = None

    @property
    def certified(self) -> bool:
        return self.status == "solved" and self.verification is not None and self.verification.passed


@dataclass
class Planning:
    """Everything one planning run shares: data, trajectory family, solver and timings.

    Attributes:
        problem: the validated problem.
        est: the estimate of the two views (F_des).
        family: the translation family t(a; x) (eq. 25).
        traj: its affine coefficient map and the rotation r(a).
        solver: the solver with the planner's time limit.
        timer: time spent per phase.
        steps: convex programs solved so far.
        certificates: certificate counts of the concluding step.
        separation: the obstacles' separating planes (normals, breaks, sight lines) of the
            best certified step, the sight lines' normals as `occlusion.SightLines` (None
            without planner.occlusion); None without obstacles, without a certified step, or
            without free coefficients, where the exact distance polynomials are certified instead.
    """

    problem: Problem
    est: Estimate
    family: TranslationFamily
    traj: TrajectoryData
    solver: Solver
    timer: Timer = field(default_factory=Timer)
    steps: int = 0
    certificates: dict = field(default_factory=dict)
    separation: tuple | None = None

    def coefficients(self, x: np.ndarray) -> np.ndarray:
        """(delta + 1, 3) coefficients of t(a) for the decision vector x."""
        return self.family.coefficients(x)

    def check(self, x: np.ndarray) -> Verification:
        """Independent verification of the trajectory of x (timed)."""
        t0 = time.perf_counter()
        v = verify(self.problem, self.est.points_D, self.coefficients(x), self.traj.rotation, self.est.uncertainty)
        self.timer.verify += time.perf_counter() - t0
        return v


@dataclass
class FixedPlanning(Planning):
    """A run whose trajectory has no free coefficients: `traj.C0` (delta + 1, 3) is t(a) and
    `traj.rotation` is r(a), whatever the decision vector (of size zero)."""

    def coefficients(self, x: np.ndarray) -> np.ndarray:
        return self.traj.C0.copy()
