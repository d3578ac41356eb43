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
(`fixed_sight_line_family`). With the sight lines constrained, the detour sides are tried
sides-that-keep-the-sight-lines-clear first (`clear_sides_first`, on a reference detour built
without a convex program).
"""

from __future__ import annotations

from functools import lru_cache
from itertools import combinations

import numpy as np

from vsplan.certificates import normalize, polynomial_minima
from vsplan.constraints import PolynomialFamily, TrajectoryData
from vsplan.planner.state import BACKOFF_UNITS
from vsplan.polynomials import difference, evaluate, product, reparametrization_matrix, reparametrize
from vsplan.problem import Problem
from vsplan.sight_lines import segment_distances, sight_line_polynomials, unit_interval_roots_of
from vsplan.trajectory import path_energy_factor

#: Samples of the reference trajectory per sub-interval whose hull (with q_i) aims a normal.
SAMPLES = 5

#: Per obstacle: (pieces, n_points, 3) unit normals and (pieces + 1,) sub-interval ends.
SightLines = tuple[list[np.ndarray], list[np.ndarray]]


def occluding(problem: Problem) -> bool:
    """Whether the sight lines are constrained: planner.occlusion and at least one sphere."""
    return bool(problem.planner.occlusion and problem.obstacles)


def inflated_radius(problem: Problem, radius: float) -> float:
    """rho: the sphere radius plus the sight lines' clearance and the SDP's backoff, problem units."""
    return radius + problem.planner.sight_clearance + BACKOFF_UNITS


def closest_hull_points(vertices: np.ndarray, center: np.ndarray) -> np.ndarray:
    """The points of the convex hulls of vertex sets closest to the center, batched.

    The closest point of a hull in 3D lies on a vertex, an edge or a triangle of its vertices
    (Caratheodory), and it is the one projection x onto those affine hulls whose barycentric
    weights are non-negative and that is optimal: (v_j - x)'(x - c) >= 0 for every vertex v_j.
    Every vertex, pair and triple is tried at once (41 for six vertices); a center inside the
    hull (no projection optimal) is its own closest point.

    Args:
        vertices: (N, m, 3) N vertex sets.
        center: (3,) c.

    Returns:
        (N, 3) closest points.
    """
    rel = np.asarray(vertices, float) - center
    N, m = rel.shape[:2]
    scale2 = max(float(np.max(np.sum(rel ** 2, axis=-1), initial=0.0)), 1e-300)
    best, best_d2 = np.zeros((N, 3)), np.full(N, np.inf)
    for k in (1, 2, 3):
        subsets = _subsets(m, k)
        if not len(subsets):
            continue
        faces = rel[:, subsets]  # (N, s, k, 3)
        v0 = faces[:, :, 0]
        if k == 1:
            x, weights = v0, np.ones((N, len(subsets), 1))
        else:
            D = faces[:, :, 1:] - v0[:, :, None]  # (N, s, k - 1, 3)
            lam = affine_projection(D, v0)
            x = v0 + (lam[..., None, :] @ D)[..., 0, :]
            weights = np.concatenate([1.0 - lam.sum(axis=-1, keepdims=True), lam], axis=-1)
        optimal = x @ rel.transpose(0, 2, 1) - np.sum(x * x, axis=-1)[..., None]
        valid = (weights.min(axis=-1) >= -1e-9) & (optimal.min(axis=-1) >= -1e-12 * scale2)
        d2 = np.where(valid, np.sum(x * x, axis=-1), np.inf)
        j = np.argmin(d2, axis=1)
        d2_min = d2[np.arange(N), j]
        better = d2_min < best_d2
        best[better], best_d2[better] = x[better, j[better]], d2_min[better]
    best[~np.isfinite(best_d2)] = 0.0
    return center + best


@lru_cache(maxsize=None)
def _subsets(m: int, k: int) -> np.ndarray:
    """(s, k) every k of m indices (itertools.combinations), read-only."""
    subsets = np.array(list(combinations(range(m), k)), int).reshape(-1, k)
    subsets.flags.writeable = False
    return subsets


def affine_projection(D: np.ndarray, v0: np.ndarray) -> np.ndarray:
    """lambda minimizing ||v0 + D' lambda|| for stacked edge vectors D (..., j, 3), j = 1 or 2,
    by the normal equations (Cramer's rule for j = 2); NaN where the edges are degenerate
    (a segment or a flat triangle: its edges are tried on their own)."""
    d0 = D[..., 0, :]
    b0 = -np.sum(d0 * v0, axis=-1)
    g00 = np.sum(d0 * d0, axis=-1)
    if D.shape[-2] == 1:
        return np.where(g00 > 1e-24, b0 / np.where(g00 > 1e-24, g00, 1.0), np.nan)[..., None]
    d1 = D[..., 1, :]
    b1 = -np.sum(d1 * v0, axis=-1)
    g01, g11 = np.sum(d0 * d1, axis=-1), np.sum(d1 * d1, axis=-1)
    det = g00 * g11 - g01 ** 2
    ok = det > 1e-12 * g00 * g11
    det = np.where(ok, det, 1.0)
    lam = np.stack([(b0 * g11 - b1 * g01) / det, (b1 * g00 - b0 * g01) / det], axis=-1)
    return np.where(ok[..., None], lam, np.nan)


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
    pieces, n = len(samples), len(points)
    vertices = np.concatenate([np.repeat(samples[:, None], n, axis=1),
                               np.broadcast_to(points[None, :, None], (pieces, n, 1, 3))], axis=2)
    w = (closest_hull_points(vertices.reshape(pieces * n, -1, 3), center) - center).reshape(pieces, n, 3)
    distances = np.linalg.norm(w, axis=-1)
    toward = np.broadcast_to(points - center, w.shape)
    normals = np.where(distances[..., None] > 0.0, w, toward)
    return normals / np.maximum(np.linalg.norm(normals, axis=-1, keepdims=True), 1e-300), distances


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
    enough that m'(q_i - c) >= rho (`point_side_normal`).

    The problems are the problem at each certified scale (vsplan.robust; c and rho are their
    means, the sphere between the range's ends): q_i must be on the plane's side at every
    scale, m'(q_i - c_s) >= rho_s, or the step is infeasible (a plane that clears q_i at one
    scale only is turned further).

    Returns:
        (normals, breaks) per obstacle, or None when the sight lines are not constrained.
    """
    if not occluding(problems[0]):
        return None
    points = np.reshape(points, (-1, 3))
    out = []
    for k in range(len(problems[0].obstacles)):
        spheres = [(np.asarray(q.obstacles[k].center, float), inflated_radius(q, q.obstacles[k].radius)) for q in problems]
        c, rho = np.mean([c for c, _ in spheres], axis=0), float(np.mean([rho for _, rho in spheres]))
        samples = piece_samples(coefficients, breaks[k])
        normals, distances = hull_normals(samples, points, c)
        toward, robust = {}, robust_radius(problems, k)
        for p, i in zip(*np.nonzero((distances < rho) | ~point_sides(normals, points, spheres))):
            if p not in toward:  # the direction from c to the piece, once per piece
                toward[p] = unit(np.sum([unit(w) for w in samples[p] - c], axis=0))
            normals[p, i] = point_side_normal(toward[p], points[i], spheres, robust)
        out.append(normals)
    return out, list(breaks)


def point_sides(normals: np.ndarray, points: np.ndarray, spheres: list[tuple[np.ndarray, float]]) -> np.ndarray:
    """(pieces, n) whether m_pi'(q_i - c_s) >= rho_s for every sphere (c_s, rho_s) given."""
    return np.all([np.einsum("pix,ix->pi", normals, points - c) >= rho for c, rho in spheres], axis=0)


def point_side_normal(toward: np.ndarray, q: np.ndarray, spheres: list[tuple[np.ndarray, float]],
                      robust: float) -> np.ndarray:
    """The unit vector near `toward` that keeps q on its side of every sphere (c_s, rho_s),
    m'(q - c_s) >= rho_s: turned toward each q - c_s in turn, twice; failing that, turned
    toward q - c_0 for the radius `robust` (`robust_radius` about c_0, which implies them all)."""
    m = toward
    for _ in range(2):
        for c, rho in spheres:
            m = turned_toward(m, unit(q - c), (1.0 + 1e-9) * rho / max(np.linalg.norm(q - c), 1e-300))
    if point_sides(m[None, None], q[None], spheres)[0, 0]:
        return m
    c0 = spheres[0][0]
    return turned_toward(toward, unit(q - c0), (1.0 + 1e-9) * robust / max(np.linalg.norm(q - c0), 1e-300))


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
    q_i, for the mean of the problems' sphere centers), where x satisfies the new half-space on the whole
    sub-interval and q_i does too for every problem given (the problem at each certified scale,
    vsplan.robust), so that the next step stays feasible and the cost cannot increase."""
    if sight is None:
        return None
    points = np.reshape(points, (-1, 3))
    coefficients = traj.C0 + (traj.M @ x).reshape(traj.C0.shape)
    new = []
    for k in range(len(problems[0].obstacles)):
        breaks = sight[1][k]
        center = np.mean([q.obstacles[k].center for q in problems], axis=0)
        candidates, _ = hull_normals(piece_samples(coefficients, breaks), points, center)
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


#: Abscissae at which `clear_sides_first` samples the reference's sight lines.
ORDER_SAMPLES = 33
#: The detour reference passes this many times rho from each sphere's center (`detour_reference`).
REFERENCE_REACH = 1.2


def detour_reference(problem: Problem, family, normals: list[np.ndarray], breaks: list[np.ndarray]) -> np.ndarray:
    """The decision vector of a reference detour, without a convex program: the path of least
    energy (int ||t'||^2) of the family through one waypoint per sphere near the straight
    line, c + REFERENCE_REACH rho n at the line's abscissa a* closest to c, n the separating
    normal of the piece holding a* (so the detour side is the normals' bend).

    Args:
        problem: the problem (its spheres, planner's clearance).
        family: the translation family (`trajectory.TranslationFamily`).
        normals, breaks: the camera's separating planes per obstacle (`separation.initial_separation`).
    """
    C0, M = family.basis()
    L = path_energy_factor(family.degree, 3)
    rows, rhs = [L @ M], [-L @ C0.reshape(-1)]
    t_ini, t_des = family.t_ini, family.t_des
    length2 = float(np.sum((t_des - t_ini) ** 2))
    for k, ob in enumerate(problem.obstacles):
        c, rho = np.asarray(ob.center, float), inflated_radius(problem, ob.radius)
        a = float(np.clip((c - t_ini) @ (t_des - t_ini) / length2, 0.0, 1.0)) if length2 > 0.0 else 0.5
        if np.linalg.norm(t_ini + a * (t_des - t_ini) - c) >= 2.0 * rho:
            continue
        p = min(int(np.searchsorted(breaks[k], a, side="right")) - 1, len(normals[k]) - 1)
        powers = np.kron(a ** np.arange(family.degree + 1), np.eye(3))
        weight = 1e3 * max(1.0, float(np.abs(L).max()))
        rows.append(weight * powers @ M)
        rhs.append(weight * (c + REFERENCE_REACH * rho * normals[k][p] - powers @ C0.reshape(-1)))
    return np.linalg.lstsq(np.vstack(rows), np.concatenate(rhs), rcond=None)[0]


def sampled_sight_line_clearance(problem: Problem, points: np.ndarray, coefficients: np.ndarray) -> float:
    """The smallest distance of a sight line of t(a) (coefficients (delta + 1, 3)) to a sphere's
    surface minus the clearance (negative: inside the inflated sphere), at ORDER_SAMPLES
    abscissae, problem units: an estimate to order the detour sides by, not a check."""
    cameras = evaluate(coefficients, np.linspace(0.0, 1.0, ORDER_SAMPLES))[:, None]
    return min((float(segment_distances(ob.center, cameras, np.reshape(points, (-1, 3))[None]).min())
                - inflated_radius(problem, ob.radius) for ob in problem.obstacles), default=np.inf)


def clear_sides_first(problem: Problem, family, points: np.ndarray, separations: list) -> list:
    """The initial separations (`separation.initial_separation`, one per detour side) in the
    order to try them: without sight lines as given; with them, those whose `detour_reference`
    keeps every sight line clear first (in the given order), then the others by decreasing
    sight-line clearance (a side that hides a point from the camera is tried last)."""
    if not occluding(problem):
        return separations
    clearance = [sampled_sight_line_clearance(problem, points, family.coefficients(detour_reference(problem, family, *s)))
                 for s in separations]
    order = sorted(range(len(separations)), key=lambda j: (clearance[j] < 0.0, -min(clearance[j], 0.0), j))
    return [separations[j] for j in order]
