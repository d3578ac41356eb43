"""The plan: a certified (or not) camera trajectory and what it predicts, with the plan file.

A Plan is self-contained: it carries K_hat, the two views and the estimated object points, so
that the camera pose X_DC(a), the image points p_i(a) of eq. 28, their exact rate dp/da and the
depths can be evaluated at any a in [0, 1] without the problem; an abscissa outside [0, 1] is
refused (VsplanError). Two plans are equal when every field is. The plan file (JSON, format 1)
is documented in docs/formats.md.

A plan file checks itself on load (`plan_from_dict`): its schema here, then its boundary
conditions and consistency (vsplan.plan_integrity: K_hat valid, points in front of both end
cameras, t(1) = 0, r(1) ~ xi(I), t(0) and r(0) at the recorded estimate, small eq. 28
corrections, the recorded `problem` agreeing). The file carries the `problem` planned and a
`digest` of its content, so that `load_plan` warns when it was edited after it was written.
"""

from __future__ import annotations

import json
import warnings
from dataclasses import dataclass, field, fields
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np
from pydrake.math import RigidTransform, RotationMatrix

from vsplan.constraints import TrajectoryData, camera_frame_polynomials, image_corrections
from vsplan.errors import VsplanError
from vsplan.fileformat import (
    check_format, check_keys, choice, integer, mapping, numbers, read_mapping, sequence, string,
    write_text,
)
from vsplan.geometry import rotation_from_euler_parameters
from vsplan.plan_integrity import check_consistency, content_digest, digest_status, json_value
from vsplan.polynomials import derivative, evaluate
from vsplan.problem import MAX_POINTS
from vsplan.problem import intrinsics_matrix

FORMAT = 1
STATUSES = ("certified", "infeasible", "error", "ambiguous")
#: Round-off accepted beyond either end of the abscissa range [0, 1].
ABSCISSA_TOLERANCE = 1e-12
class EditedPlanWarning(UserWarning):
    """The plan file's digest does not match its content: it was edited after it was written."""


