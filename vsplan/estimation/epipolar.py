"""Essential-matrix hypotheses refined together on the Sampson distance (Hartley & Zisserman,
Multiple View Geometry, 2nd ed., eq. 11.9), before bundle adjustment (vsplan.estimation.hypotheses).

A pose (R, t), x_ini ~ R x_des + t with ||t|| = 1, has the essential matrix E = [t]x R. Point k
(normalized coordinates a_k = (x_des, 1), b_k = (x_ini, 1)) has the epipolar residual
e_k = b_k' E a_k and, in pixels of a camera with focal lengths (fx, fy), the Sampson distance

    r_k = e_k / sqrt((E a_k)_0^2 / fx^2 + (E a_k)_1^2 / fy^2 + (E' b_k)_0^2 / fx^2 + (E' b_k)_1^2 / fy^2),

the first-order distance of the pixel pair to the nearest pair that fits E exactly. Its sum of
squares is, to first order in the residuals, the two-view bundle-adjustment cost of that pose with
every point placed at its best (the gold-standard cost minimized over the points). So the
minima of the Sampson cost over the five pose unknowns are those of bundle adjustment where the
fit is good, and only its distinct minima need the full refinement of 3n + 5 unknowns.

E is the same for the four decompositions (R, +-t) and (R_pi R, +-t), R_pi the half turn about t:
one refinement serves them all; which one keeps the points in front is for bundle adjustment.

Every start is refined at once (numpy over the starts): each Levenberg-Marquardt iteration is a
few array products for all of them, where a refinement per start would pay numpy's per-call
overhead per start.
"""

from __future__ import annotations

import numpy as np

#: Levenberg-Marquardt iterations at most (a start still improving then is kept as it is).
MAX_ITERATIONS = 60
#: A start has converged when an accepted step lowers its cost by at most COST_TOLERANCE
#: (relative), moves it by at most STEP_TOLERANCE (radians), or leaves a cost below
#: ZERO_COST px^2 (exact data).
COST_TOLERANCE = 1e-8
STEP_TOLERANCE = 1e-8
ZERO_COST = 1e-20
#: Initial damping (relative to the normal matrix's largest diagonal) and its growth on a
#: rejected step (and shrinkage on an accepted one, down to MIN_DAMPING: the step along t is
#: free, so the system needs some damping); a start whose damping grows past MAX_DAMPING has no
#: step left that lowers its cost.
INITIAL_DAMPING = 1e-3
DAMPING_GROWTH = 4.0
DAMPING_SHRINK = 1.0 / 3.0
MIN_DAMPING = 1e-12
MAX_DAMPING = 1e16
#: Denominators below this (normalized units squared) are held at it: a point at an epipole.
TINY = 1e-300
#: [v]x = (v @ _SKEW).reshape(3, 3): the cross-product matrix as a linear map of v.
_SKEW = np.array([[0, 0, 0, 0, 0, -1, 0, 1, 0], [0, 0, 1, 0, 0, 0, -1, 0, 0],
                  [0, -1, 0, 1, 0, 0, 0, 0, 0]], float)
#: [e_k]x, k = 0, 1, 2.
_UNIT_SKEWS = _SKEW.reshape(3, 3, 3)


class _Views:
    """Both views' homogeneous normalized coordinates and the pixel weights of the gradient."""

    def __init__(self, x_des: np.ndarray, x_ini: np.ndarray, f: np.ndarray):
        n = len(x_des)
        self.a = np.column_stack([x_des, np.ones(n)])  # (n, 3)
        self.b = np.column_stack([x_ini, np.ones(n)])
        self.aT, self.bT = self.a.T.copy(), self.b.T.copy()
        self.w = np.array([1.0 / f[0] ** 2, 1.0 / f[1] ** 2, 0.0])  # (1 / fx^2, 1 / fy^2, 0)
        self.ba = (self.b[:, :, None] * self.a[:, None, :]).reshape(n, 9)  # d e_k / d E

    def residuals(self, R: np.ndarray, t: np.ndarray):
        """(S, n) Sampson distances (pixels) of S poses, and what their Jacobian reuses."""
        T = (t @ _SKEW).reshape(-1, 3, 3)
        E = T @ R
        Ea = E @ self.aT  # (S, 3, n)
        Etb = E.transpose(0, 2, 1) @ self.bT
        e = np.sum(Ea * self.bT, axis=1)
        denominator = np.maximum(self.w @ (Ea * Ea + Etb * Etb), TINY)
        root = np.sqrt(denominator)
        return e / root, (T, Ea, Etb, denominator, root)

    def jacobian(self, R: np.ndarray, r: np.ndarray, parts) -> np.ndarray:
        """(S, n, 6) d r / d (w, dt): a left rotation w (R <- exp([w]x) R) and a translation
        step dt (t <- (t + dt) / ||t + dt||; the step along t changes nothing)."""
        T, Ea, Etb, denominator, root = parts
        S, n = r.shape
        wEa = (Ea * self.w[:, None]).transpose(0, 2, 1)  # (S, n, 3)
        wEtb = (Etb * self.w[:, None]).transpose(0, 2, 1)
        d_denominator = (wEa[:, :, :, None] * self.a[None, :, None, :]
                         + self.b[None, :, :, None] * wEtb[:, :, None, :]).reshape(S, n, 9)
        dr_dE = self.ba / root[:, :, None] - (r / denominator)[:, :, None] * d_denominator
        UR = _UNIT_SKEWS @ R[:, None]  # (S, 3, 3, 3): [e_k]x R = d E / d t_k
        moves = np.concatenate([T[:, None] @ UR, UR], axis=1).reshape(S, 6, 9)
        return dr_dE @ moves.transpose(0, 2, 1)


