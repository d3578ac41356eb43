"""The real run's margins with the path deviation: what `planner.uncertainty: robust` checks
beyond the scale range (docs/method.md, "Beyond the scale: the path deviation").

At a scale s of the range (vsplan.robust) the camera center and the camera points o_j follow
x_j(a) = t(a) / s + R(a) o_j + d_j(a) relative to the real target, the deviation d_j bounded to
first order by vsplan.path_deviation. At DENSE abscissae and every verification scale:

- obstacle k (center c, radius rho), point j: ||x_j - c|| >= u'(x_j - c) = ||x^_j - c|| + u'd_j
  with u the unit vector from c to the planned x^_j = t / s + R o_j, so the clearance is at
  least ||x^_j - c|| - rho - max(-u'd_j), the last term `DeviationBounds.along` (a linear
  function's exact worst corner of the calibration box plus its 99 % noise interval);
- the sight line from the camera center to a target point q_i / s: with p* its point closest to
  c and u the unit vector from c to p*, every point of the segment has u'(p - c) >= ||p* - c||;
  the real segment's ends are the camera moved by d_0 and the true point, q_i / s moved by e_i
  (the points' own error beyond the scale), so its point p(mu), mu in [0, 1], moves by
  (1 - mu) d_0 + mu e_i, and with u the unit vector from c to p(mu) the real point keeps
  ||p' - c|| >= ||p(mu) - c|| - (1 - mu) B(-u'd_0) - mu B(-u'e_i), B the 99 % directional bound;
  the smallest over the segment's points (SEGMENT_SAMPLES and its closest one) bounds the real
  clearance. A sight line whose closest point is the
  camera itself is the camera's check (left out when the sight-line clearance is not the larger;
  when every sight line to a sphere is so, there is no sight-line check for it), so that a camera
  shortfall does not widen the sight lines' clearance too;
- workspace half-space k: d'(x_0 - o) - w >= d'(x^_0 - o) - w - max(-d'd_0).

Each check keeps its smallest value over the abscissae and scales. Between two samples of the
deviation the larger of their bounds is used; the planned positions are evaluated at every
abscissa. This is a first-order bound checked on a grid, not a certificate: it is reported as
the kinds "obstacle_path", "occlusion_path" and "workspace_path".
"""

from __future__ import annotations

import numpy as np

from vsplan.estimation.uncertainty import Linearization, Uncertainty
from vsplan.geometry import rotation_from_euler_parameters
from vsplan.path_deviation import DeviationBounds, directional_bound
from vsplan.polynomials import evaluate
from vsplan.problem import Problem
from vsplan.robust import ROBUST_MODES, verification_scales
from vsplan.verification import Check

#: Abscissae of the planned positions, ends included.
DENSE = 257
#: Points of each sight line at which its real clearance is bounded (besides its closest one).
SEGMENT_SAMPLES = 17
#: Path allowances below this are round-off of noise-free data, problem units.
NEGLIGIBLE = 1e-6
#: The kinds of the checks made here; each widens its own margin in vsplan.planner.allowance
#: (the camera's obstacle clearance, the sight lines' clearance, the workspace distances).
PATH_KINDS = ("obstacle_path", "occlusion_path", "workspace_path")
#: The exact check of each path check's margin (vsplan.verification).
EXACT_KIND = {"obstacle_path": "obstacle", "occlusion_path": "occlusion", "workspace_path": "workspace"}


def path_checks_apply(problem: Problem, lin: Linearization | None) -> bool:
    """Whether a certified plan of the problem gets the path checks: a robust mode, an error
    model (metric units, parallax) and an obstacle or a workspace."""
    return (problem.planner.uncertainty in ROBUST_MODES and lin is not None
            and bool(problem.obstacles or problem.workspace))


def path_checks(problem: Problem, uncertainty: Uncertainty, bounds: DeviationBounds | None,
                points_D: np.ndarray, translation: np.ndarray, rotation: np.ndarray) -> list[Check]:
    """The obstacle, sight-line (planner.occlusion) and workspace margins of the real run with
    the path deviation, in true units (module docstring); [] without deviation bounds.

    Args:
        problem: the problem as the user gave it (its clearance, obstacles, workspace).
        uncertainty: the estimate's uncertainty (its scale range).
        bounds: the plan's deviation bounds (vsplan.path_deviation.deviation_bounds).
        points_D: (n, 3) the estimated points, F_des.
        translation, rotation: the plan's coefficients of t(a) and r(a).
    """
    if bounds is None:
        return []
    a = np.union1d(np.linspace(0.0, 1.0, DENSE), [h.at for h in problem.workspace if h.at is not None])
    t = evaluate(np.asarray(translation, float), a)
    lever = np.einsum("sij,mj->smi", rotation_from_euler_parameters(evaluate(np.asarray(rotation, float), a)),
                      np.vstack([np.zeros(3), np.reshape(problem.planner.camera_points, (-1, 3))]))
    worst: dict[tuple[str, int], Check] = {}  # per kind and index, over the scales
    for s in verification_scales(problem, uncertainty):
        for check in _checks_at_scale(problem, bounds, a, (t / s)[:, None] + lever, np.asarray(points_D, float) / s):
            kept = worst.setdefault((check.kind, check.index), check)
            if check.value - check.required < kept.value - kept.required:
                worst[(check.kind, check.index)] = check
    return list(worst.values())


