"""Rotations as Euler parameters, the pinhole projection, and small frame helpers.

Conventions (docs/method.md): F_abs = F_des. A camera pose is (R, t) with R the camera axes expressed
in F_des and t the camera center in F_des, so a point q (F_des) projects as d p = K R'(q - t)
(paper eq. 3). Camera axes: x right, y down, z forward. Euler parameters r = (r1, r2, r3, r4) with
r4 the scalar part, i.e. Drake's quaternion (w, x, y, z) = (r4, r1, r2, r3).
"""

from __future__ import annotations

import numpy as np
from pydrake.math import RotationMatrix


def euler_matrix(r: np.ndarray) -> np.ndarray:
    """E(r) of paper eq. 18: the unnormalized rotation matrix of Euler parameters r.

    Args:
        r: (..., 4) Euler parameters (r1, r2, r3, r4), r4 scalar; any non-zero norm.

    Returns:
        (..., 3, 3) matrices equal to ||r||^2 times the rotation matrix of r.
    """
    r1, r2, r3, r4 = np.moveaxis(np.asarray(r, dtype=float), -1, 0)
    rows = [
        [r1 * r1 - r2 * r2 - r3 * r3 + r4 * r4, 2 * (r1 * r2 - r3 * r4), 2 * (r1 * r3 + r2 * r4)],
        [2 * (r1 * r2 + r3 * r4), -r1 * r1 + r2 * r2 - r3 * r3 + r4 * r4, 2 * (r2 * r3 - r1 * r4)],
        [2 * (r1 * r3 - r2 * r4), 2 * (r2 * r3 + r1 * r4), -r1 * r1 - r2 * r2 + r3 * r3 + r4 * r4],
    ]
    return np.stack([np.stack(row, axis=-1) for row in rows], axis=-2)


def euler_parameters(R: np.ndarray) -> np.ndarray:
    """xi(R) of paper eq. 21: unit Euler parameters with E(xi(R)) = R and r4 = cos(theta/2) >= 0.

    Args:
        R: (3, 3) rotation matrix.

    Returns:
        (4,) unit Euler parameters (r1, r2, r3, r4).
    """
    q = RotationMatrix(np.asarray(R, dtype=float)).ToQuaternion()
    r = np.array([q.x(), q.y(), q.z(), q.w()])
    return -r if r[3] < 0 else r


def rotation_from_euler_parameters(r: np.ndarray) -> np.ndarray:
    """R = E(r) / ||r||^2 (paper eq. 17), for any non-zero r: (..., 4) -> (..., 3, 3)."""
    r = np.asarray(r, dtype=float)
    return euler_matrix(r) / np.sum(r * r, axis=-1)[..., None, None]


def aligned_euler_parameters(R_ini: np.ndarray, R_des: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """xi(R_ini) and xi(R_des) with the sign of the latter chosen so that xi_ini . xi_des >= 0."""
    xi_ini = euler_parameters(R_ini)
    xi_des = euler_parameters(R_des)
    if xi_ini @ xi_des < 0:
        xi_des = -xi_des
    return xi_ini, xi_des


def project(K: np.ndarray, R: np.ndarray, t: np.ndarray, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Pinhole projection of paper eq. 3.

    Args:
        K: (3, 3) intrinsics, pixels.
        R: (3, 3) camera axes in F_des.
        t: (3,) camera center in F_des.
        q: (n, 3) points in F_des.

    Returns:
        p_px (n, 2) pixel coordinates and depth (n,) along the optical axis (units of q).
    """
    q_C = (np.asarray(q, dtype=float) - t) @ R
    f = q_C @ np.asarray(K, dtype=float).T
    depth = q_C[:, 2]
    return f[:, :2] / depth[:, None], depth


def look_at(position: np.ndarray, target: np.ndarray, up: np.ndarray = (0.0, 0.0, 1.0),
            roll: float = 0.0) -> np.ndarray:
    """Camera axes (columns x right, y down, z forward) of a camera at `position` looking at `target`.

    Args:
        position: (3,) camera center.
        target: (3,) point on the optical axis.
        up: (3,) world direction that appears "up" in the image (before roll).
        roll: rotation about the optical axis, radians (positive turns the image content clockwise).

    Returns:
        (3, 3) rotation matrix R with R[:, 2] the optical axis.
    """
    z = np.asarray(target, float) - np.asarray(position, float)
    z /= np.linalg.norm(z)
    x = np.cross(z, np.asarray(up, float))
    if np.linalg.norm(x) < 1e-9:
        raise ValueError("look_at: the optical axis is parallel to the up direction")
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    R = np.column_stack([x, y, z])
    c, s = np.cos(roll), np.sin(roll)
    return R @ np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def skew(w: np.ndarray) -> np.ndarray:
    """[w]_x, the cross-product matrix of a 3-vector."""
    return np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])
