"""What a plan file must satisfy beyond its schema, and the digest of its content.

Checked on load (plans.plan_from_dict calls check_consistency), with these tolerances:

- every object point in front of both end cameras (depth > 0 at a = 0 and a = 1);
- t(1) = 0 and r(1) proportional to xi(I) = (0, 0, 0, 1) (eq. 25-26), and t(0), r(0) equal to
  the estimated initial pose recorded in `estimation.t_ini` and `estimation.xi_ini` (r up to
  scale and sign): within ENDPOINT_TOLERANCE, relative;
- the eq. 28 corrections w_i at a = 0 and a = 1 (the file's own views minus the projections of
  its points from the end poses) at most max(CORRECTION_RMS_FACTOR, sqrt(2 n)) times the
  estimate's reprojection RMS (sqrt(2 n) RMS bounds the largest of the 2 n residuals) plus max(CORRECTION_FLOOR_PX, CORRECTION_DIAGONAL x image diagonal): otherwise the image
  trajectory no longer describes the camera path;
- the recorded `problem` valid and agreeing with the plan's intrinsics, image size and views.

- the recorded `estimation.reprojection_rms_px` equal to the RMS of those end residuals (so the
  tolerance above cannot be widened by editing it); `estimation.t_ini`, `xi_ini` required when
  the file carries `problem`.

The digest is "sha256:" and the SHA-256 of the canonical JSON of the plan-file dictionary without
its `digest` (keys sorted, no spaces): an edit that does not also recompute it is visible. It is
not a signature: it detects accidental and hand edits, not deliberate tampering (anyone can
recompute an unkeyed hash); `vsplan verify` re-runs the verification either way.
"""

from __future__ import annotations

import hashlib
import json
from typing import TYPE_CHECKING, Any

import numpy as np

from vsplan.errors import VsplanError
from vsplan.fileformat import number, numbers
from vsplan.problem import problem_from_dict

if TYPE_CHECKING:
    from vsplan.plans import Plan

#: Relative round-off accepted in the boundary conditions: |t(1)| and |t(0) - t_ini| against
#: max(1, largest coefficient), the direction of r(0), r(1) against xi_ini, xi(I) (unit vectors).
ENDPOINT_TOLERANCE = 1e-6
#: Largest eq. 28 correction accepted at a = 0 or 1, pixels: max(CORRECTION_RMS_FACTOR, sqrt(2 n))
#: times the estimate's reprojection RMS plus the larger of CORRECTION_FLOOR_PX and
#: CORRECTION_DIAGONAL of the image diagonal. Measured on fig1/fig3 with uniform noise up to 5 px: the largest
#: correction is 3 to 6 times the RMS (7 px at most); moving t(0) of fig1 sideways by 5 cm
#: gives 119 px against the 8 px allowed.
CORRECTION_RMS_FACTOR = 10.0
CORRECTION_FLOOR_PX = 5.0
CORRECTION_DIAGONAL = 0.01
#: The recorded `estimation.reprojection_rms_px` must equal the RMS of the file's own end
#: residuals (its views minus the projections of its points from the end poses, the quantity the
#: estimator reports) to RMS_RELATIVE_TOLERANCE relative plus RMS_ABSOLUTE_TOLERANCE_PX, so that
#: the tolerance above cannot be widened by editing the recorded RMS.
RMS_RELATIVE_TOLERANCE = 1e-3
RMS_ABSOLUTE_TOLERANCE_PX = 1e-3


def check_consistency(plan: Plan) -> None:
    """Refuse a plan whose trajectory does not describe the camera path between its two views.

    Checked: every point in front of both end cameras; t(1) = 0 and r(1) proportional to xi(I)
    (eq. 25-26); t(0), r(0) equal to the recorded `estimation.t_ini`, `estimation.xi_ini` (up
    to scale and sign, when recorded); the eq. 28 corrections at a = 0, 1 within the tolerance
    of _largest_correction; the recorded `problem` valid and agreeing with the plan's views.

    Raises:
        VsplanError: one line naming the plan key and the mismatch.
    """
    for a, view in ((0.0, "initial"), (1.0, "desired")):
        depth = plan.depths(a)
        if np.any(depth <= 0):
            i = int(np.argmin(depth))
            raise VsplanError(f"plan key 'points[{i}]' lies behind the {view} camera (depth {depth[i]:.4g})")
    scale = max(1.0, float(np.abs(plan.translation).max()))
    t1 = plan.translation.sum(axis=0)
    if np.linalg.norm(t1) > ENDPOINT_TOLERANCE * scale:
        raise VsplanError(f"plan key 'translation' does not end at t(1) = 0 (|t(1)| = {np.linalg.norm(t1):.3g})")
    if not _parallel(plan.rotation.sum(axis=0), np.array([0.0, 0.0, 0.0, 1.0])):
        raise VsplanError("plan key 'rotation' does not end at the desired orientation (r(1) not along xi(I))")
    _check_initial_pose(plan, scale)
    worst, allowed = _largest_correction(plan)
    if worst > allowed:
        raise VsplanError(f"plan's image trajectory does not describe its camera path: the eq. 28 correction "
                          f"at an end is {worst:.3g} px (allowed {allowed:.3g} px)")
    _check_recorded_rms(plan)
    if plan.problem:
        _check_problem(plan)


