"""Constraint polynomials h(a; x) = h0(a) + H(a) x of paper §3.2, affine in the free coefficients.

Every family is a stack of univariate polynomials in the power basis on a in [0, 1]:
`offset[i]` (deg + 1,) and `gain[i]` (deg + 1, n_x), so that h_i(a; x) = sum_k (offset[i, k] +
gain[i, k] @ x) a^k. With gamma = 1 the rotation r(a) is fixed and every family is affine in x
(docs/method.md), so the whole planning problem is one convex program. Families carry a label per
polynomial so that failures can name the constraint. The image points of eq. 28 are written
once, here (`endpoint_corrections`, `image_corrections`, `image_numerators`), for the planner,
the plan, the verification and the reference trajectories; polynomial arithmetic is
vsplan.polynomials'.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from vsplan.geometry import euler_matrix
from vsplan.polynomials import difference, product, reparametrization_matrix


@dataclass
class PolynomialFamily:
    """A stack of affine polynomial families with one label per member.

    Attributes:
        offset: (N, deg + 1) coefficients at x = 0, lowest degree first.
        gain: (N, deg + 1, n_x) coefficients multiplying x.
        labels: N human-readable names ("visibility u >= 5 px of point 3").
        kind: the constraint type shared by the family ("visibility", "depth", ...).
    """

    offset: np.ndarray
    gain: np.ndarray
    labels: list[str]
    kind: str

    @property
    def degree(self) -> int:
        return self.offset.shape[1] - 1

    def __len__(self) -> int:
        return self.offset.shape[0]

    def subset(self, mask: np.ndarray) -> "PolynomialFamily":
        """The members selected by a boolean mask."""
        return PolynomialFamily(self.offset[mask], self.gain[mask],
                                [label for label, keep in zip(self.labels, mask) if keep], self.kind)

    def coefficients(self, x: np.ndarray) -> np.ndarray:
        """(N, deg + 1) coefficients of every member at the decision vector x."""
        if self.gain.shape[2] == 0:
            return self.offset.copy()
        return self.offset + self.gain @ np.asarray(x, float)


def concatenated(families: list[PolynomialFamily]) -> PolynomialFamily:
    """The members of families of one kind and degree, stacked in order."""
    return PolynomialFamily(np.concatenate([f.offset for f in families]),
                            np.concatenate([f.gain for f in families]),
                            [label for f in families for label in f.labels], families[0].kind)


def rotation_polynomial(rotation_coefficients: np.ndarray) -> np.ndarray:
    """(2 gamma + 1, 3, 3) coefficients [k, m, n] of E(r(a)) for r(a) of degree gamma (eq. 18, 23).

    E is a quadratic form in r, so the coefficient of a^k is sum_{i + j = k} B(r_i, r_j) with
    the bilinear form B(u, v) = (E(u + v) - E(u - v)) / 4. For gamma = 1 the three values at
    a = 0, 1/2, 1 give the same coefficients.
    """
    r = np.asarray(rotation_coefficients, float)
    if r.shape[0] == 2:
        r0, r1 = r
        E0, Eh, E1 = euler_matrix(r0 + np.array([0.0, 0.5, 1.0])[:, None] * r1)  # a = 0, 1/2, 1
        e2 = 2.0 * (E1 - 2.0 * Eh + E0)
        return np.stack([E0, E1 - E0 - e2, e2])
    bilinear = 0.25 * (euler_matrix(r[:, None] + r[None, :]) - euler_matrix(r[:, None] - r[None, :]))
    out = np.zeros((2 * r.shape[0] - 1, 3, 3))
    for i in range(r.shape[0]):
        out[i:i + r.shape[0]] += bilinear[i]
    return out


def squared_norm_polynomial(rotation_coefficients: np.ndarray) -> np.ndarray:
    """(2 gamma + 1,) coefficients of ||r(a)||^2 (the denominator of eq. 17)."""
    r = np.asarray(rotation_coefficients, float)
    return product(r, r).sum(axis=1)


@dataclass(frozen=True)
class TrajectoryData:
    """What the constraint builders need to know of the trajectory family.

    Attributes:
        C0: (delta + 1, 3) translation coefficients of the straight line (x = 0).
        M: (3 (delta + 1), n_x) linear map from x to the translation coefficients (row-major).
        rotation: (gamma + 1, 4) coefficients of r(a).
    """

    C0: np.ndarray
    M: np.ndarray
    rotation: np.ndarray

    @property
    def n_free(self) -> int:
        return self.M.shape[1]

    def translation_gain(self) -> np.ndarray:
        """(delta + 1, 3, n_x): d c_k / d x."""
        return self.M.reshape(self.C0.shape[0], 3, -1)


def camera_frame_polynomials(traj: TrajectoryData, K: np.ndarray, points: np.ndarray
                             ) -> tuple[np.ndarray, np.ndarray]:
    """f_i(a; x) = K E(r(a))'(q_i - t(a; x)) of eq. 29, as offset (n, D + 1, 3) and gain (D + 1, 3, n_x).

    The gain is shared by all points because q_i enters only the offset. D = delta + 2 gamma,
    pixels times problem units.
    """
    A = np.einsum("jm,knm->kjn", K, rotation_polynomial(traj.rotation))  # K E(r(a))', (3, 3, 3)
    t_offset = product(A, traj.C0[:, None, :]).sum(axis=2)  # K E' t, (D + 1, 3)
    t_gain = product(A[..., None], traj.translation_gain()[:, None]).sum(axis=2)  # (D + 1, 3, n_x)
    q_offset = np.zeros((points.shape[0], *t_offset.shape))
    q_offset[:, :A.shape[0]] = np.einsum("kjn,in->ikj", A, points)
    return q_offset - t_offset, -t_gain


def endpoint_corrections(raw_ini: np.ndarray, raw_des: np.ndarray, p_ini: np.ndarray,
                         p_des: np.ndarray) -> np.ndarray:
    """The endpoint corrections of eq. 28, w(a) = (1 - a) (p_ini - raw(0)) + a (p_des - raw(1)).

    Added to an image trajectory raw(a), w makes it start on p_ini and end on p_des exactly.

    Args:
        raw_ini, raw_des: (n, 2) uncorrected image points at a = 0 and a = 1, pixels.
        p_ini, p_des: (n, 2) the images it must start and end on, pixels.

    Returns:
        (n, 2, 2) power-basis coefficients of w, [point, power, axis], pixels.
    """
    c0 = np.asarray(p_ini, float) - raw_ini
    c1 = np.asarray(p_des, float) - raw_des
    return np.stack([c0, c1 - c0], axis=1)


def image_corrections(f_offset: np.ndarray, p_ini: np.ndarray, p_des: np.ndarray) -> np.ndarray:
    """(n, 2, 2) coefficients [point, power, axis] of eq. 28's w_i(a) for the projections
    f_i(a)_{1,2} / f_i(a)_3 of eq. 29 (`endpoint_corrections`), pixels.

    The corrections depend only on the fixed end points, so they are evaluated at x = 0.
    """
    f0 = f_offset[:, 0]
    f1 = f_offset.sum(axis=1)
    return endpoint_corrections(f0[:, :2] / f0[:, 2:3], f1[:, :2] / f1[:, 2:3], p_ini, p_des)


def image_numerators(f: np.ndarray, w: np.ndarray) -> np.ndarray:
    """g_i(a) = f_i(a)_{1,2} + w_i(a) f_i(a)_3, so that p_i(a) = g_i(a) / f_i(a)_3 (eq. 28, 30).

    Args:
        f: (n, D + 1, 3, *e) coefficients of f_i (or of anything linear in f, such as its gain,
            with trailing axes e), powers along axis 1.
        w: (n, 2, 2) corrections of `image_corrections`.

    Returns:
        (n, D + 2, 2, *e) coefficients of g_i, powers along axis 1.
    """
    f = np.asarray(f, float)
    w = np.reshape(w, np.shape(w) + (1,) * (f.ndim - 3))
    f12 = np.pad(f[:, :, :2], [(0, 0), (0, 1)] + [(0, 0)] * (f.ndim - 2))  # one degree more, as w f3
    return f12 + product(w, f[:, :, 2:3], axis=1)


def visibility_polynomials(traj: TrajectoryData, K: np.ndarray, points: np.ndarray,
                           p_ini: np.ndarray, p_des: np.ndarray,
                           screen: np.ndarray, margin_px: float,
                           widening: np.ndarray | None = None) -> PolynomialFamily:
    """g_ij - (s_lo_j + m(a)) f_i3 >= 0 and (s_hi_j - m(a)) f_i3 - g_ij >= 0 (eq. 30-32 with the
    errata of docs/method.md), m(a) = margin_px + widening(a).

    Args:
        screen: (2, 2) [[u_min, u_max], [v_min, v_max]] pixels; the margin is folded in.
        margin_px: required distance to the screen border, pixels.
        widening: power-basis coefficients of an extra margin along a, pixels (vsplan.robust's
            mid-path widening), or None.
    """
    f_offset, f_gain = camera_frame_polynomials(traj, K, points)
    w = image_corrections(f_offset, p_ini, p_des)
    n = len(points)
    g_offset = image_numerators(f_offset, w)  # (n, D + 2, 2)
    g_gain = image_numerators(np.broadcast_to(f_gain, (n, *f_gain.shape)), w)  # (n, D + 2, 2, n_x)
    extra = np.zeros(1) if widening is None else np.asarray(widening, float)
    length = max(g_offset.shape[1], f_offset.shape[1] + extra.size - 1)
    lo = screen[:, 0] + margin_px  # (2,) per axis
    hi = screen[:, 1] - margin_px
    m3_offset = _pad_to(product(extra[None], f_offset[:, :, 2], axis=1), length, axis=1)  # (n, L)
    m3_gain = _pad_to(product(extra[:, None], f_gain[:, 2]), length, axis=0)  # (L, n_x)
    g_offset, g_gain = _pad_to(g_offset, length, 1), _pad_to(g_gain, length, 1)
    f3_offset, f3_gain = _pad_to(f_offset[:, :, 2], length, 1), _pad_to(f_gain[:, 2], length, 0)
    # members [point, axis, lower/upper]: g - lo f3 - m f3 and hi f3 - g - m f3
    offset = np.stack([g_offset - lo * f3_offset[:, :, None], hi * f3_offset[:, :, None] - g_offset], axis=-1)
    offset = offset - m3_offset[:, :, None, None]
    gain = np.stack([g_gain - lo[:, None] * f3_gain[:, None, :], hi[:, None] * f3_gain[:, None, :] - g_gain], axis=-1)
    gain = gain - m3_gain[:, None, :, None]
    offsets = offset.transpose(0, 2, 3, 1).reshape(4 * n, length)
    gains = gain.transpose(0, 2, 4, 1, 3).reshape(4 * n, length, -1)
    labels = [f"visibility of point {i}: {axis} {op} {screen[j, k]:g} {sign} {margin_px:g} px"
              for i in range(n) for j, axis in enumerate("uv")
              for k, op, sign in ((0, ">=", "+"), (1, "<=", "-"))]
    return PolynomialFamily(offsets, gains, labels, "visibility")


def _pad_to(c: np.ndarray, length: int, axis: int) -> np.ndarray:
    """c with zero coefficients appended along `axis` (powers) up to `length`."""
    pad = [(0, 0)] * c.ndim
    pad[axis] = (0, length - c.shape[axis])
    return np.pad(c, pad)


def depth_polynomials(traj: TrajectoryData, K: np.ndarray, points: np.ndarray,
                      min_depth: float) -> PolynomialFamily:
    """f_i3(a) - d_min ||r(a)||^2 >= 0: depth f_i3 / ||r||^2 of every point at least d_min (eq. 32)."""
    f_offset, f_gain = camera_frame_polynomials(traj, K, points)
    r_norm2 = squared_norm_polynomial(traj.rotation)
    offset = f_offset[:, :, 2].copy()
    offset[:, :r_norm2.size] -= min_depth * r_norm2
    gain = np.broadcast_to(f_gain[:, 2], (len(points), *f_gain[:, 2].shape)).copy()
    labels = [f"depth of point {i} >= {min_depth:g}" for i in range(len(points))]
    return PolynomialFamily(offset, gain, labels, "depth")


def halfspace_polynomial(traj: TrajectoryData, direction: np.ndarray, origin: np.ndarray,
                         distance: float) -> tuple[np.ndarray, np.ndarray]:
    """Offset (delta + 1,) and gain (delta + 1, n_x) of d'(t(a) - o) - w (eq. 31 for every a)."""
    d = np.asarray(direction, float)
    offset = traj.C0 @ d
    offset[0] -= d @ np.asarray(origin, float) + distance
    gain = np.einsum("knx,n->kx", traj.translation_gain(), d)
    return offset, gain


