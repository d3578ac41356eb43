"""Analytic Jacobians of the two views' pixel residuals (vsplan.estimation.uncertainty).

A point P (F_des) is seen at Y = R'(P - t) by the initial camera (axes R, center t; paper eq. 3)
and at Y = P by the desired one; its pixel is ((fx Y_0 + s Y_1) / Y_2 + cx, fy Y_1 / Y_2 + cy).
The estimate's parameters theta move the points (d P / d theta, given), the initial view's
rotation by a left perturbation R = exp([w]x) R_hat and its center t (theta's last three
entries); at w = 0, dY = R_hat'(dP - dt + [P - t]x dw).
"""

from __future__ import annotations

import numpy as np


def residual_jacobians(K: np.ndarray, R: np.ndarray, t: np.ndarray, P: np.ndarray, dP: np.ndarray,
                       rotation: slice) -> tuple[np.ndarray, np.ndarray]:
    """The analytic Jacobians of `uncertainty.view_residuals` in theta and in k = (fx, fy, cx, cy)
    (module docstring); the pixel's dY-Jacobian is
    [[fx, s, -(fx Y_0 + s Y_1) / Y_2], [0, fy, -fy Y_1 / Y_2]] / Y_2.

    Args:
        K: intrinsics (skew kept), pixels.
        R, t, P: the geometry at theta (F_des), w = theta[rotation] = 0 and t = theta[-3:].
        dP: (n, 3, p) d P / d theta.
        rotation: the entries w of theta.

    Returns:
        J (4n, p) and Jk (4n, 4), rows as `view_residuals` orders them.
    """
    n, p = dP.shape[0], dP.shape[2]
    dt = np.zeros((3, p))
    dt[:, p - 3:] = np.eye(3)
    dw = np.zeros((3, p))
    dw[:, rotation] = np.eye(3)
    v = P - t
    dY_ini = np.einsum("ji,njp->nip", R, dP - dt[None] + np.einsum("nij,jp->nip", cross_matrices(v), dw))
    rows, rows_k = [], []
    for Y, dY in ((np.asarray(P, float), dP), (v @ R, dY_ini)):
        pixel_Y, pixel_k = pixel_jacobians(K, Y)
        rows.append(np.einsum("nij,njp->nip", pixel_Y, dY).reshape(2 * n, p))
        rows_k.append(pixel_k.reshape(2 * n, 4))
    return np.vstack(rows), np.vstack(rows_k)


def pixel_jacobians(K: np.ndarray, Y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(n, 2, 3) d pixel / d Y and (n, 2, 4) d pixel / d (fx, fy, cx, cy) of points Y (n, 3) in
    the camera frame."""
    fx, skew, fy = K[0, 0], K[0, 1], K[1, 1]
    z = Y[:, 2]
    out = np.zeros((len(Y), 2, 3))
    out[:, 0, 0], out[:, 0, 1], out[:, 0, 2] = fx / z, skew / z, -(fx * Y[:, 0] + skew * Y[:, 1]) / z ** 2
    out[:, 1, 1], out[:, 1, 2] = fy / z, -fy * Y[:, 1] / z ** 2
    k = np.zeros((len(Y), 2, 4))
    k[:, 0, 0], k[:, 1, 1], k[:, 0, 2], k[:, 1, 3] = Y[:, 0] / z, Y[:, 1] / z, 1.0, 1.0
    return out, k


def cross_matrices(v: np.ndarray) -> np.ndarray:
    """(n, 3, 3) [v_i]x with [v]x w = v x w."""
    out = np.zeros((len(v), 3, 3))
    out[:, 0, 1], out[:, 0, 2], out[:, 1, 2] = -v[:, 2], v[:, 1], -v[:, 0]
    return out - out.transpose(0, 2, 1)