def _checks_at_scale(problem: Problem, bounds: DeviationBounds, a: np.ndarray, x: np.ndarray,
                     targets: np.ndarray) -> list[Check]:
    """The checks for planned positions x (A, m, 3) of the center and camera points and the
    target points (n, 3), true units."""
    clearance = problem.planner.obstacle_clearance
    camera_covered = problem.planner.sight_clearance <= clearance
    out = []
    for k, ob in enumerate(problem.obstacles):
        c = np.asarray(ob.center, float)
        offset = x - c
        distance = np.linalg.norm(offset, axis=-1)
        u = offset / np.maximum(distance, 1e-300)[..., None]
        value = (distance - ob.radius - bounds.along(a, u)).min(axis=1)
        out.append(_minimum(f"obstacle {k} with the path deviation", "obstacle_path", a, value, clearance, k))
        sight = (_sight_margins(bounds, a, x[:, 0], targets, c, camera_covered)
                 if problem.planner.occlusion and len(targets) else None)
        if sight is not None and np.isfinite(sight).any():
            out.append(_minimum(f"sight lines clear of obstacle {k} with the path deviation", "occlusion_path",
                                a, sight - ob.radius, problem.planner.sight_clearance, k))
    for k, h in enumerate(problem.workspace):
        d = np.asarray(h.direction, float)  # a unit vector (vsplan.problem)
        loss = bounds.along(a, np.broadcast_to(d, (len(a), 1, 3)), point=0)[:, 0]
        slack = (x[:, 0] - np.asarray(h.origin, float)) @ d - h.distance - loss
        if h.at is not None:
            slack = np.where(a == h.at, slack, np.inf)
        out.append(_minimum(f"workspace {k} with the path deviation", "workspace_path", a, slack, 0.0, k))
    return out


def _sight_margins(bounds: DeviationBounds, a: np.ndarray, camera: np.ndarray, targets: np.ndarray,
                   c: np.ndarray, camera_covered: bool) -> np.ndarray:
    """(A,) the smallest lower bound over the targets of the real sight lines' distance from c
    (module docstring), camera (A, 3), targets (n, 3) at the scale checked: at SEGMENT_SAMPLES
    points p(mu) of each segment and its closest one, ||p - c|| less (1 - mu) B(-u'd_0) +
    mu B(-u'e_i) with u the unit vector from c to p. Only the sight lines that can hold the
    smallest are bounded so (the others are inf): one whose closest distance less its largest
    loss exceeds another's closest distance cannot. With camera_covered, the sight lines
    closest at the camera are left to the camera's check (inf)."""
    v = targets[None] - camera[:, None]  # (A, n, 3)
    closest_mu = np.clip(np.sum((c - camera[:, None]) * v, axis=-1) / np.maximum(np.sum(v * v, axis=-1), 1e-300),
                         0.0, 1.0)
    closest = np.linalg.norm(camera[:, None] + closest_mu[..., None] * v - c, axis=-1)
    if camera_covered:
        closest = np.where(closest_mu > 0.0, closest, np.inf)
    largest_loss = np.maximum(bounds.envelope(a)[:, :1], bounds.target_bounds[None])
    margins = np.full(closest.shape, np.inf)
    ia, ii = np.nonzero(np.isfinite(closest) & (closest - largest_loss <= closest.min()))
    mu = np.concatenate([np.broadcast_to(np.linspace(0.0, 1.0, SEGMENT_SAMPLES), (ia.size, SEGMENT_SAMPLES)),
                         closest_mu[ia, ii, None]], axis=1)  # (K, M)
    offset = camera[ia, None] + mu[..., None] * v[ia, ii, None] - c  # (K, M, 3)
    distance = np.linalg.norm(offset, axis=-1)
    u = offset / np.maximum(distance, 1e-300)[..., None]
    camera_loss = bounds.along(a[ia], u, point=0)
    target_loss = directional_bound(u, bounds.target_spread[ii, None], bounds.target_moved[ii, None])
    margins[ia, ii] = (distance - (1.0 - mu) * camera_loss - mu * target_loss).min(axis=1)
    return margins.min(axis=1)


def _minimum(name: str, kind: str, a: np.ndarray, values: np.ndarray, required: float, index: int) -> Check:
    """The check of the smallest of the values (one per abscissa)."""
    i = int(np.argmin(values))
    return Check(name, kind, float(values[i]), float(a[i]), float(required), index)
