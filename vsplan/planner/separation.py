"""Separating planes for the sphere obstacles (sequential convex programming).

"Outside a sphere" is not convex. For each sphere the interval [0, 1] is cut into sub-intervals,
and on each a half-space n_k'(P(a) - c) >= rho is certified for the camera center and the
planner's camera points like every other constraint. The normals start from the straight line
bent around the sphere and are then re-aimed at the previous solution, only where the current
solution satisfies the new half-space, so that each step stays feasible and the cost never
increases.

With camera points (a housing rigid with the camera), one plane per sub-interval must keep the
whole set of points out of the sphere, and at a = 0 and 1 those points cannot move: planes bent
for the camera center alone can cut through the fixed housing at the desired view and make the
first step infeasible. The initial planes are then aimed at the camera points of a reference
detour (the straight line bent by the smallest bump a(1 - a) on the detour side for which every
sub-interval's points can be separated from the sphere), each the plane that separates its
sub-interval's points by the most (`separating_direction`); re-aiming uses the same rule on the
current solution.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import nnls

from vsplan.certificates import normalize, polynomial_minima
from vsplan.constraints import (PolynomialFamily, TrajectoryData, concatenated,
                                obstacle_halfspace_polynomials)
from vsplan.geometry import rotation_from_euler_parameters
from vsplan.planner.families import labeled, scaled_problems
from vsplan.planner.occlusion import unit
from vsplan.planner.state import BACKOFF_UNITS, Planning
from vsplan.problem import Problem
from vsplan.trajectory import evaluate, line_decision_vector

#: Sub-interval counts tried for the separating half-spaces of each obstacle.
OBSTACLE_PIECES = (16, 32)
#: Detour sides tried for the initial planes (see `initial_separation`).
BENDS = 4
#: Abscissae per sub-interval at which camera points are separated from a sphere.
PIECE_SAMPLES = 5
#: Mid-path heights of the reference detour tried for camera points, in units of the sphere's
#: radius plus clearance (`reference_detour`).
DETOUR_HEIGHTS = np.linspace(0.0, 4.0, 41)


def obstacle_families(run: Planning, normals: list[np.ndarray], breaks: list[np.ndarray]
                      ) -> list[PolynomialFamily]:
    """One normalized family per obstacle: its half-spaces on every sub-interval, kept at the
    planner's clearance (plus the backoff) from the sphere, at every certified scale
    (vsplan.robust: the same planes for the sphere as the estimate sees it at each end)."""
    return [normalize(robust_obstacle_family(run, k, normals[k], breaks[k]))
            for k in range(len(run.problem.obstacles))]


def robust_obstacle_family(run: Planning, k: int, normals: np.ndarray, breaks: np.ndarray,
                           backoff: float = BACKOFF_UNITS) -> PolynomialFamily:
    """Obstacle k's half-spaces (`obstacle_family`) at every certified scale, stacked."""
    return concatenated([labeled(obstacle_family(q, run.traj, k, normals, breaks, backoff), s, count)
                         for s, q, count in scaled_problems(run.problem, run.est)])


def obstacle_family(problem: Problem, traj: TrajectoryData, k: int, normals: np.ndarray,
                    breaks: np.ndarray, backoff: float = BACKOFF_UNITS) -> PolynomialFamily:
    """Half-spaces of obstacle k for the camera center and the planner's camera points, at the
    radius plus the planner's clearance plus `backoff`.

    Args:
        problem: the problem (possibly scaled, vsplan.robust.scaled_problem).
        traj: the trajectory family.
        k: obstacle index.
        normals: (pieces, 3) unit normals, one per sub-interval, F_des.
        breaks: (pieces + 1,) sub-interval ends in [0, 1].
        backoff: extra distance, problem units.
    """
    ob = problem.obstacles[k]
    return obstacle_halfspace_polynomials(traj, k, np.asarray(ob.center),
                                          ob.radius + problem.planner.obstacle_clearance + backoff,
                                          normals, breaks, np.reshape(problem.planner.camera_points, (-1, 3)))


