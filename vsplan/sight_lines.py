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
first two pieces (`sight_line_minimum`).
"""

from __future__ import annotations

import numpy as np
from numpy.polynomial import polynomial as P



def segment_distances(center: np.ndarray, ends: np.ndarray, point: np.ndarray) -> np.ndarray:
    """(m,) distances from the center c to the segments [ends[j], q].

    Args:
        center: (3,) c.
        ends: (m, 3) the camera centers t.
        point: (3,) the target point q (same frame and unit).
    """
    ends = np.atleast_2d(np.asarray(ends, float))
    v = np.asarray(point, float) - ends
    u = np.asarray(center, float) - ends
    length2 = np.sum(v * v, axis=1)
    s = np.clip(np.sum(u * v, axis=1) / np.maximum(length2, 1e-300), 0.0, 1.0)
    return np.linalg.norm(ends + s[:, None] * v - center, axis=1)


def unit_interval_roots(c: np.ndarray) -> np.ndarray:
    """Real parts in [0, 1] of the roots of the polynomial c (powers first); none for a
    polynomial that is constant or identically zero (to rounding).

    Complex roots are kept too, as in `polynomials.minima`: a double or triple root moved off the
    real axis by rounding must not hide a minimum, and an extra candidate is only evaluated.
    """
    c = np.asarray(c, float)
    scale = np.abs(c).max(initial=0.0)
    if scale == 0.0:
        return np.zeros(0)
    trimmed = P.polytrim(c / scale, 1e-13)
    if trimmed.size < 2:
        return np.zeros(0)
    real = P.polyroots(trimmed).real
    return real[(real >= 0.0) & (real <= 1.0)]


def sight_line_polynomials(translation: np.ndarray, point: np.ndarray, center: np.ndarray
                           ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """||u||^2, s = u'v and L = ||v||^2 with u = c - t(a), v = q - t(a), as power-basis
    coefficients (2 delta + 1,) each, problem units squared.

    Args:
        translation: (delta + 1, 3) coefficients of t(a).
        point, center: (3,) q and c, in the frame of t.
    """
    u, v = -np.array(translation, float), -np.array(translation, float)
    u[0] += center
    v[0] += point
    return tuple(sum(np.convolve(x[:, j], y[:, j]) for j in range(3)) for x, y in ((u, u), (u, v), (v, v)))


def sight_line_minimum(translation: np.ndarray, point: np.ndarray, center: np.ndarray
                       ) -> tuple[float, float]:
    """Exact minimum over a in [0, 1] of the distance from c to the segment [t(a), q].

    Args:
        translation: (delta + 1, 3) coefficients of t(a), F_des.
        point: (3,) target point q, F_des.
        center: (3,) sphere center c, F_des.

    Returns:
        (distance, a): the smallest distance (problem units) and an abscissa attaining it.
    """
    t = np.asarray(translation, float)
    uu, uv, vv = sight_line_polynomials(t, point, center)
    line = np.convolve(uu, vv) - np.convolve(uv, uv)  # ||u x v||^2
    interior = P.polysub(np.convolve(P.polyder(line), vv), np.convolve(line, P.polyder(vv)))
    candidates = np.concatenate([[0.0, 1.0], unit_interval_roots(P.polyder(uu)),
                                 unit_interval_roots(interior), unit_interval_roots(uv),
                                 unit_interval_roots(uv - vv)])
    distances = segment_distances(center, P.polyval(candidates, t).T, point)
    k = int(np.argmin(distances))
    return float(distances[k]), float(candidates[k])


def worst_sight_line(translation: np.ndarray, points: np.ndarray, center: np.ndarray
                     ) -> tuple[int, float, float]:
    """The point whose sight line comes closest to c over a in [0, 1].

    Returns:
        (point index, distance, a), problem units.
    """
    results = [sight_line_minimum(translation, q, center) for q in np.reshape(points, (-1, 3))]
    i = int(np.argmin([d for d, _ in results]))
    return i, *results[i]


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
        gaps = np.array([segment_distances(ob.center, camera, q)[0] for q in np.reshape(points, (-1, 3))])
        gaps -= ob.radius
        if len(gaps) and gaps.min() < clearance:
            i = int(np.argmin(gaps))
            return k, i, float(gaps[i])
    return None
