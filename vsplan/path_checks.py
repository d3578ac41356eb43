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
- workspace half-space k: d'(x_0 - o) - w >= d'(x^_0 - o) - w - max(-d'd_0);
- the depth of point i (planner.min_depth): with the real orientation exp([w]x) R(a), axis r_3
  the third column of R(a), and v = (q_i - t) / s, the real depth r_3'(v + e_i - d_0) -
  r_3'(w x v) is to first order z + r_3'(e_i - d_0) + (r_3 x v)'w: linear in the joint vector
  x_i = [w; d_0; e_i; omega] of `DeviationBounds.linear_bound`, whose 99 % bound (with the
  correlation of the pose deviation and e_i, which the same parameters drive) is the loss;
- the viewing angle of point i with normal n (`problem.viewing_angle`): with the line of sight
  l = (t - q_i) / s, its length L, unit l^ and angle theta = angle(n, l^), the real line of sight
  l + d_0 - e_i and the real normal exp([omega]x) n (omega the error of the estimated model
  rotation; zero for `desired`-frame normals, given in the true F_des) turn theta by
  -(m'(d_0 - e_i) / L + (n x l^)'omega) / sin(theta), m = n - cos(theta) l^ (||m|| = sin theta):
  linear in x_i again (below sin(theta) = SMALL_SINE, the sum of the norm bounds). The real
  angle must not exceed max_deg, or, since every point was measured within max_deg in both real
  views, the real angle at a measured view: the margin is the largest of max_deg - theta - B and,
  for each end a_e, theta(a_e) - theta - B_e with B_e the bound of the difference of the two
  angles' changes (the same parameters at a and a_e, their cross covariance): 0 at the ends.

Each check keeps its smallest value over the abscissae and scales. Between two samples of the
deviation the larger of their bounds is used (for the depth and the viewing angle, the
deviation interpolated linearly: `DeviationBounds.linear_bound`); neither is exact there, as
the deviation is smooth but not linear in a. The planned positions are evaluated at every
abscissa. This is a first-order bound checked on a grid, not a certificate: it is reported as
the kinds "obstacle_path", "occlusion_path", "workspace_path", "depth_path" and "viewing_path"
(the viewing margin in degrees, the others in true units).
"""

from __future__ import annotations

import numpy as np

from vsplan.estimation.uncertainty import Linearization, Uncertainty, norm_bound
from vsplan.geometry import rotation_from_euler_parameters
from vsplan.path_deviation import DeviationBounds, directional_bound
from vsplan.polynomials import evaluate
from vsplan.problem import Problem
from vsplan.robust import ROBUST_MODES, verification_scales
from vsplan.verification import Check
from vsplan.viewing import normals_desired

#: Abscissae of the planned positions, ends included.
DENSE = 257
#: Points of each sight line at which its real clearance is bounded (besides its closest one).
SEGMENT_SAMPLES = 17
#: Path allowances below this are round-off of noise-free data, problem units.
NEGLIGIBLE = 1e-6
#: The kinds of the checks made here; each widens its own margin in vsplan.planner.allowance
#: (the camera's obstacle clearance, the sight lines' clearance, the workspace distances).
PATH_KINDS = ("obstacle_path", "occlusion_path", "workspace_path", "depth_path", "viewing_path")
#: The exact check of each path check's margin (vsplan.verification).
EXACT_KIND = {"obstacle_path": "obstacle", "occlusion_path": "occlusion", "workspace_path": "workspace",
              "depth_path": "depth", "viewing_path": "viewing"}
#: Below this sin(theta) the viewing angle's change is bounded by the norms (its direction is
#: not defined at theta = 0, where the margin is the whole limit).
SMALL_SINE = 1e-6


def path_checks_apply(problem: Problem, lin: Linearization | None) -> bool:
    """Whether a certified plan of the problem gets the path checks: a robust mode and an error
    model (metric units, parallax) that is not exact (`Linearization.exact`: noise-free data
    and no calibration box leave nothing to deviate); every problem has a depth margin."""
    return problem.planner.uncertainty in ROBUST_MODES and lin is not None and not lin.exact


def path_checks(problem: Problem, uncertainty: Uncertainty, bounds: DeviationBounds | None,
                points_D: np.ndarray, translation: np.ndarray, rotation: np.ndarray) -> list[Check]:
    """The obstacle, sight-line (planner.occlusion), workspace, depth and viewing-angle margins of
    the real run with the path deviation, in true units and degrees (module docstring); []
    without deviation bounds.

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
    R = rotation_from_euler_parameters(evaluate(np.asarray(rotation, float), a))
    lever = np.einsum("sij,mj->smi", R, np.vstack([np.zeros(3), np.reshape(problem.planner.camera_points, (-1, 3))]))
    points_D = np.asarray(points_D, float)
    normals = normals_desired(problem, points_D)
    worst: dict[tuple[str, int], Check] = {}  # per kind and index, over the scales
    for s in verification_scales(problem, uncertainty):
        x, targets = (t / s)[:, None] + lever, points_D / s
        checks = _checks_at_scale(problem, bounds, a, x, targets)
        if bounds.has_joint:
            checks += _depth_checks(problem, bounds, a, x[:, 0], R[:, :, 2], targets)
        if bounds.has_joint and normals is not None and problem.viewing_angle.path_check:
            checks += _viewing_checks(problem.viewing_angle.max_deg, bounds, a, x[:, 0], targets, normals)
        for check in checks:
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


def _depth_checks(problem: Problem, bounds: DeviationBounds, a: np.ndarray, camera: np.ndarray, axis: np.ndarray,
                  targets: np.ndarray) -> list[Check]:
    """The real depth of every point (module docstring): the planned depth r_3'(q_i - t) / s less
    the bound of its change, camera (A, 3) and optical axis r_3 (A, 3) at the abscissae a, targets
    (n, 3) at the scale checked."""
    v = targets[None] - camera[:, None]  # (A, n, 3)
    r3 = np.broadcast_to(axis[:, None], v.shape)
    u = np.concatenate([np.cross(r3, v), -r3, r3, np.zeros_like(v)], axis=-1)
    values = np.einsum("anj,anj->an", v, r3) - bounds.linear_bound(a, u)
    return [_minimum(f"depth of point {i} with the path deviation", "depth_path", a, values[:, i],
                     problem.planner.min_depth, i) for i in range(len(targets))]


def _viewing_checks(max_deg: float, bounds: DeviationBounds, a: np.ndarray, camera: np.ndarray, targets: np.ndarray,
                    normals: np.ndarray) -> list[Check]:
    """The real viewing-angle margin (degrees) of every point with a normal (module docstring):
    the largest of max_deg - theta - B and, for each end, theta(a_e) - theta - B_e; camera (A, 3)
    at the abscissae a (whose first and last are 0 and 1), targets (n, 3) at the scale checked,
    normals (n, 3) in F_des (NaN rows without one)."""
    has = ~np.isnan(normals).any(axis=1)
    n = np.where(has[:, None], normals, 0.0)
    sight = camera[:, None] - targets[None]  # (A, n, 3)
    length = np.linalg.norm(sight, axis=-1)
    unit = sight / np.maximum(length, 1e-300)[..., None]
    cosine = np.clip(np.einsum("anj,nj->an", unit, n), -1.0, 1.0)
    sine = np.sqrt(1.0 - cosine ** 2)
    turning = sine >= SMALL_SINE
    safe = np.where(turning, sine, 1.0)[..., None]
    m = (n[None] - cosine[..., None] * unit) / safe
    u = np.concatenate([np.zeros_like(unit), m / length[..., None], -m / length[..., None],
                        np.cross(n[None], unit) / safe], axis=-1) * turning[..., None]
    theta = np.degrees(np.arccos(cosine))
    norms = ((bounds.envelope(a)[:, :1] + bounds.target_bounds[None]) / length
             + norm_bound(bounds.normal_spread, bounds.normal_moved))
    loss = np.degrees(np.where(turning, bounds.linear_bound(a, u), norms))
    margin = max_deg - theta - loss
    for e, k in ((0, 0), (len(bounds.a) - 1, -1)):
        ends = np.broadcast_to(u[k], u.shape)
        change = np.degrees(bounds.linear_bound(a, u, end=e, v=ends))
        margin = np.maximum(margin, np.where(turning & turning[k], theta[k] - theta - change, -np.inf))
    return [_minimum(f"viewing angle of point {i} with the path deviation (margin to {max_deg:.4g} deg)",
                     "viewing_path", a, margin[:, i], 0.0, int(i)) for i in np.flatnonzero(has)]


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