def _check_initial_pose(plan: Plan, scale: float) -> None:
    est = plan.estimation
    if plan.problem:
        for key in ("t_ini", "xi_ini"):
            if key not in est:
                raise VsplanError(f"plan key 'estimation.{key}' is required in a plan file that carries "
                                  "'problem' (the estimated initial pose the trajectory starts from)")
    if "t_ini" in est:
        t_ini = np.array(numbers(est["t_ini"], "estimation.t_ini", (3,)))
        if np.linalg.norm(plan.translation[0] - t_ini) > ENDPOINT_TOLERANCE * scale:
            raise VsplanError("plan key 'translation' does not start at the estimated initial position "
                              f"'estimation.t_ini' (off by {np.linalg.norm(plan.translation[0] - t_ini):.3g})")
    if "xi_ini" in est:
        xi_ini = np.array(numbers(est["xi_ini"], "estimation.xi_ini", (4,)))
        if not _parallel(plan.rotation[0], xi_ini):
            raise VsplanError("plan key 'rotation' does not start at the estimated initial orientation "
                              "'estimation.xi_ini'")


def _parallel(r: np.ndarray, xi: np.ndarray) -> bool:
    """r and xi are the same orientation: proportional up to scale and sign (unit vectors)."""
    if np.linalg.norm(xi) == 0:
        return False
    u, v = r / np.linalg.norm(r), xi / np.linalg.norm(xi)
    return min(np.linalg.norm(u - v), np.linalg.norm(u + v)) <= ENDPOINT_TOLERANCE


def _largest_correction(plan: Plan) -> tuple[float, float]:
    """(largest eq. 28 correction at a = 0 or 1, the largest accepted), pixels."""
    worst = float(np.abs(_end_residuals(plan)).max())
    rms = _recorded_rms(plan)
    diagonal = float(np.hypot(*plan.image_size))
    factor = max(CORRECTION_RMS_FACTOR, np.sqrt(2 * len(plan.points_D)))
    return worst, factor * rms + max(CORRECTION_FLOOR_PX, CORRECTION_DIAGONAL * diagonal)


def _end_residuals(plan: Plan) -> np.ndarray:
    """(2n, 2) eq. 28 corrections at a = 0 and a = 1: the views minus the end projections, px."""
    return np.concatenate([plan.image_corrections(0.0), plan.image_corrections(1.0)])


def _recorded_rms(plan: Plan) -> float:
    rms = plan.estimation.get("reprojection_rms_px", 0.0)
    return number(rms, "estimation.reprojection_rms_px", 0.0) if rms is not None else 0.0


def _check_recorded_rms(plan: Plan) -> None:
    """The recorded reprojection RMS is the RMS of the file's own end residuals."""
    if plan.estimation.get("reprojection_rms_px") is None:
        return
    rms, residual_rms = _recorded_rms(plan), float(np.sqrt(np.mean(np.sum(_end_residuals(plan) ** 2, axis=1))))
    if abs(rms - residual_rms) > RMS_RELATIVE_TOLERANCE * max(rms, residual_rms) + RMS_ABSOLUTE_TOLERANCE_PX:
        raise VsplanError(f"plan key 'estimation.reprojection_rms_px' ({rms:.4g} px) is not the RMS of the "
                          f"file's own end residuals ({residual_rms:.4g} px)")


def _check_problem(plan: Plan) -> None:
    try:
        problem = problem_from_dict(plan.problem)
    except VsplanError as exc:
        raise VsplanError(f"plan key 'problem': {exc}") from None
    for key, mine, theirs in (("intrinsics", plan.K_hat, problem.intrinsics),
                              ("points_initial", plan.points_initial, problem.points_initial),
                              ("points_desired", plan.points_desired, problem.points_desired),
                              ("image_size", plan.image_size, problem.image_size)):
        if not np.array_equal(np.asarray(mine), np.asarray(theirs)):
            raise VsplanError(f"plan key '{key}' differs from 'problem.{key}'")


def content_digest(d: dict) -> str:
    """"sha256:" and the hex SHA-256 of the canonical JSON of `d` without its `digest` (keys
    sorted, no spaces, numbers as JSON writes them)."""
    body = {k: v for k, v in d.items() if k != "digest"}
    text = json.dumps(body, sort_keys=True, separators=(",", ":"), default=json_value)
    return "sha256:" + hashlib.sha256(text.encode("utf-8")).hexdigest()


def digest_status(d: dict) -> str:
    """"match", "mismatch" (edited after it was written) or "absent" for a plan-file dictionary."""
    if "digest" not in d:
        return "absent"
    return "match" if d["digest"] == content_digest(d) else "mismatch"


def json_value(value: Any) -> Any:
    """A numpy value as the plain Python value JSON writes (json.dumps `default`)."""
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, (np.floating, np.integer, np.bool_)):
        return value.item()
    raise TypeError(f"cannot serialise {type(value).__name__}")