def sampson_residuals(R: np.ndarray, t: np.ndarray, x_des: np.ndarray, x_ini: np.ndarray,
                      f: np.ndarray) -> np.ndarray:
    """(S, n) Sampson distances, pixels, of S poses (R (S, 3, 3), unit t (S, 3)); x_des,
    x_ini (n, 2) normalized coordinates, f the focal lengths (pixels)."""
    return _Views(x_des, x_ini, f).residuals(np.asarray(R, float), np.asarray(t, float))[0]


def refine_essential(R: np.ndarray, t: np.ndarray, x_des: np.ndarray, x_ini: np.ndarray,
                     f: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Refine S pose hypotheses on the Sampson cost (module docstring), all at once.

    Start s moves by a left rotation w (R <- exp([w]x) R, radians in the initial camera frame,
    taken by the Cayley map) and a translation step (t <- (t + dt) / ||t + dt||); each start
    has its own damping and stops on its own.

    Args:
        R: (S, 3, 3) rotations, desired to initial camera frame.
        t: (S, 3) translations (normalized to unit length here).
        x_des, x_ini: (n, 2) normalized image coordinates of both views.
        f: (2,) focal lengths fx, fy (pixels), for residuals in pixels.

    Returns:
        (R, t, cost): the refined rotations (S, 3, 3), unit translations (S, 3) and Sampson
        costs (S,), sums of squared pixel distances.
    """
    views = _Views(x_des, x_ini, f)
    R = np.array(R, float)
    t = np.array(t, float)
    t /= np.linalg.norm(t, axis=1, keepdims=True)
    r, parts = views.residuals(R, t)
    cost = np.sum(r * r, axis=1)
    damping = None
    active = cost > ZERO_COST
    for _ in range(MAX_ITERATIONS):
        if not active.any():
            break
        J = views.jacobian(R, r, parts)
        Jt = J.transpose(0, 2, 1)
        A = Jt @ J
        if damping is None:
            scale = np.max(np.diagonal(A, axis1=1, axis2=2), axis=1)
            scale = np.where(np.isfinite(scale) & (scale > 0), scale, 1.0)
            damping, least = INITIAL_DAMPING * scale, MIN_DAMPING * scale
        system = np.where(active[:, None, None] & np.isfinite(A), A, 0.0) + damping[:, None, None] * np.eye(6)
        step = -np.linalg.solve(system, np.nan_to_num(Jt @ r[:, :, None]))[:, :, 0]
        R_new, t_new = _moved(R, t, step)
        r_new, parts_new = views.residuals(R_new, t_new)
        cost_new = np.sum(r_new * r_new, axis=1)
        better = active & (cost_new < cost)  # a nan cost is not better
        converged = better & ((cost - cost_new <= COST_TOLERANCE * cost) | (cost_new <= ZERO_COST)
                              | (np.max(np.abs(step), axis=1) <= STEP_TOLERANCE))
        converged |= ~better & (damping > MAX_DAMPING * scale)
        if better.any():
            R[better], t[better], r[better], cost[better] = R_new[better], t_new[better], r_new[better], cost_new[better]
            parts = tuple(_select(better, p_new, p) for p_new, p in zip(parts_new, parts))
        damping = np.where(better, np.maximum(damping * DAMPING_SHRINK, least), damping * DAMPING_GROWTH)
        active &= ~converged
    return R, t, cost


def same_essential(t1: np.ndarray, R1: np.ndarray, t2: np.ndarray, R2: np.ndarray, tol: float) -> bool:
    """Whether two poses have the same essential matrix up to sign, within tol (1 - |cosine| of
    the unit-norm matrices)."""
    E1, E2 = (t1 @ _SKEW).reshape(3, 3) @ R1, (t2 @ _SKEW).reshape(3, 3) @ R2
    return 1.0 - abs(float(np.sum(E1 * E2))) / (np.linalg.norm(E1) * np.linalg.norm(E2)) < tol


def decompositions(R: np.ndarray, t: np.ndarray):
    """The four poses of E = [t]x R: (R, t), (R, -t), (R_pi R, t), (R_pi R, -t), R_pi = 2 t t' - I
    the half turn about the unit t."""
    R_pi = 2.0 * np.outer(t, t) - np.eye(3)
    for Rk in (R, R_pi @ R):
        for sign in (1.0, -1.0):
            yield Rk, sign * t


def _select(mask: np.ndarray, new: np.ndarray, old: np.ndarray) -> np.ndarray:
    return np.where(mask.reshape((-1,) + (1,) * (new.ndim - 1)), new, old)


def _moved(R: np.ndarray, t: np.ndarray, step: np.ndarray):
    """The poses after a step (S, 6) of the unknowns (refine_essential): the rotation by the
    Cayley map of w, C = I + 2 ([q]x + [q]x^2) / (1 + q'q) with q = w / 2 (a rotation matrix
    exactly, exp([w]x) to first order)."""
    q = 0.5 * step[:, :3]
    Q = (q @ _SKEW).reshape(-1, 3, 3)
    C = np.eye(3) + (2.0 / (1.0 + np.sum(q * q, axis=1)))[:, None, None] * (Q + Q @ Q)
    t_new = t + step[:, 3:]
    return C @ R, t_new / np.linalg.norm(t_new, axis=1, keepdims=True)