def initial_separation(run: Planning, pieces: int, bend: int):
    """Normals for every sub-interval, from the straight line bent around each sphere.

    For a point w = t(a) - c of the straight line, written w = alpha d + beta b with d along the
    line and b the perpendicular from the center to the line, the normal is turned from -d
    through b to +d: n = cos(phi) d + sin(phi) b with phi = atan2(beta + rho, alpha). `bend`
    selects b: 0 the natural side, 1 its opposite, 2 and 3 the two sides at right angles.

    With camera points, the normals are those of the reference detour on side b
    (`reference_detour`), which separate the camera points too, also where they cannot move.

    Without a line (t_ini = t_des, zero parallax) every normal points from the center to t_ini,
    and there is only the natural bend.

    Returns:
        (normals, breaks): per obstacle, (pieces, 3) normals and (pieces + 1,) breaks; None for
        bends beyond the natural one when no sphere lies near the line (nothing to choose).
    """
    t_ini, t_des = run.family.t_ini, run.family.t_des
    breaks = np.linspace(0.0, 1.0, pieces + 1)
    length = np.linalg.norm(t_des - t_ini)
    if length == 0.0:
        if bend > 0:
            return None
        normals = [np.tile(point_normal(t_ini, np.asarray(ob.center)), (pieces, 1)) for ob in run.problem.obstacles]
        return normals, [breaks] * len(normals)
    d = (t_des - t_ini) / length
    mid = 0.5 * (breaks[:-1] + breaks[1:])
    line = t_ini + np.outer(mid, t_des - t_ini)
    normals, any_near = [], False
    for ob in run.problem.obstacles:
        c, rho = np.asarray(ob.center), ob.radius + run.problem.planner.obstacle_clearance
        foot = t_ini + np.clip(np.dot(c - t_ini, d), 0, np.linalg.norm(t_des - t_ini)) * d
        perpendicular = foot - c - np.dot(foot - c, d) * d
        any_near |= np.linalg.norm(foot - c) < 2 * rho
        b = detour_side(perpendicular, d, rho, bend)
        w = line - c
        alpha, beta = w @ d, w @ b
        phi = np.arctan2(beta + rho, alpha)
        bent = np.cos(phi)[:, None] * d + np.sin(phi)[:, None] * b
        normals.append(bent if not len(run.problem.planner.camera_points) else
                       reference_detour(run, len(normals), b, breaks, bent))
    if bend > 0 and not any_near:
        return None
    return normals, [breaks] * len(normals)


def reference_detour(run: Planning, k: int, side: np.ndarray, breaks: np.ndarray,
                     bent: np.ndarray) -> np.ndarray:
    """Initial normals of obstacle k for the camera points: those of the reference detour
    t(a) = line(a) + 4 h a (1 - a) side with the smallest height h (DETOUR_HEIGHTS) for which
    every sub-interval's camera center and camera points, at every certified scale, are
    separated from the sphere (radius plus clearance) by one plane (`piece_normals`). When no
    height does, those of the first height that separates the most sub-intervals (each the
    plane that separates its points by the most; the first and the last, when not separated,
    the plane that separates the fixed points at a = 0 or 1 by the most); `bent` (the
    center's) when none separates any.

    Args:
        run: the planning run (straight line, rotation r(a), camera points, scales).
        k: obstacle index.
        side: unit detour side, F_des.
        breaks: (pieces + 1,) sub-interval ends.
        bent: (pieces, 3) the camera center's bent normals.
    """
    line = run.coefficients(line_decision_vector(run.family))
    rho = run.problem.obstacles[k].radius + run.problem.planner.obstacle_clearance
    best, most = bent, 0
    for h in DETOUR_HEIGHTS * rho:
        def detour(a, h=h):
            return evaluate(line, a) + (4.0 * h * a * (1.0 - a))[:, None] * side
        normals, separated = piece_normals(run, k, detour, breaks)
        if separated.all():
            return normals
        if separated.sum() > most:
            best, most, kept = normals, int(separated.sum()), separated
    if most:
        for piece, a in ((0, 0.0), (-1, 1.0)):  # where nothing can move, the end's own plane
            if not kept[piece]:
                ends = np.array([a])
                best[piece] = separating_direction(relative_body_points(run, k, evaluate(line, ends), ends)[0])[0]
    return best