def workspace_polynomials(traj: TrajectoryData, workspace: list, backoff: float) -> PolynomialFamily:
    """Workspace half-spaces that hold for every a (entries without an abscissa `at`)."""
    rows = [(halfspace_polynomial(traj, w.direction, w.origin, w.distance + backoff), f"workspace {k}")
            for k, w in enumerate(workspace) if w.at is None]
    return _stack(rows, traj, "workspace")


def body_halfspace_polynomial(traj: TrajectoryData, direction: np.ndarray, body_point_C: np.ndarray,
                              center: np.ndarray, radius: float) -> tuple[np.ndarray, np.ndarray]:
    """n'(P(a) - c) - rho, times ||r(a)||^2 > 0, for a point P(a) = t(a) + R(a) o rigidly attached
    to the camera (o in the camera frame): offset (delta + 2 gamma + 1,) and gain
    (delta + 2 gamma + 1, n_x).

    With R(a) = E(r(a)) / ||r(a)||^2 (eq. 17) the product is the polynomial
    n'(t(a) - c) ||r||^2 + n'E(r(a)) o - rho ||r||^2, affine in x.
    """
    n = np.asarray(direction, float)
    r_norm2 = squared_norm_polynomial(traj.rotation)
    base_offset, base_gain = halfspace_polynomial(traj, n, center, 0.0)
    offset = product(base_offset, r_norm2)
    offset[:r_norm2.size] += np.einsum("kmn,m,n->k", rotation_polynomial(traj.rotation), n,
                                       np.asarray(body_point_C, float))
    offset[:r_norm2.size] -= radius * r_norm2
    gain = product(base_gain, r_norm2[:, None])
    return offset, gain


