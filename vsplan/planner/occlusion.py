"""Separating half-spaces for the sight lines from the camera center to the target points.

The sight line [t(a), q_i] stays clear of the sphere (c, rho) on a sub-interval if one half-space
{x : m'(x - c) >= rho} holds both the camera center t(a) for every a of the piece and q_i: the
half-space is convex, so it holds every segment between them. The camera part
m'(t(a) - c) - rho is a polynomial affine in the free coefficients, certified like the camera's
own separating planes (`separation`); the point part m'(q_i - c) >= rho is a number, made to
hold when m is chosen. Each (sub-interval, point) has its own normal m: the direction from c
to the closest point of the convex hull of samples of a reference trajectory on the piece and
q_i (the best separating plane of those samples). Between convex steps the normals are re-aimed
at the current solution where it satisfies the new half-space, as `separation.reaimed_normals`
does. A trajectory without free coefficients is certified exactly instead
(`fixed_sight_line_family`).
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import nnls

from vsplan.certificates import normalize, polynomial_minima
from vsplan.constraints import PolynomialFamily, TrajectoryData
from vsplan.planner.state import BACKOFF_UNITS
from vsplan.polynomials import difference, evaluate, product, reparametrization_matrix, reparametrize
from vsplan.problem import Problem
from vsplan.sight_lines import sight_line_polynomials, unit_interval_roots_of

#: Samples of the reference trajectory per sub-interval whose hull (with q_i) aims a normal.
SAMPLES = 5

#: Per obstacle: (pieces, n_points, 3) unit normals and (pieces + 1,) sub-interval ends.
SightLines = tuple[list[np.ndarray], list[np.ndarray]]


def occluding(problem: Problem) -> bool:
    """Whether the sight lines are constrained: planner.occlusion and at least one sphere."""
    return bool(problem.planner.occlusion and problem.obstacles)


def inflated_radius(problem: Problem, radius: float) -> float:
    """rho: the sphere radius plus the planner's clearance and the SDP's backoff, problem units."""
    return radius + problem.planner.obstacle_clearance + BACKOFF_UNITS


def closest_hull_point(vertices: np.ndarray, center: np.ndarray) -> np.ndarray:
    """The point of the convex hull of the vertices (m, 3) closest to the center (3,): the
    barycentric weights by non-negative least squares, with a heavily weighted sum-to-one row."""
    rel = np.asarray(vertices, float) - center
    weight = 1e3 * (1.0 + np.abs(rel).max())
    A = np.vstack([rel.T, np.full(len(rel), weight)])
    w, _ = nnls(A, np.array([0.0, 0.0, 0.0, weight]))
    w /= max(w.sum(), 1e-300)
    return center + rel.T @ w


def hull_normals(samples: np.ndarray, points: np.ndarray, center: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray]:
    """Normals from the center to the closest point of hull(samples of piece p, q_i).

    Args:
        samples: (pieces, SAMPLES, 3) camera centers on each sub-interval.
        points: (n, 3) target points.
        center: (3,) sphere center.

    Returns:
        (pieces, n, 3) unit normals (toward q_i where the hull holds the center) and (pieces, n)
        distances from the center to the hull.
    """
    normals = np.zeros((len(samples), len(points), 3))
    distances = np.zeros((len(samples), len(points)))
    for p, piece in enumerate(samples):
        for i, q in enumerate(points):
            w = closest_hull_point(np.vstack([piece, q]), center) - center
            distances[p, i] = np.linalg.norm(w)
            normals[p, i] = w / distances[p, i] if distances[p, i] > 0.0 else unit(q - center)
    return normals, distances


def unit(w: np.ndarray) -> np.ndarray:
    """w / ||w||, or "up" in F_des (camera -y) for a zero vector."""
    norm = np.linalg.norm(w)
    return w / norm if norm > 0.0 else np.array([0.0, -1.0, 0.0])


def turned_toward(n: np.ndarray, direction: np.ndarray, cosine: float) -> np.ndarray:
    """The unit vector closest to n whose cosine with the unit `direction` is at least `cosine`
    (n itself when it already is; `direction` when cosine > 1, nothing qualifying)."""
    if n @ direction >= cosine:
        return n
    if cosine >= 1.0:
        return direction
    side = n - (n @ direction) * direction
    if np.linalg.norm(side) <= 1e-9:  # n opposite to the direction: any side will do
        side = np.cross(direction, [1.0, 0.0, 0.0] if abs(direction[0]) < 0.9 else [0.0, 1.0, 0.0])
    side = unit(side)
    return cosine * direction + np.sqrt(1.0 - cosine ** 2) * side


def piece_samples(coefficients: np.ndarray, breaks: np.ndarray) -> np.ndarray:
    """(pieces, SAMPLES, 3) points of t(a) evenly spread on each sub-interval."""
    lo, hi = breaks[:-1], breaks[1:]
    a = np.linspace(lo, hi, SAMPLES).T.reshape(-1)
    return evaluate(coefficients, a).reshape(len(lo), SAMPLES, 3)


def initial_sight_lines(problems: list[Problem], points: np.ndarray, coefficients: np.ndarray,
                        breaks: list[np.ndarray]) -> SightLines | None:
    """Sight-line normals on the camera's own sub-intervals, aimed at a reference trajectory.

    The reference t(a) (`coefficients`, (delta + 1, 3)) is the solution of a step with the
    camera's own half-spaces only (it has made its detour). Where the hull of its samples on a
    piece and q_i clears the sphere, m points at the hull's closest point; elsewhere m is the
    direction from c to the piece (the mean of its samples' directions) turned toward q_i just
    enough that m'(q_i - c) >= rho.

    c is the first problem's sphere center and rho the largest `robust_radius` over the
    problems (one per certified scale, vsplan.robust), so that m'(q_i - c_s) >= rho_s holds at
    every scale: a normal that clears q_i at one scale only would make the step infeasible.

    Returns:
        (normals, breaks) per obstacle, or None when the sight lines are not constrained.
    """
    if not occluding(problems[0]):
        return None
    points = np.reshape(points, (-1, 3))
    out = []
    for k, ob in enumerate(problems[0].obstacles):
        c, rho = np.asarray(ob.center, float), robust_radius(problems, k)
        samples = piece_samples(coefficients, breaks[k])
        normals, distances = hull_normals(samples, points, c)
        for p, i in zip(*np.nonzero(distances < rho)):
            toward = unit(np.sum([unit(w) for w in samples[p] - c], axis=0))
            q = points[i] - c
            normals[p, i] = turned_toward(toward, unit(q), (1.0 + 1e-9) * rho / max(np.linalg.norm(q), 1e-300))
        out.append(normals)
    return out, list(breaks)


def robust_radius(problems: list[Problem], k: int) -> float:
    """The largest rho_s + ||c_s - c|| over the problems of obstacle k (c the first problem's
    center): a half-space m'(x - c) >= that radius holds m'(x - c_s) >= rho_s for every s."""
    c = np.asarray(problems[0].obstacles[k].center, float)
    return max(inflated_radius(q, q.obstacles[k].radius) + float(np.linalg.norm(np.asarray(q.obstacles[k].center) - c))
               for q in problems)


def sight_line_family(traj: TrajectoryData, k: int, center: np.ndarray, rho: float, normals: np.ndarray,
                      breaks: np.ndarray, points: np.ndarray) -> PolynomialFamily:
    """m_pi'(t(a) - c) - rho on each sub-interval p (reparametrized to s in [0, 1]) for every
    point i, unnormalized; ordered piece by piece, point by point.

    Where m_pi'(q_i - c) < rho (q_i itself within the clearance) no half-space of that normal
    clears the sight line: the member is that negative constant, labeled infeasible.
    """
    offset, gain, point_slack = sight_line_rows(traj, center, rho, normals, breaks, points)
    n = normals.shape[1]
    labels = []
    for j, slack in enumerate(point_slack):
        p, i = divmod(j, n)
        labels.append(f"sight line to point {i} clear of obstacle {k} on a in "
                      f"[{breaks[p]:.3g}, {breaks[p + 1]:.3g}]"
                      + (f" (infeasible: point {i} is within the clearance of obstacle {k})" if slack < 0.0 else ""))
    return PolynomialFamily(offset, gain, labels, "occlusion")


def sight_line_rows(traj: TrajectoryData, center: np.ndarray, rho: float, normals: np.ndarray,
                    breaks: np.ndarray, points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(offset, gain, point slack) of `sight_line_family`'s members, without their labels (the
    re-aim between steps needs only the coefficients)."""
    points = np.reshape(points, (-1, 3))
    pieces, n = normals.shape[:2]
    m = normals.reshape(-1, 3)
    offset = m @ traj.C0.T
    offset[:, 0] -= m @ center + rho
    gain = np.einsum("knx,jn->jkx", traj.translation_gain(), m)
    T = np.stack([reparametrization_matrix(traj.C0.shape[0] - 1, float(breaks[p]), float(breaks[p + 1]))
                  for p in range(pieces)])
    piece = np.repeat(np.arange(pieces), n)
    offset = np.einsum("jkl,jl->jk", T[piece], offset)
    gain = np.einsum("jkl,jlx->jkx", T[piece], gain)
    point_slack = np.einsum("jn,jn->j", m, np.tile(points, (pieces, 1)) - center) - rho
    blocked = point_slack < 0.0
    offset[blocked], gain[blocked] = 0.0, 0.0
    offset[blocked, 0] = point_slack[blocked]
    return offset, gain, point_slack


def occlusion_families(problem: Problem, traj: TrajectoryData, points: np.ndarray,
                       sight: SightLines | None) -> list[PolynomialFamily]:
    """One normalized family per obstacle: the sight-line half-spaces (none without `sight`)."""
    if sight is None:
        return []
    return [normalize(sight_line_family(traj, k, np.asarray(ob.center, float), inflated_radius(problem, ob.radius),
                                        sight[0][k], sight[1][k], points))
            for k, ob in enumerate(problem.obstacles)]


def reaimed_sight_lines(problems: list[Problem], traj: TrajectoryData, points: np.ndarray, x: np.ndarray,
                        sight: SightLines | None) -> SightLines | None:
    """Aim each sight-line normal at the solution x (the hull of its samples on the piece and
    q_i, for the first problem's sphere), where x satisfies the new half-space on the whole
    sub-interval and q_i does too for every problem given (the problem at each certified scale,
    vsplan.robust), so that the next step stays feasible and the cost cannot increase."""
    if sight is None:
        return None
    points = np.reshape(points, (-1, 3))
    coefficients = traj.C0 + (traj.M @ x).reshape(traj.C0.shape)
    new = []
    for k, ob in enumerate(problems[0].obstacles):
        breaks = sight[1][k]
        candidates, _ = hull_normals(piece_samples(coefficients, breaks), points, np.asarray(ob.center, float))
        keep = np.ones(candidates.shape[:2], bool)
        for problem in problems:
            c, rho = np.asarray(problem.obstacles[k].center, float), inflated_radius(problem, problem.obstacles[k].radius)
            rows = PolynomialFamily(*sight_line_rows(traj, c, rho, candidates, breaks, points)[:2], [], "occlusion")
            keep &= polynomial_minima(rows.coefficients(x))[0].reshape(keep.shape) >= BACKOFF_UNITS
        new.append(np.where(keep[..., None], candidates, sight[0][k]))
    return new, sight[1]


def fixed_sight_line_family(problem: Problem, points: np.ndarray, traj: TrajectoryData) -> PolynomialFamily:
    """Exact sight-line conditions of a trajectory without free coefficients, unnormalized.

    [0, 1] is cut where the closest point of [t(a), q_i] to c changes between the camera end,
    the interior and q_i (roots of s = (c - t)'(q - t) and of s - ||q - t||^2, see
    vsplan.sight_lines); on each piece the squared distance minus rho^2 (times ||q - t||^2 in
    the interior) is a polynomial, non-negative there exactly when the sight line clears the
    sphere with the clearance (rho = radius + clearance + backoff).
    """
    t = np.asarray(traj.C0, float)
    rows = []
    for k, ob in enumerate(problem.obstacles if problem.planner.occlusion else []):
        c, rho = np.asarray(ob.center, float), inflated_radius(problem, ob.radius)
        uu, uvs, vvs = sight_line_polynomials(t, points, c)
        for i, (q, uv, vv) in enumerate(zip(np.reshape(points, (-1, 3)), uvs, vvs)):
            pieces = {"camera end": difference(uu, [rho ** 2]),
                      "interior": difference(difference(product(uu, vv), product(uv, uv)), rho ** 2 * vv),
                      "point end": np.array([np.sum((c - q) ** 2) - rho ** 2])}
            roots = unit_interval_roots_of(np.vstack([uv, uv - vv]))
            cuts = np.unique(np.concatenate([[0.0, 1.0], roots[~np.isnan(roots)]]))
            for lo, hi in zip(cuts[:-1], cuts[1:]):
                s, length2 = evaluate(uv, 0.5 * (lo + hi)), evaluate(vv, 0.5 * (lo + hi))
                where = "camera end" if s <= 0.0 else "point end" if s >= length2 else "interior"
                rows.append((reparametrize(pieces[where], lo, hi),
                             f"sight line to point {i} clear of obstacle {k} on a in [{lo:.3g}, {hi:.3g}]"))
    width = max((h.size for h, _ in rows), default=1)
    offset = np.array([np.pad(h, (0, width - h.size)) for h, _ in rows]).reshape(-1, width)
    return PolynomialFamily(offset, np.zeros((*offset.shape, 0)), [label for _, label in rows], "occlusion")
