"""Sight lines from the camera center to the target points, and their exact clearance from a sphere.

The sight line of point q at abscissa a is the segment [t(a), q] from the camera center t(a)
(eq. 16) to q (F_des). Its distance to a sphere center c is piecewise smooth in a. With
u(a) = c - t(a), v(a) = q - t(a), s(a) = u'v and L(a) = ||v||^2 the closest point of the segment
is t + clip(s / L, 0, 1) v, so the squared distance is
- ||u||^2 (a polynomial) where s <= 0 (closest point at the camera end),
- ||u x v||^2 / L (a rational function) where 0 <= s <= L (interior),
- ||c - q||^2 (a constant) where s >= L (closest point at q).
On every interval between two changes of piece (roots of s and of s - L) the minimum is attained
at an end or where that piece's derivative vanishes, so the exact minimum over [0, 1] is the
smallest true distance at a = 0, 1, the roots of s and s - L, and the stationary points of the
first two pieces (`sight_line_minima`).
"""

from __future__ import annotations

import numpy as np
from numpy.polynomial import polynomial as P

from vsplan.polynomials import derivative, difference, product



def segment_distances(center: np.ndarray, ends: np.ndarray, point: np.ndarray) -> np.ndarray:
    """Distances from the center c to the segments [ends[j], q], broadcasting.

    Args:
        center: (3,) c.
        ends: (m, 3) the camera centers t (or (..., 3); a single (3,) counts as (1, 3)).
        point: (3,) the target point q (or (..., 3), broadcasting with ends; same frame and unit).

    Returns:
        (m,) distances (the broadcast shape without the last axis).
    """
    ends = np.asarray(ends, float)
    ends = ends[None] if ends.ndim == 1 else ends
    v = np.asarray(point, float) - ends
    u = np.asarray(center, float) - ends
    s = np.clip(np.sum(u * v, axis=-1) / np.maximum(np.sum(v * v, axis=-1), 1e-300), 0.0, 1.0)
    return np.linalg.norm(ends + s[..., None] * v - center, axis=-1)


