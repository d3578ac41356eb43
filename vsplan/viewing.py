"""The viewing-angle constraint (issue 9): a feature on a surface is seen within max_deg of its normal.

For an object point q_i (F_des) with unit surface normal n_i, the camera center t(a) must stay in
the viewing cone {c : angle(n_i, c - q_i) <= theta} for every a in [0, 1] (theta = max_deg; the
cone lies on the normal's side since theta < 90 deg). The cone is convex but not polyhedral, so
the planner certifies a polyhedral cone inscribed in it instead (`pyramid_faces`): edges on the
cone's surface, faces through q_i, so each face is a half-space h_j'(t(a) - q_i) >= 0, linear in
t(a) and certified exactly like a workspace half-space (eq. 31, `constraints.halfspace_polynomial`).
The pyramid lies inside the cone, so this is conservative. Edges point toward the straight line's
end points (where nothing can move, so no margin is lost there) and fill the rest of the circle
regularly. A trajectory without free coefficients is certified on the cone itself:
n'(t - q) >= 0 and (n'(t - q))^2 - cos^2(theta) ||t - q||^2 >= 0.

At a = 0 and a = 1 every point was measured (it is in both views), so a view the detector
measured cannot be infeasible: a point's limit is max_deg, or its estimated angle at either end
plus ENDPOINT_SLACK_DEG when that is larger (`viewing_limits`; the path then never sees it worse
than a measured view), at most MAX_LIMIT_DEG; an estimate that puts a camera beyond that (behind
the surface) fails at that end (`viewing_failure_at`). The estimate's error makes such angles
differ from the true ones by degrees: paper Fig. 2 with K_hat of eq. 38 estimates 73.4 deg for a
dot truly seen at 67.4 deg in the initial view.

The verification (`viewing_checks`) finds the largest angle exactly: n'(t(a) - q) > 0 for every a
(its exact minimum) and the exact minimum of cos^2 = (n'(t - q))^2 / ||t - q||^2
(`polynomials.rational_minima`); a check's value is the margin limit - angle, degrees.

Normals are given in the model frame of `model_points` (frame `model`: rotated into F_des by the
estimated desired-view pose of the model, a Kabsch fit of the estimated points to the model
points, `model_rotation`) or in F_des (frame `desired`). These limits hold in the estimated
geometry; the estimate's error (the real camera's, the points' and the model rotation's, which
turns `model`-frame normals) is checked by the path check "viewing_path" of the robust modes
(vsplan.path_checks), and a re-plan lowers every limit mid-path by the problem's `lowering_deg`
(`viewing_polynomials`).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from scipy.spatial.transform import Rotation

from vsplan.constraints import PolynomialFamily, TrajectoryData, halfspace_polynomial
from vsplan.errors import VsplanError
from vsplan.polynomials import difference, evaluate, minima, product, rational_minima
from vsplan.problem import Problem

if TYPE_CHECKING:
    from vsplan.verification import Check

#: Fewest faces of the inscribed pyramid: consecutive edges are at most 360 / PYRAMID_FACES deg
#: apart about the normal, so the pyramid's faces are within
#: atan(tan(theta) cos(180 deg / PYRAMID_FACES)) of the normal (68.5 deg for theta = 70 deg).
PYRAMID_FACES = 8
#: Edge azimuths closer than this are merged (radians).
MERGE_RAD = 1e-3
#: A point's limit exceeds its angle at a measured view (a = 0, 1) by at least this, degrees, so
#: that the end points lie strictly inside its pyramid (by more than the SDP's backoff).
ENDPOINT_SLACK_DEG = 0.1
#: Largest limit of a point, degrees: the viewing cone stays convex, on the normal's side.
MAX_LIMIT_DEG = 89.0


def model_rotation(model_points: np.ndarray, points_D: np.ndarray) -> np.ndarray:
    """R_DO: the rotation of the model frame into F_des that best maps the modeled points onto
    the estimated ones (Kabsch, scipy's align_vectors, about their centroids; any scale of the
    estimate does not change it).

    Args:
        model_points: (n, 3) model points, object frame, NaN rows for points not modeled.
        points_D: (n, 3) estimated points, F_des.

    Raises:
        VsplanError: fewer than three modeled points.
    """
    known = ~np.isnan(model_points).any(axis=1)
    if known.sum() < 3:
        raise VsplanError("'viewing_angle.frame' is model but fewer than 3 points are modeled")
    M, Q = model_points[known], np.asarray(points_D, float)[known]
    rotation, _ = Rotation.align_vectors(Q - Q.mean(axis=0), M - M.mean(axis=0))
    return rotation.as_matrix()


def normals_desired(problem: Problem, points_D: np.ndarray) -> np.ndarray | None:
    """(n, 3) unit normals in F_des (NaN rows for points without one), or None without a
    `viewing_angle`."""
    view = problem.viewing_angle
    if view is None:
        return None
    if view.frame == "desired":
        return view.normals
    return view.normals @ model_rotation(problem.model_points, points_D).T


def pyramid_faces(normal: np.ndarray, theta: float, toward: np.ndarray | None = None,
                  faces: int = PYRAMID_FACES) -> np.ndarray:
    """Inner unit normals h_j of a polyhedral cone inscribed in the cone of half-angle theta
    about `normal` (apex at the origin): {c : h_j'c >= 0 for all j} lies inside it.

    Its edges are on the cone, at the azimuths (about `normal`) of the vectors `toward` and
    spread so that consecutive edges are at most 2 pi / faces apart (a regular pyramid when
    `toward` is empty or parallel to the normal).

    Args:
        normal: (3,) unit axis n.
        theta: half-angle, radians, in (0, pi / 2).
        toward: (k, 3) directions that get an edge at their azimuth.
        faces: fewest faces (at least 3).

    Returns:
        (m, 3) unit h_j with h_j'n > 0, m >= faces.
    """
    n = np.asarray(normal, float)
    u = np.cross(n, np.eye(3)[np.argmin(np.abs(n))])
    u /= np.linalg.norm(u)
    v = np.cross(n, u)
    w = np.zeros((0, 3)) if toward is None else np.asarray(toward, float).reshape(-1, 3)
    scale = max(1.0, np.abs(w).max(initial=0.0))
    w = w - np.outer(w @ n, n)  # the azimuthal parts
    w = w[np.linalg.norm(w, axis=1) > 1e-9 * scale]
    start = np.sort(np.mod(np.arctan2(w @ v, w @ u), 2 * np.pi)) if len(w) else np.zeros(1)
    start = start[np.concatenate([[True], np.diff(start) > MERGE_RAD])]
    if len(start) > 1 and start[0] + 2 * np.pi - start[-1] <= MERGE_RAD:
        start = start[:-1]
    gaps = np.diff(np.append(start, start[0] + 2 * np.pi))
    azimuths = np.concatenate([s + g * np.arange(k) / k for s, g, k in
                               zip(start, gaps, np.ceil(gaps * faces / (2 * np.pi) - 1e-9).astype(int))])
    around = np.outer(np.cos(azimuths), u) + np.outer(np.sin(azimuths), v)
    edges = np.cos(theta) * n + np.sin(theta) * around
    h = np.cross(edges, np.roll(edges, -1, axis=0))
    h /= np.linalg.norm(h, axis=1, keepdims=True)
    return h * np.sign(h @ n)[:, None]


def angle_deg(d: np.ndarray, normal: np.ndarray) -> np.ndarray:
    """Angle between `normal` (3,) or (..., 3) and each row of d (..., 3), degrees (180 for d = 0)."""
    d = np.asarray(d, float)
    length = np.linalg.norm(d, axis=-1)
    cosine = np.where(length > 0, np.sum(d * normal, axis=-1) / np.where(length > 0, length, 1.0), -1.0)
    return np.degrees(np.arccos(np.clip(cosine, -1.0, 1.0)))


def viewing_limits(problem: Problem, points_D: np.ndarray, ends: np.ndarray
                   ) -> list[tuple[int, np.ndarray, np.ndarray, float]]:
    """(i, q_i, n_i, limit_i in degrees) of every point with a normal (F_des): limit_i =
    max(max_deg, its angle at t(0) or t(1) + ENDPOINT_SLACK_DEG), at most MAX_LIMIT_DEG.

    Args:
        points_D: (n, 3) estimated points q_i, F_des.
        ends: (2, 3) camera centers t(0), t(1), F_des.
    """
    normals = normals_desired(problem, points_D)
    if normals is None:
        return []
    out = []
    for i in np.flatnonzero(~np.isnan(normals).any(axis=1)):
        q, n = np.asarray(points_D[i], float), normals[i]
        measured = float(np.max(angle_deg(ends - q, n))) + ENDPOINT_SLACK_DEG
        out.append((int(i), q, n, min(max(problem.viewing_angle.max_deg, measured), MAX_LIMIT_DEG)))
    return out


def trajectory_ends(C: np.ndarray) -> np.ndarray:
    """(2, 3) t(0) and t(1) of translation coefficients C (delta + 1, 3)."""
    return np.array([C[0], C.sum(axis=0)])


def viewing_polynomials(traj: TrajectoryData, problem: Problem, points_D: np.ndarray,
                        backoff: float) -> PolynomialFamily:
    """The pyramid faces h_j'(t(a) - q_i) - backoff >= 0 of every point with a normal (kind
    "viewing"), edges toward the trajectory's end points, each lowered mid-path by the problem's
    `lowering_deg` (`_lowering_profile`); for a trajectory without free coefficients, the cone
    itself (module docstring).

    Args:
        traj: the trajectory family; its end points t(0), t(1) are those of C0.
        points_D: (n, 3) estimated object points q_i, F_des (problem units).
        backoff: added to every face's required distance, problem units.
    """
    ends = trajectory_ends(traj.C0)
    rows, labels = [], []
    for i, q, n, limit in viewing_limits(problem, points_D, ends):
        if traj.n_free == 0:
            rows += _cone_rows(traj.C0, q, n, np.deg2rad(limit), backoff)
            labels += [f"viewing angle of point {i} (side)", f"viewing angle of point {i} (cone)"]
            continue
        lowered = _lowering_profile(problem.viewing_angle.lowering_deg, np.linalg.norm(ends - q, axis=1).min())
        for j, h in enumerate(pyramid_faces(n, np.deg2rad(limit), ends - q)):
            offset, gain = halfspace_polynomial(traj, h, q, backoff)
            rows.append((difference(offset, lowered), gain))
            labels.append(f"viewing angle of point {i} (face {j})")
    width = max([traj.C0.shape[0]] + [r[0].size for r in rows])
    offsets, gains = np.zeros((len(rows), width)), np.zeros((len(rows), width, traj.n_free))
    for k, (offset, gain) in enumerate(rows):
        offsets[k, :offset.size], gains[k, :gain.shape[0]] = offset, gain
    return PolynomialFamily(offsets, gains, labels, "viewing")


def lowering_profile(a: float) -> float:
    """The mid-path lowering's profile 4 a (1 - a) at abscissa a: 0 at the measured views, 1 half
    way (_lowering_profile's polynomial, per unit of its scale)."""
    return 4.0 * a * (1.0 - a)


def _lowering_profile(lowering_deg: float, distance: float) -> np.ndarray:
    """Power-basis coefficients of sin(lowering) rho 4 a (1 - a), the faces' added distance that
    keeps a line of sight of length rho at least `lowering_deg` inside each face mid-path (zero
    at the measured views; a re-plan's widening, vsplan.robust.with_allowance); rho is the
    point's nearer end distance (a path that comes closer keeps more). A line of sight longer
    than rho is kept only asin(sin(lowering) rho / L) inside: a heuristic for the re-plan,
    whose path check decides again."""
    if lowering_deg <= 0.0:
        return np.zeros(1)
    c = 4.0 * np.sin(np.deg2rad(lowering_deg)) * distance
    return np.array([0.0, c, -c])  # sin(lowering) rho lowering_profile(a)


def _cone_rows(C: np.ndarray, q: np.ndarray, n: np.ndarray, theta: float, backoff: float) -> list:
    """n'(t - q) - backoff and (n'(t - q))^2 - cos^2(theta) ||t - q||^2 - backoff of a fixed t(a)."""
    rel = C.copy()
    rel[0] -= q
    side = rel @ n
    cone = difference(product(side, side), np.cos(theta) ** 2 * product(rel, rel).sum(axis=1))
    cone[0] -= backoff
    side[0] -= backoff
    return [(side, np.zeros((side.size, 0))), (cone, np.zeros((cone.size, 0)))]


def viewing_checks(traj: TrajectoryData, problem: Problem, points_D: np.ndarray) -> list[Check]:
    """The exact largest viewing angle over a in [0, 1] of every point with a normal, as a
    Check of kind "viewing" (index: the point): value limit - angle (degrees), required 0."""
    # imported here: vsplan.verification imports this module
    from vsplan.verification import Check

    limits = viewing_limits(problem, points_D, trajectory_ends(traj.C0))
    if not limits:
        return []
    index, q, n, limit = (np.array(v) for v in zip(*limits))
    angles, at = largest_angles(traj.C0, q, n)
    return [Check(f"viewing angle of point {i} (margin to {lim:.4g} deg)", "viewing", float(lim - angle),
                  float(a), 0.0, int(i)) for i, lim, angle, a in zip(index, limit, angles, at)]


def largest_angles(translation: np.ndarray, points: np.ndarray, normals: np.ndarray
                   ) -> tuple[np.ndarray, np.ndarray]:
    """The largest angle between n_i and t(a) - q_i over a in [0, 1] of each point, degrees,
    and where it is attained.

    Exact when n_i'(t(a) - q_i) > 0 for every a (then it is the arccos of the square root of
    the minimum of (n'(t - q))^2 / ||t - q||^2); otherwise the angle (at least 90 deg) where
    n_i'(t - q_i) is smallest.

    Args:
        translation: (delta + 1, 3) coefficients of t(a), F_des.
        points, normals: (m, 3) points q_i and their unit normals n_i, F_des.

    Returns:
        (m,) angles in degrees and (m,) abscissae.
    """
    rel = np.repeat(np.asarray(translation, float)[None], len(points), axis=0)  # (m, D + 1, 3)
    rel[:, 0] -= points
    side = np.einsum("mkj,mj->mk", rel, normals)
    lowest, at_lowest = minima(side, axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):  # ||t - q|| = 0 only where n'(t - q) = 0
        cos2, at = rational_minima(product(side, side, axis=1), product(rel, rel, axis=1).sum(axis=2), axis=1)
    angles = np.degrees(np.arccos(np.sqrt(np.clip(cos2, 0.0, 1.0))))
    behind = lowest <= 0
    if behind.any():
        t_at = np.array([evaluate(r, a) for r, a in zip(rel[behind], at_lowest[behind])])
        angles[behind] = angle_deg(t_at, normals[behind])
        at[behind] = at_lowest[behind]
    return angles, at


def viewing_failure_at(problem: Problem, points_D: np.ndarray, t: np.ndarray,
                       ends: np.ndarray) -> str | None:
    """The first point seen from the end point t beyond its limit (`viewing_limits`), described
    with its angle, or None. An end point lies on an edge of each pyramid, so it is inside when
    its angle is below the limit; it is not only when the estimate sees the point beyond
    MAX_LIMIT_DEG there (from behind its surface).

    Args:
        t: (3,) camera center at a = 0 or 1, F_des.
        ends: (2, 3) the trajectory's end points t(0), t(1).
    """
    for i, q, n, limit in viewing_limits(problem, points_D, ends):
        angle = float(angle_deg(t - q, n))
        if angle > limit - 0.5 * ENDPOINT_SLACK_DEG:
            return (f"viewing angle of point {i} ({angle:.1f} deg from its normal in the estimated "
                    f"geometry, limit {limit:.4g} deg)")
    return None