def obstacle_halfspace_polynomials(traj: TrajectoryData, obstacle_index: int, center: np.ndarray,
                                   radius: float, normals: np.ndarray, breaks: np.ndarray,
                                   body_points_C: np.ndarray | None = None) -> PolynomialFamily:
    """Separating half-spaces n_k'(P(a) - c) >= rho on each sub-interval [breaks[k], breaks[k+1]].

    P is the camera center t(a) and, when given, every point rigidly attached to the camera
    (`body_points_C`, camera frame). Each member is reparametrized to s in [0, 1]; a trajectory
    satisfying every member keeps those points outside the sphere (center c, radius rho) for
    every a, since each half-space excludes it. Members are ordered piece by piece.
    """
    points = None if body_points_C is None or len(body_points_C) == 0 else \
        np.vstack([np.zeros(3), np.asarray(body_points_C, float)])
    offsets, gains, labels = [], [], []
    for k, n in enumerate(normals):
        if points is None:
            members = [(halfspace_polynomial(traj, n, center, radius), "camera center")]
        else:
            members = [(body_halfspace_polynomial(traj, n, o, center, radius),
                        "camera center" if j == 0 else f"camera point {j - 1}") for j, o in enumerate(points)]
        T = reparametrization_matrix(members[0][0][0].size - 1, float(breaks[k]), float(breaks[k + 1]))
        for (offset, gain), what in members:
            offsets.append(T @ offset)
            gains.append(T @ gain)
            labels.append(f"obstacle {obstacle_index} ({what}) on a in [{breaks[k]:.3g}, {breaks[k + 1]:.3g}]")
    if not offsets:
        return _stack([], traj, "obstacle")
    return PolynomialFamily(np.array(offsets), np.array(gains), labels, "obstacle")