def sight_line_polynomials(translation: np.ndarray, points: np.ndarray, center: np.ndarray
                           ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """||u||^2, s_i = u'v_i and L_i = ||v_i||^2 with u = c - t(a), v_i = q_i - t(a), as
    power-basis coefficients, problem units squared.

    Args:
        translation: (delta + 1, 3) coefficients of t(a).
        points: (n, 3) the points q_i, in the frame of t.
        center: (3,) c.

    Returns:
        ||u||^2 (2 delta + 1,), s (n, 2 delta + 1) and L (n, 2 delta + 1).
    """
    t = np.asarray(translation, float)
    q = np.reshape(points, (-1, 3)).astype(float)
    u = -t.copy()
    u[0] += center
    uu, ut, tt = (sum(np.convolve(x[:, j], y[:, j]) for j in range(3)) for x, y in ((u, u), (u, t), (t, t)))
    pad = ((0, 0), (0, uu.size - t.shape[0]))
    uv = np.pad(q @ u.T, pad) - ut  # q_i'u - u't
    vv = tt - 2.0 * np.pad(q @ t.T, pad)
    vv[:, 0] += np.sum(q * q, axis=1)
    return uu, uv, vv


def sight_line_minimum(translation: np.ndarray, point: np.ndarray, center: np.ndarray
                       ) -> tuple[float, float]:
    """Exact minimum over a in [0, 1] of the distance from c to the segment [t(a), q]
    (`sight_line_minima` for one point).

    Returns:
        (distance, a): the smallest distance (problem units) and an abscissa attaining it.
    """
    distances, at = sight_line_minima(translation, np.reshape(point, (1, 3)), center)
    return float(distances[0]), float(at[0])


def sight_line_minima(translation: np.ndarray, points: np.ndarray, center: np.ndarray
                      ) -> tuple[np.ndarray, np.ndarray]:
    """Exact minimum over a in [0, 1] of the distance from c to each segment [t(a), q_i].

    The candidates of the module docstring for every point at once: a = 0, 1, the roots of
    d||u||^2/da, of the interior piece's stationarity (||u x v||^2)' L - ||u x v||^2 L', of s and
    of s - L, where the true segment distance is evaluated.

    Args:
        translation: (delta + 1, 3) coefficients of t(a), F_des.
        points: (n, 3) target points q_i, F_des.
        center: (3,) sphere center c, F_des.

    Returns:
        (n,) smallest distances (problem units) and (n,) abscissae attaining them.
    """
    t = np.asarray(translation, float)
    q = np.reshape(points, (-1, 3)).astype(float)
    uu, uv, vv = sight_line_polynomials(t, q, center)
    line = difference(product(uu[None], vv, axis=1), product(uv, uv, axis=1), axis=1)  # ||u x v||^2
    interior = difference(product(derivative(line, axis=1), vv, axis=1),
                          product(line, derivative(vv, axis=1), axis=1), axis=1)
    n = len(q)
    polynomials = [interior, uv, uv - vv, np.tile(derivative(uu), (n, 1))]
    width = max(c.shape[1] for c in polynomials)
    roots = unit_interval_roots_of(np.vstack([np.pad(c, ((0, 0), (0, width - c.shape[1]))) for c in polynomials]))
    candidates = np.hstack([np.tile([0.0, 1.0], (n, 1))] + np.split(roots, 4))
    ends = np.moveaxis(P.polyval(np.nan_to_num(candidates), t), 0, -1)  # t at every candidate, (n, K, 3)
    distances = segment_distances(center, ends, q[:, None, :])
    distances[np.isnan(candidates)] = np.inf
    k = np.argmin(distances, axis=1)
    rows = np.arange(n)
    return distances[rows, k], candidates[rows, k]


def unit_interval_roots_of(rows: np.ndarray) -> np.ndarray:
    """(N, deg) real parts in [0, 1] of the roots of each row (N, deg + 1) of power-basis
    coefficients, NaN elsewhere, by batched companion matrices of each row's own degree
    (leading coefficients below 1e-13 of the row's largest are dropped; a constant or zero row
    has none). Complex roots are kept too, as in `polynomials.minima`: a double or triple root
    moved off the real axis by rounding must not hide a minimum, and an extra candidate is only
    evaluated."""
    rows = np.atleast_2d(np.asarray(rows, float))
    N, width = rows.shape
    out = np.full((N, max(width - 1, 0)), np.nan)
    scale = np.abs(rows).max(axis=1, keepdims=True)
    scaled = rows / np.where(scale > 0.0, scale, 1.0)
    significant = np.abs(scaled) > 1e-13
    degree = np.where(significant.any(axis=1), width - 1 - np.argmax(significant[:, ::-1], axis=1), 0)
    for d in np.unique(degree[degree >= 1]):
        which = np.flatnonzero(degree == d)
        companion = np.zeros((len(which), d, d))
        companion[:, np.arange(1, d), np.arange(d - 1)] = 1.0
        companion[:, :, -1] = -scaled[which, :d] / scaled[which, d:d + 1]
        roots = np.linalg.eigvals(companion).real
        out[which, :d] = np.where((roots >= 0.0) & (roots <= 1.0), roots, np.nan)
    return out


def worst_sight_line(translation: np.ndarray, points: np.ndarray, center: np.ndarray
                     ) -> tuple[int, float, float]:
    """The point whose sight line comes closest to c over a in [0, 1].

    Returns:
        (point index, distance, a), problem units.
    """
    distances, at = sight_line_minima(translation, points, center)
    i = int(np.argmin(distances))
    return i, float(distances[i]), float(at[i])


def blocked_sight_line(camera: np.ndarray, points: np.ndarray, obstacles: list,
                       clearance: float) -> tuple[int, int, float] | None:
    """The first (obstacle, point) whose sight line from a fixed camera center comes closer than
    `clearance` to the sphere's surface, with that clearance, or None.

    Args:
        camera: (3,) camera center, F_des.
        points: (n, 3) target points, F_des.
        obstacles: objects with `center` (3,) and `radius`, problem units.
        clearance: the distance required from every sphere surface, problem units.
    """
    for k, ob in enumerate(obstacles):
        gaps = segment_distances(ob.center, np.asarray(camera, float), np.reshape(points, (-1, 3))) - ob.radius
        if len(gaps) and gaps.min() < clearance:
            i = int(np.argmin(gaps))
            return k, i, float(gaps[i])
    return None