@dataclass(eq=False)
class Plan:
    """A planned trajectory in F_des with its certificate status.

    Attributes:
        status: "certified", "infeasible" or "error" (or "reference" for a trajectory built
            without planning, systems.reference.StraightLineTrajectory; plan files hold none).
        reason: one human-readable sentence on why.
        translation: (delta + 1, 3) power-basis coefficients of t(a), F_des, `units`.
        rotation: (gamma + 1, 4) coefficients of r(a) = (r1, r2, r3, r4), r4 scalar;
            R(a) = E(r(a)) / ||r(a)||^2 (eq. 17-18).
        points_D: (n, 3) estimated object points q_i in F_des, `units`.
        K_hat: (3, 3) intrinsics used, pixels.
        image_size: (width, height), pixels.
        points_initial, points_desired: (n, 2) the two views, pixels.
        units: "m" (metric scale given) or "normalized" (||t_ini|| = 1).
        estimation: method, reason, assumptions and residuals of the estimate.
        margins: verified minimum margins (see verification.Verification.margins).
        checks: every verified requirement as a plan-file entry (verification.Check.to_dict),
            with `index` None when read from a file written before it existed.
        timings_ms: estimate, build, solve, verify, total.
        solver: solver name, status and iterations.
        planner: the planner options used (the problem's, with any override).
        problem: the problem planned, as its dictionary (Problem.to_dict), or {} for a file
            written before the plan carried it.

    Equality compares every field (arrays element-wise), so a plan equals itself read back
    from its file.
    """

    status: str
    reason: str
    translation: np.ndarray
    rotation: np.ndarray
    points_D: np.ndarray
    K_hat: np.ndarray
    image_size: tuple[int, int]
    points_initial: np.ndarray
    points_desired: np.ndarray
    units: str
    estimation: dict = field(default_factory=dict)
    margins: dict = field(default_factory=dict)
    checks: list = field(default_factory=list)
    timings_ms: dict = field(default_factory=dict)
    solver: dict = field(default_factory=dict)
    planner: dict = field(default_factory=dict)
    problem: dict = field(default_factory=dict)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Plan):
            return NotImplemented
        return all(_equal(getattr(self, f.name), getattr(other, f.name)) for f in fields(self))

    @property
    def certified(self) -> bool:
        return self.status == "certified"

    @property
    def translation_degree(self) -> int:
        return self.translation.shape[0] - 1

    # --- evaluation: a scalar a or an array of N abscissae in [0, 1] ------------------------

    def translation_at(self, a: float | np.ndarray) -> np.ndarray:
        """Camera center t(a) in F_des, `units`: (3,), or (N, 3) for an array a."""
        return evaluate(self.translation, _abscissae(a))

    def rotation_at(self, a: float | np.ndarray) -> np.ndarray:
        """Camera axes R(a) in F_des (eq. 17): (3, 3), or (N, 3, 3) for an array a."""
        return rotation_from_euler_parameters(evaluate(self.rotation, _abscissae(a)))

    def camera_pose(self, a: float | np.ndarray) -> RigidTransform | list[RigidTransform]:
        """X_DC(a), the planned camera pose in F_des: one RigidTransform for a scalar a, a list
        of N for an array of N abscissae."""
        R, t = self.rotation_at(a), self.translation_at(a)
        if np.ndim(a) == 0:
            return RigidTransform(RotationMatrix(R), t)
        return [RigidTransform(RotationMatrix(Rk), tk) for Rk, tk in zip(R.reshape(-1, 3, 3), t.reshape(-1, 3))]

    @cached_property
    def _frame_polynomials(self) -> tuple[np.ndarray, np.ndarray]:
        """f_i of eq. 29 (n, D + 1, 3) and the eq. 28 corrections w_i (n, 2, 2), powers on axis 1."""
        traj = TrajectoryData(self.translation, np.zeros((self.translation.size, 0)), self.rotation)
        f, _ = camera_frame_polynomials(traj, self.K_hat, self.points_D)
        return f, image_corrections(f, self.points_initial, self.points_desired)

    def image_corrections(self, a: float | np.ndarray) -> np.ndarray:
        """The eq. 28 corrections w_i(a) added to the projections, pixels: (n, 2) or (N, n, 2)."""
        _, w = self._frame_polynomials
        return evaluate(w, _abscissae(a), axis=1)

    def image_points(self, a: float | np.ndarray) -> np.ndarray:
        """Planned image points p_i(a) of eq. 28, pixels: (n, 2), or (N, n, 2) for an array a."""
        f, w = self._frame_polynomials
        a = _abscissae(a)
        fa = evaluate(f, a, axis=1)  # (..., n, 3)
        return fa[..., :2] / fa[..., 2:3] + evaluate(w, a, axis=1)

    def image_points_rate(self, a: float | np.ndarray) -> np.ndarray:
        """dp_i/da of the planned image points (exact), pixels per unit abscissa, shaped as
        image_points."""
        f, w = self._frame_polynomials
        a = _abscissae(a)
        fa, dfa = evaluate(f, a, axis=1), evaluate(derivative(f, axis=1), a, axis=1)
        f3, df3 = fa[..., 2:3], dfa[..., 2:3]
        return (dfa[..., :2] * f3 - fa[..., :2] * df3) / f3 ** 2 + evaluate(derivative(w, axis=1), a, axis=1)

    def depths(self, a: float | np.ndarray) -> np.ndarray:
        """Planned depth of every point along the optical axis, `units`: (n,) or (N, n)."""
        f, _ = self._frame_polynomials
        a = _abscissae(a)
        r = evaluate(self.rotation, a)
        return evaluate(f, a, axis=1)[..., 2] / np.sum(r * r, axis=-1)[..., None]

    # --- file ---------------------------------------------------------------------------------

    def to_dict(self) -> dict:
        """The plan-file dictionary (format 1), with the `digest` of the rest of it."""
        d = {
            "format": FORMAT,
            "status": self.status,
            "reason": self.reason,
            "units": self.units,
            "translation": self.translation.tolist(),
            "rotation": self.rotation.tolist(),
            "points": self.points_D.tolist(),
            "intrinsics": self.K_hat.tolist(),
            "image_size": list(self.image_size),
            "points_initial": self.points_initial.tolist(),
            "points_desired": self.points_desired.tolist(),
            "estimation": self.estimation,
            "margins": self.margins,
            "checks": self.checks,
            "timings_ms": self.timings_ms,
            "solver": self.solver,
            "planner": self.planner,
        }
        if self.problem:
            d["problem"] = self.problem
        return d | {"digest": content_digest(d)}

    def save(self, path: str | Path, inputs: tuple = ()) -> None:
        """Write the plan file atomically as a plain file (rules in docs/formats.md).

        Args:
            path: the plan file.
            inputs: files the plan was made from, which `path` must not replace.
        """
        write_text(path, self.to_json(), inputs)

    def to_json(self) -> str:
        """The plan file's text (JSON, indented, ending in a newline)."""
        return json.dumps(self.to_dict(), indent=2, default=json_value) + "\n"


_REQUIRED = ("status", "reason", "translation", "rotation", "points", "intrinsics", "image_size",
             "points_initial", "points_desired", "units")
_OPTIONAL = ("format", "estimation", "margins", "checks", "timings_ms", "solver", "planner", "problem",
             "digest")
UNITS = ("m", "normalized")


