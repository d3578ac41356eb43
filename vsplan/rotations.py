"""Rotation angles of rotation matrices, through Drake's angle-axis conversion."""

from __future__ import annotations

import numpy as np
from pydrake.math import RotationMatrix


def rotation_angle_deg(R: np.ndarray) -> float | np.ndarray:
    """Angle of a rotation matrix, or of each of a stack, in degrees (in [0, 180]).

    Args:
        R: (3, 3) rotation matrix, or (N, 3, 3) rotation matrices.

    Returns:
        The angle of RotationMatrix(R).ToAngleAxis() in degrees: a float for one matrix,
        an (N,) array for a stack.
    """
    R = np.asarray(R, float)
    if R.ndim == 2:
        return float(np.degrees(RotationMatrix(R).ToAngleAxis().angle()))
    return np.array([np.degrees(RotationMatrix(m).ToAngleAxis().angle()) for m in R])