def squared_distance_polynomials(traj: TrajectoryData, center: np.ndarray, body_points_C: np.ndarray
                                 ) -> tuple[np.ndarray, np.ndarray]:
    """Squared distances to a point c along a trajectory without free coefficients (eq. 16-17).

    For the camera center ||t(a) - c||^2; for a point o_j rigidly attached to the camera
    (P_j = t + E(r) o_j / ||r||^2) the polynomial ||P_j(a) - c||^2 ||r(a)||^4 =
    ||(t(a) - c) ||r(a)||^2 + E(r(a)) o_j||^2, to be divided by ||r(a)||^4.

    Args:
        center: (3,) c, F_des.
        body_points_C: (m, 3) points o_j in the camera frame.

    Returns:
        (2 delta + 1,) coefficients for the center and (m, 2 delta + 4 gamma + 1) for the points,
        problem units squared.
    """
    rel = traj.C0.copy()
    rel[0] -= np.asarray(center, float)
    r_norm2 = squared_norm_polynomial(traj.rotation)
    points = np.reshape(body_points_C, (-1, 3))
    scaled = np.repeat(product(rel, r_norm2[:, None])[None], len(points), axis=0)  # (t - c) ||r||^2
    scaled[:, :r_norm2.size] += np.einsum("kmn,jn->jkm", rotation_polynomial(traj.rotation), points)
    return product(rel, rel).sum(axis=1), product(scaled, scaled, axis=1).sum(axis=2)