def plan_from_dict(d: Any) -> Plan:
    """Validate a plan-file dictionary into a Plan.

    Raises:
        VsplanError: one-line message naming the dotted key.
    """
    if not isinstance(d, dict):
        raise VsplanError("a plan must be a mapping of keys (status, translation, ...)")
    check_keys(d, "", _REQUIRED + _OPTIONAL, _REQUIRED)
    check_format(d, FORMAT, "plan", required=False)
    status = choice(d["status"], "status", STATUSES)
    T = _matrix(d["translation"], "translation", 3)
    R = _matrix(d["rotation"], "rotation", 4)
    q = _matrix(d["points"], "points", 3)
    p_ini = _matrix(d["points_initial"], "points_initial", 2)
    p_des = _matrix(d["points_desired"], "points_desired", 2)
    if len(q) > MAX_POINTS:
        raise VsplanError(f"plan key 'points' has {len(q)} points: at most {MAX_POINTS} are accepted")
    if not (len(q) == len(p_ini) == len(p_des)):
        raise VsplanError("plan keys 'points', 'points_initial' and 'points_desired' differ in length")
    K = _intrinsics(d["intrinsics"])
    size = sequence(d["image_size"], "image_size")
    if len(size) != 2:
        raise VsplanError("plan key 'image_size' must be two positive integers [width, height]")
    size = tuple(integer(v, f"image_size[{i}]", 1, 100_000) for i, v in enumerate(size))
    if R.shape[0] < 2 or np.linalg.norm(R[0]) == 0 or np.linalg.norm(R.sum(axis=0)) == 0 \
            or R[0] @ R.sum(axis=0) < 0:
        raise VsplanError("plan key 'rotation' must be gamma + 1 >= 2 4-vectors with non-zero Euler "
                          "parameters at a = 0 and a = 1 and a non-negative dot product between them")
    checks = [{"index": None} | mapping(c, f"checks[{i}]") for i, c in enumerate(sequence(d.get("checks"), "checks"))]
    failed = [i for i, c in enumerate(checks) if c.get("passed") != True]  # noqa: E712 (numpy bool too)
    if status == "certified" and failed:
        raise VsplanError(f"plan has status 'certified' but 'checks[{failed[0]}]' did not pass")
    if status == "certified" and not checks:
        raise VsplanError("plan has status 'certified' but no 'checks'")
    plan = Plan(status=status, reason=string(d["reason"], "reason"), translation=T, rotation=R,
                points_D=q, K_hat=K, image_size=size, points_initial=p_ini, points_desired=p_des,
                units=choice(d["units"], "units", UNITS),
                estimation=mapping(d.get("estimation"), "estimation"),
                margins=mapping(d.get("margins"), "margins"), checks=checks,
                timings_ms=mapping(d.get("timings_ms"), "timings_ms"),
                solver=mapping(d.get("solver"), "solver"), planner=mapping(d.get("planner"), "planner"),
                problem=mapping(d.get("problem"), "problem"))
    check_consistency(plan)
    return plan


def load_plan(path: str | Path) -> Plan:
    """Read and validate a plan file (JSON whatever its name; rules in docs/formats.md); warn
    (EditedPlanWarning) when its digest does not match its content.

    Raises:
        VsplanError: one line naming the file and the offending key.
    """
    plan, digest = read_plan_file(path)
    if digest == "mismatch":
        warnings.warn(f"{path}: the plan file was edited after it was written (its digest does not match)",
                      EditedPlanWarning, stacklevel=2)
    return plan


def read_plan_file(path: str | Path) -> tuple[Plan, str]:
    """The validated plan of a plan file and its digest status ("match", "mismatch", "absent").

    Raises:
        VsplanError: one line naming the file and the offending key.
    """
    path = Path(path)
    d = read_mapping(path, "plan file", syntax="json")
    try:
        return plan_from_dict(d), digest_status(d)
    except VsplanError as exc:
        raise VsplanError(f"{path}: {exc}") from None


def _intrinsics(value: Any) -> np.ndarray:
    try:
        return intrinsics_matrix(value)
    except VsplanError as exc:
        raise VsplanError(f"plan key {exc}") from None


def _matrix(value: Any, key: str, columns: int) -> np.ndarray:
    rows = numbers(value, key, (None, columns))
    return np.array(rows, dtype=float).reshape(len(rows), columns)


def _abscissae(a: float | np.ndarray) -> np.ndarray:
    """a as floats, refused (VsplanError) outside [0, 1] beyond round-off: no extrapolation."""
    a = np.asarray(a, float)
    outside = ~((a >= -ABSCISSA_TOLERANCE) & (a <= 1.0 + ABSCISSA_TOLERANCE))
    if outside.any():
        raise VsplanError(f"abscissa a = {a[outside].flat[0]:g} is outside the path's range [0, 1]")
    return np.clip(a, 0.0, 1.0)


def _equal(x: Any, y: Any) -> bool:
    """Equality of plan fields: arrays element-wise, containers entry by entry."""
    if isinstance(x, np.ndarray) or isinstance(y, np.ndarray):
        return np.shape(x) == np.shape(y) and bool(np.array_equal(x, y))
    if isinstance(x, dict) and isinstance(y, dict):
        return x.keys() == y.keys() and all(_equal(x[k], y[k]) for k in x)
    if isinstance(x, (list, tuple)) and isinstance(y, (list, tuple)):
        return len(x) == len(y) and all(_equal(u, v) for u, v in zip(x, y))
    return bool(x == y)
