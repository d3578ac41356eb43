"""`vsplan verify`: the independent verification of a plan file re-run from the file alone.

The file's `problem` (the constraint data: screen, workspace, obstacles, margins, camera points)
and its trajectory are checked again by vsplan.verification.verify; the certificate holds only
when the plan says "certified", every re-run check passes, the file's own checks agree with the
re-run ones and its digest matches its content (it was not edited after it was written).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from vsplan.errors import VsplanError
from vsplan.estimation.uncertainty import Linearization, Uncertainty, linearize, uncertainty_of
from vsplan.path_checks import NEGLIGIBLE, PATH_KINDS, path_checks, path_checks_apply
from vsplan.path_deviation import deviation_bounds
from vsplan.plans import Plan, read_plan_file
from vsplan.problem import Problem, problem_from_dict, with_planner
from vsplan.verification import Verification, verify

#: Relative difference accepted between a recorded check's minimum and the re-run one.
AGREEMENT_TOLERANCE = 1e-6


@dataclass
class PlanAudit:
    """What re-verifying a plan file found.

    Attributes:
        plan: the plan read from the file.
        digest: "match", "mismatch" or "absent" (see plans.digest_status).
        verification: the re-run checks.
        disagreements: recorded checks that differ from the re-run ones, described.
    """

    plan: Plan
    digest: str
    verification: Verification
    disagreements: list[str] = field(default_factory=list)

    def reasons(self) -> list[str]:
        """Why the certificate does not hold (empty when it holds)."""
        out = [] if self.plan.certified else [f"the plan is not certified (status {self.plan.status})"]
        out += [f"re-run check fails: {c.describe()}" for c in self.verification.failures()[:1]]
        out += self.disagreements[:1]
        if self.digest == "mismatch":
            out.append("the file was edited after it was written (its digest does not match)")
        elif self.digest == "absent":
            out.append("the file carries no digest (plan files that record 'problem' are written with "
                       "one: it was removed or the file was written by hand)")
        return out

    @property
    def holds(self) -> bool:
        return not self.reasons()


def audit_plan_file(path: str | Path) -> PlanAudit:
    """Read a plan file and re-run its verification from the file alone.

    Raises:
        VsplanError: one line naming the file when it is malformed, inconsistent, or predates
            the `problem` key (so that it cannot be verified from the file alone).
    """
    plan, digest = read_plan_file(path)
    if not plan.problem:
        raise VsplanError(f"{path}: the plan file predates the 'problem' key, so it cannot be verified "
                          "from the file alone (plan again to write one that can)")
    problem = problem_from_dict(plan.problem)
    if "occlusion" not in (plan.problem.get("planner") or {}):  # written before sight lines were checked
        problem = with_planner(problem, occlusion=False)
    lin = recomputed_linearization(plan, problem)
    uncertainty = uncertainty_of(problem, lin, plan.translation[0])
    bounds = deviation_bounds(problem, lin, plan.points_D, plan.translation, plan.rotation)
    allowance = bounds.allowance if bounds and problem.planner.uncertainty == "robust_path" and problem.obstacles else 0.0
    verification = verify(problem, plan.points_D, plan.translation, plan.rotation, uncertainty, allowance)
    planned = plan.certified or any(c.get("kind") in PATH_KINDS for c in plan.checks)
    if planned and path_checks_apply(problem, lin) and bounds.largest >= NEGLIGIBLE:
        verification.checks += path_checks(problem, uncertainty, bounds, plan.points_D, plan.translation,
                                           plan.rotation)
    return PlanAudit(plan, digest, verification, disagreements(plan.checks, verification))


def recomputed_linearization(plan: Plan, problem: Problem) -> Linearization | None:
    """The estimate's error model recomputed from the file's problem and its recorded estimate
    (t(0), R(0), the points), not read from the file (so that editing it cannot weaken the
    robust checks, vsplan.robust)."""
    return linearize(problem, str(plan.estimation.get("method", "")), plan.rotation_at(0.0), plan.translation[0],
                     plan.points_D)


def recomputed_uncertainty(plan: Plan, problem: Problem) -> Uncertainty:
    """The estimate's uncertainty recomputed from the file (`recomputed_linearization`)."""
    return uncertainty_of(problem, recomputed_linearization(plan, problem), plan.translation[0])


def disagreements(recorded: list[dict], verification: Verification) -> list[str]:
    """Recorded plan-file checks that differ from the re-run ones (count, kind, index, minimum
    beyond AGREEMENT_TOLERANCE, passed), described."""
    rerun = verification.checks
    if len(recorded) != len(rerun):
        return [f"the file records {len(recorded)} checks but the re-run has {len(rerun)}"]
    out = []
    for k, (rec, new) in enumerate(zip(recorded, rerun)):
        value = rec.get("min")
        same_value = isinstance(value, (int, float)) and not isinstance(value, bool) and \
            abs(value - new.value) <= AGREEMENT_TOLERANCE * max(1.0, abs(new.value))
        if rec.get("kind") != new.kind or rec.get("index") not in (None, new.index) or not same_value \
                or rec.get("passed") != new.passed:
            shown = f"{value:.6g}" if isinstance(value, (int, float)) else repr(value)[:20]
            out.append(f"recorded 'checks[{k}]' ({rec.get('name', '?')}: min {shown}, passed {rec.get('passed')}) "
                       f"differs from the re-run (min {new.value:.6g}, passed {new.passed})")
    return out[:1] + ([f"and {len(out) - 1} more"] if len(out) > 1 else [])