def piece_normals(run: Planning, k: int, path, breaks: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per sub-interval, the unit normal that separates obstacle k from the camera center and
    the camera points of `path` (a -> (S, 3) camera centers) at PIECE_SAMPLES abscissae, at
    every certified scale, by the most (`separating_direction`), and whether it separates
    them by the radius plus the clearance (plus the backoff).

    Returns:
        (normals (pieces, 3), separated (pieces,) bool).
    """
    lo, hi = breaks[:-1], breaks[1:]
    a = np.linspace(lo, hi, PIECE_SAMPLES).T.reshape(-1)
    rows = relative_body_points(run, k, path(a), a).reshape(len(lo), -1, 3)
    found = [separating_direction(piece) for piece in rows]
    return np.array([n for n, _ in found]), np.array([m >= 1.0 for _, m in found])


def relative_body_points(run: Planning, k: int, t: np.ndarray, a: np.ndarray) -> np.ndarray:
    """(S, scales * (m + 1), 3) the camera center and its m camera points at the centers t (S, 3)
    and abscissae a (S,), relative to obstacle k's center and divided by its radius plus
    clearance plus the backoff, at every certified scale (so that a plane n separates them all
    when n'v >= 1 for every row v; vsplan.robust)."""
    R = rotation_from_euler_parameters(evaluate(run.traj.rotation, a))
    rows = []
    for _, q, _ in scaled_problems(run.problem, run.est):
        ob = q.obstacles[k]
        offsets = np.vstack([np.zeros(3), np.reshape(q.planner.camera_points, (-1, 3))])
        points = t[:, None] + np.einsum("sij,mj->smi", R, offsets)
        rows.append((points - np.asarray(ob.center)) / (ob.radius + q.planner.obstacle_clearance + BACKOFF_UNITS))
    return np.concatenate(rows, axis=1)


def separating_direction(V: np.ndarray) -> tuple[np.ndarray, float]:
    """The unit n that maximizes min_j n'v_j over the rows v_j of V (m, 3), and that minimum.

    n is the direction of the point of the rows' convex hull nearest to the origin (the
    minimum-norm point, by non-negative least squares on the convex weights, their sum
    weighted heavily); the minimum returned is computed exactly for that n."""
    weight = 1e3 * (1.0 + np.abs(V).max())
    w, _ = nnls(np.vstack([V.T, np.full(len(V), weight)]), np.r_[np.zeros(3), weight])
    nearest = V.T @ w
    n = point_normal(nearest, np.zeros(3))
    return n, float(np.min(V @ n))


def family_width(run: Planning) -> int:
    """Members per sub-interval of an obstacle family: the camera center and its camera points."""
    return 1 + len(run.problem.planner.camera_points)


def point_normal(point: np.ndarray, center: np.ndarray) -> np.ndarray:
    """The unit vector from the center to the point ("up" in F_des if they coincide)."""
    return unit(np.asarray(point, float) - center)


def detour_side(perpendicular: np.ndarray, d: np.ndarray, rho: float, bend: int) -> np.ndarray:
    """Unit vector perpendicular to d: the natural detour side, turned by bend * 90 degrees."""
    if np.linalg.norm(perpendicular) > 1e-3 * rho:
        b = perpendicular / np.linalg.norm(perpendicular)
    else:  # the line goes through the center: start from "up" in F_des (camera -y)
        up = np.array([0.0, -1.0, 0.0])
        b = up - np.dot(up, d) * d
        if np.linalg.norm(b) < 1e-6:
            b = np.cross(d, [1.0, 0.0, 0.0])
        b /= np.linalg.norm(b)
    quarter = np.cross(d, b)
    return (b, -b, quarter, -quarter)[bend]


def reaimed_normals(run: Planning, x: np.ndarray, normals: list[np.ndarray],
                    breaks: list[np.ndarray]) -> list[np.ndarray]:
    """Aim each normal at the current solution on its sub-interval, when the current solution
    (camera center and camera points) satisfies the re-aimed half-space on the whole
    sub-interval, so that it stays feasible and the cost cannot increase. The aim: the mean
    direction from the center to five points of the piece; with camera points, the plane that
    separates the piece's camera center and points by the most (`piece_normals`)."""
    C = run.coefficients(x)
    new = []
    for k, ob in enumerate(run.problem.obstacles):
        lo, hi = breaks[k][:-1], breaks[k][1:]
        if len(run.problem.planner.camera_points):
            candidates = piece_normals(run, k, lambda a: evaluate(C, a), breaks[k])[0]
        else:
            rel = C.copy()
            rel[0] -= np.asarray(ob.center)
            samples = evaluate(rel, np.linspace(lo, hi, 5).T.reshape(-1)).reshape(len(lo), 5, 3)
            candidates = (samples / np.linalg.norm(samples, axis=2, keepdims=True)).sum(axis=1)
            candidates /= np.linalg.norm(candidates, axis=1, keepdims=True)
        family = robust_obstacle_family(run, k, candidates, breaks[k], backoff=0.0)
        slack = polynomial_minima(family.coefficients(x))[0].reshape(-1, len(lo), family_width(run))
        slack = slack.transpose(1, 0, 2).reshape(len(lo), -1)
        keep = slack.min(axis=1) >= BACKOFF_UNITS  # ||r(a)||^2 <= 1, so this covers the backoff
        new.append(np.where(keep[:, None], candidates, normals[k]))
    return new
