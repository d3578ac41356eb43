"""Levenberg–Marquardt for block-arrow least squares: bundle adjustment by the Schur complement.

The unknowns are a few shared (pose) parameters and, per point, a small block that only that
point's residuals depend on. The normal equations (J^T J + D) dx = -J^T r then have an arrow
shape: a dense pose block U, block-diagonal point blocks V_k, coupling blocks W_k. Eliminating
the points, (U - sum W_k V_k^-1 W_k^T) dp = -g_p + sum W_k V_k^-1 g_k, costs O(n) instead of the
O(n^3) of a dense solve, and dq_k = -V_k^-1 (g_k + W_k^T dp) follows point by point.

The damping is lambda * D^2, D^2 the largest diagonal of J^T J seen so far (MINPACK's scaling).
A step is accepted when it decreases the cost; lambda then shrinks by Nielsen's rule (by
max(1/3, 1 - (2 rho - 1)^3), rho the actual over the predicted reduction), and grows by 2, 4,
8, ... on each rejection in a row (H. B. Nielsen, "Damping parameter in Marquardt's method",
IMM-REP-1999-05, DTU, 1999). It
stops on MINPACK's tests: relative cost reduction (actual and predicted) at most ftol, scaled
step at most xtol times the scaled parameters, largest cosine between the residual and a
Jacobian column at most gtol, or max_evaluations residual evaluations.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

#: Initial damping, relative to the scaled diagonal.
INITIAL_DAMPING = 1e-3
#: Smallest damping (a Gauss-Newton step, kept solvable).
MIN_DAMPING = 1e-16
#: Largest damping before the iteration gives up (no step decreases the cost).
MAX_DAMPING = 1e16


@dataclass(frozen=True)
class BlockArrow:
    """Where a block-arrow Jacobian keeps its blocks.

    Attributes:
        shared: number of shared (pose) parameters, the first columns.
        rows: (n, r) residual rows of each point.
        cols: (n, c) parameter columns of each point.
    """

    shared: int
    rows: np.ndarray
    cols: np.ndarray

    def blocks(self, J: np.ndarray, r: np.ndarray):
        """(pose blocks (n, r, s), point blocks (n, r, c), residual blocks (n, r)) of J and r."""
        return J[self.rows, :self.shared], J[self.rows[:, :, None], self.cols[:, None, :]], r[self.rows]


def schur_step(A: np.ndarray, B: np.ndarray, r: np.ndarray, damping_shared: np.ndarray,
               damping_points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Solve (J^T J + diag(damping)) dx = -J^T r by the Schur complement of the point blocks.

    Args:
        A: (n, r, s) Jacobian of each point's residuals with respect to the shared parameters.
        B: (n, r, c) Jacobian of each point's residuals with respect to its own parameters.
        r: (n, r) residuals of each point.
        damping_shared: (s,) diagonal added to the shared block of J^T J.
        damping_points: (n, c) diagonal added to each point block.

    Returns:
        (shared step (s,), point steps (n, c)).
    """
    At = A.transpose(0, 2, 1)
    Bt = B.transpose(0, 2, 1)
    U = np.einsum("nij,njk->ik", At, A) + np.diag(damping_shared)
    V = Bt @ B
    idx = np.arange(B.shape[2])
    V[:, idx, idx] += damping_points
    W = At @ B  # (n, s, c)
    g_shared = np.einsum("nij,nj->i", At, r)
    g_points = (Bt @ r[:, :, None])[:, :, 0]
    Vinv_Wt = np.linalg.solve(V, W.transpose(0, 2, 1))  # (n, c, s)
    Vinv_g = np.linalg.solve(V, g_points[:, :, None])[:, :, 0]
    S = U - np.einsum("nij,njk->ik", W, Vinv_Wt)
    dp = np.linalg.solve(S, -g_shared + np.einsum("nij,nj->i", W, Vinv_g))
    dq = -Vinv_g - Vinv_Wt @ dp
    return dp, dq


def levenberg_marquardt(residuals: Callable[[np.ndarray], np.ndarray],
                        jacobian: Callable[[np.ndarray], np.ndarray], x0: np.ndarray,
                        structure: BlockArrow, ftol: float, xtol: float, gtol: float,
                        max_evaluations: int) -> tuple[np.ndarray, np.ndarray]:
    """Minimize ||residuals(x)||^2 from x0; `jacobian` is called at accepted iterates only.

    Returns:
        (x, residuals at x).
    """
    x = np.asarray(x0, float).copy()
    r = residuals(x)
    cost, evaluations = float(r @ r), 1
    scale = np.zeros_like(x)
    damping, growth = INITIAL_DAMPING, 2.0
    while evaluations < max_evaluations:
        J = jacobian(x)
        column_norms = np.linalg.norm(J, axis=0)
        scale = np.maximum(scale, column_norms ** 2)
        if cost == 0.0 or _gradient_small(J, r, column_norms, cost, gtol):
            break
        A, B, rb = structure.blocks(J, r)
        while True:
            step = _damped_step(structure, A, B, rb, damping * scale)
            r_new = residuals(x + step)
            evaluations += 1
            cost_new = float(r_new @ r_new)
            predicted = cost - float(np.sum((r + J @ step) ** 2))
            step_small = np.linalg.norm(np.sqrt(scale) * step) <= xtol * np.linalg.norm(np.sqrt(scale) * x)
            if np.isfinite(cost_new) and cost_new < cost:
                break
            damping, growth = damping * growth, 2 * growth
            if evaluations >= max_evaluations or damping > MAX_DAMPING or step_small:
                return x, r
        reduction = cost - cost_new
        rho = reduction / predicted if predicted > 0 else 0.0
        damping = max(damping * max(1 / 3, 1 - (2 * rho - 1) ** 3), MIN_DAMPING)
        growth, small_reduction = 2.0, max(reduction, predicted) <= ftol * cost
        x, r, cost = x + step, r_new, cost_new
        if small_reduction or step_small:
            break
    return x, r


def _damped_step(structure: BlockArrow, A, B, r, damping: np.ndarray) -> np.ndarray:
    """The full step of schur_step with the diagonal `damping` (one entry per parameter)."""
    dp, dq = schur_step(A, B, r, damping[:structure.shared], damping[structure.cols])
    step = np.zeros_like(damping)
    step[:structure.shared] = dp
    step[structure.cols] = dq
    return step


def _gradient_small(J, r, column_norms, cost, gtol) -> bool:
    """MINPACK's gtol test: every column of J nearly orthogonal to the residual."""
    norms = np.where(column_norms > 0, column_norms, np.inf)
    return float(np.max(np.abs(J.T @ r) / norms)) <= gtol * np.sqrt(cost)