def fixed_obstacle_polynomials(traj: TrajectoryData, obstacles: list, clearance: float,
                               body_points_C: np.ndarray) -> PolynomialFamily:
    """||P(a) - c||^2 - rho^2 (times ||r(a)||^4 for camera points) of a trajectory without free
    coefficients: exact, so no separating planes are needed when nothing can move.

    Args:
        obstacles: objects with `center` and `radius`; rho = radius + clearance.
        body_points_C: (m, 3) points rigidly attached to the camera, camera frame.
    """
    if traj.n_free:
        raise ValueError("fixed_obstacle_polynomials needs a trajectory without free coefficients")
    r_norm2 = squared_norm_polynomial(traj.rotation)
    r_norm4 = product(r_norm2, r_norm2)
    rows = []
    for k, ob in enumerate(obstacles):
        rho = ob.radius + clearance
        center, points = squared_distance_polynomials(traj, ob.center, body_points_C)
        rows.append((difference(center, [rho ** 2]), f"obstacle {k} (camera center)"))
        rows += [(difference(h, rho ** 2 * r_norm4), f"obstacle {k} (camera point {j})")
                 for j, h in enumerate(points)]
    width = max((h.size for h, _ in rows), default=1)
    rows = [((np.pad(h, (0, width - h.size)), np.zeros((width, 0))), name) for h, name in rows]
    return _stack(rows, traj, "obstacle")


def linearized_families(build: Callable[[np.ndarray], list[PolynomialFamily]],
                        rotation_of: Callable[[np.ndarray], np.ndarray], x0: np.ndarray,
                        y0: np.ndarray, step: float = 1e-2,
                        independent: list[PolynomialFamily] = ()) -> list[PolynomialFamily]:
    """Families h(a; x, y) affine in x, linearized in the free rotation coefficients y at (x0, y0).

    With gamma >= 2 every family is polynomial in y (E(r) is quadratic in r, eq. 18, times the
    translation), so h(x, y) ~ h(x, y0) + J (y - y0) with J = dh/dy at (x0, y0) from central
    differences. They are exact up to rounding for the families at most quadratic in y
    (visibility, depth, half-spaces); for the exact obstacle distances of the camera points
    (quartic in y, `fixed_obstacle_polynomials`) J carries an O(step^2) error, which changes the
    model of the step, not what is certified.

    Args:
        build: the families that depend on the rotation, at the rotation coefficients r
            (gamma + 1, 4), affine in x (unnormalized), always the same members in the same order.
        rotation_of: y -> r, the rotation family (trajectory.RotationFamily.coefficients).
        x0, y0: the linearization point.
        step: difference step in y (Euler-parameter units).
        independent: families that do not depend on the rotation (workspace, half-spaces of the
            camera center alone), built once by the caller and returned with a zero gain in y.

    Returns:
        The linearized families, then the independent ones, over the stacked decision vector
        (x, y): gain (N, deg + 1, n_x + n_y).
    """
    base = build(rotation_of(y0))
    columns = [[] for _ in base]
    for j in range(y0.size):
        e = np.zeros(y0.size)
        e[j] = step
        plus, minus = build(rotation_of(y0 + e)), build(rotation_of(y0 - e))
        for k in range(len(base)):
            columns[k].append((plus[k].coefficients(x0) - minus[k].coefficients(x0)) / (2.0 * step))
    out = []
    for family, cols in zip(base, columns):
        J = np.stack(cols, axis=2) if cols else np.zeros((*family.offset.shape, 0))
        out.append(PolynomialFamily(family.offset - J @ y0, np.concatenate([family.gain, J], axis=2),
                                    family.labels, family.kind))
    for family in independent:
        zero = np.zeros((*family.offset.shape, y0.size))
        out.append(PolynomialFamily(family.offset, np.concatenate([family.gain, zero], axis=2),
                                    family.labels, family.kind))
    return out


def _stack(rows: list, traj: TrajectoryData, kind: str) -> PolynomialFamily:
    if not rows:
        deg = traj.C0.shape[0] - 1
        return PolynomialFamily(np.zeros((0, deg + 1)), np.zeros((0, deg + 1, traj.n_free)), [], kind)
    return PolynomialFamily(np.array([r[0][0] for r in rows]), np.array([r[0][1] for r in rows]),
                            [r[1] for r in rows], kind)
