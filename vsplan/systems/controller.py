"""The image-based tracking controller of Mezouar & Chaumette (2002), and classic IBVS.

Control law (pixels converted to normalized coordinates with K_hat, x = K_hat^-1 p):

    v = -lambda L^+ (s - s*) + L^+ ds*/dt

with s the measured features, s*(t) the reference, L the (2n x 6) interaction matrix of points
built from K_hat and the planned depths Z*(t), and v = (v, omega) the camera twist in the camera
frame C. With a constant reference (ds*/dt = 0) this is classic IBVS to a fixed goal.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.systems.framework import BasicVector, Context, LeafSystem

#: Where the interaction matrix is evaluated: at the reference (Mezouar & Chaumette), at the
#: current measured features (classic IBVS), or the mean of the two.
INTERACTION_CHOICES = ("reference", "current", "mean")


@dataclass(frozen=True)
class ControllerGains:
    """Gains of the tracking controller.

    Attributes:
        gain: lambda, 1/s.
        max_linear_speed: saturation of ||v||, plan units (meters) per second.
        max_angular_speed: saturation of ||omega||, rad/s.
        interaction: where L is evaluated, one of INTERACTION_CHOICES.
        min_features: fewer valid features than this commands zero velocity.
    """

    gain: float = 1.0
    max_linear_speed: float = 0.2
    max_angular_speed: float = 0.8
    interaction: str = "reference"
    min_features: int = 4


def normalized_points(K_hat: np.ndarray, p_px: np.ndarray) -> np.ndarray:
    """x = K_hat^-1 (u, v, 1): (n, 2) normalized image coordinates of (n, 2) pixel points.

    K_hat is upper triangular with last row (0, 0, 1) (eq. 37), so the map is affine.
    """
    K_inv = _inverse_intrinsics(K_hat)
    return np.asarray(p_px, float).reshape(-1, 2) @ K_inv[:2, :2].T + K_inv[:2, 2]


def normalized_rates(K_hat: np.ndarray, dp_px: np.ndarray) -> np.ndarray:
    """(n, 2) rates of normalized coordinates from (n, 2) pixel rates (K_hat affine, eq. 37)."""
    return np.asarray(dp_px, float).reshape(-1, 2) @ _inverse_intrinsics(K_hat)[:2, :2].T


def _inverse_intrinsics(K: np.ndarray) -> np.ndarray:
    """K^-1 in closed form for K = [[fx, s, cx], [0, fy, cy], [0, 0, 1]]."""
    fx, s, cx, fy, cy = K[0, 0], K[0, 1], K[0, 2], K[1, 1], K[1, 2]
    return np.array([[1.0 / fx, -s / (fx * fy), (s * cy - cx * fy) / (fx * fy)],
                     [0.0, 1.0 / fy, -cy / fy],
                     [0.0, 0.0, 1.0]])


def interaction_matrix(x: np.ndarray, depth: np.ndarray) -> np.ndarray:
    """Interaction matrix of n image points (Chaumette & Hutchinson 2006, eq. 11).

    Args:
        x: (n, 2) normalized image coordinates.
        depth: (n,) depths Z > 0 (plan units).

    Returns:
        (2n, 6) L with ds/dt = L (v, omega), rows (x1, y1, x2, y2, ...), columns (v, omega).
    """
    x = np.asarray(x, float).reshape(-1, 2)
    inv_z = 1.0 / np.asarray(depth, float)
    u, v = x[:, 0], x[:, 1]
    zero = np.zeros_like(u)
    row_x = np.column_stack([-inv_z, zero, u * inv_z, u * v, -(1.0 + u * u), v])
    row_y = np.column_stack([zero, -inv_z, v * inv_z, 1.0 + v * v, -u * v, -u])
    return np.stack([row_x, row_y], axis=1).reshape(-1, 6)


def saturate_twist(twist: np.ndarray, max_linear: float, max_angular: float) -> np.ndarray:
    """Scales (v, omega) uniformly so that ||v|| <= max_linear and ||omega|| <= max_angular."""
    ratio = max(np.linalg.norm(twist[:3]) / max_linear, np.linalg.norm(twist[3:]) / max_angular, 1.0)
    return np.asarray(twist, float) / ratio


def tracking_twist(features_px: np.ndarray, valid: np.ndarray, reference_px: np.ndarray,
                   reference_rate_px: np.ndarray, depths: np.ndarray, K_hat: np.ndarray,
                   gains: ControllerGains) -> np.ndarray:
    """The control law v = -lambda L^+ (s - s*) + L^+ ds*/dt on the valid features.

    Args:
        features_px: (n, 2) measured features, pixels.
        valid: (n,) bool, which features are measured.
        reference_px: (n, 2) reference features s*(t), pixels.
        reference_rate_px: (n, 2) ds*/dt, pixels per second.
        depths: (n,) planned depths Z*(t), plan units.
        K_hat: (3, 3) estimated intrinsics.
        gains: controller gains.

    Returns:
        (6,) saturated camera twist (v, omega) in the camera frame: plan units/s and rad/s.
    """
    valid = np.asarray(valid, bool)
    if valid.sum() < gains.min_features:
        return np.zeros(6)
    s = normalized_points(K_hat, features_px)[valid]
    s_ref = normalized_points(K_hat, reference_px)[valid]
    ds_ref = normalized_rates(K_hat, reference_rate_px)[valid]
    z = np.asarray(depths, float)[valid]
    if gains.interaction == "reference":
        L = interaction_matrix(s_ref, z)
    elif gains.interaction == "current":
        L = interaction_matrix(s, z)
    else:
        L = 0.5 * (interaction_matrix(s, z) + interaction_matrix(s_ref, z))
    L_pinv = np.linalg.pinv(L)
    twist = -gains.gain * L_pinv @ (s - s_ref).ravel() + L_pinv @ ds_ref.ravel()
    return saturate_twist(twist, gains.max_linear_speed, gains.max_angular_speed)


class ImageTrackingController(LeafSystem):
    """Image-based tracking of a reference image trajectory (Mezouar & Chaumette 2002).

    Evaluates tracking_twist; invalid (lost) features are left out of the law. The output uses
    Drake's spatial-velocity order [omega; v] so that it connects directly to
    CameraVelocityToJointCommand or FreeFlyingCamera, which take m/s: the linear part is in plan
    units/s (the depths' unit), m/s for a metric plan (vsplan.sim.servo.AddPlannedServoLoop
    converts others). Direct feedthrough: the twist depends on the inputs, so a loop must close
    through a block whose outputs depend on its state only (the feature sources,
    FreeFlyingCamera and CameraVelocityToJointCommand are).

    .. pydrake_system::

        name: ImageTrackingController
        input_ports:
        - features
        - valid
        - reference_features
        - reference_rate
        - reference_depths
        output_ports:
        - V_WC_C

    Ports:
        features: (2n,) measured features (u1, v1, ...), pixels.
        valid: (n,) 1.0 for measured features, 0.0 for lost ones.
        reference_features: (2n,) s*(t), pixels.
        reference_rate: (2n,) ds*/dt, pixels per second.
        reference_depths: (n,) planned depths Z*(t), plan units (meters when scaled).
        V_WC_C: (6,) camera spatial velocity [omega; v] in the camera frame, rad/s and plan
            units/s.
    """

    def __init__(self, num_features: int, K_hat: np.ndarray, gains: ControllerGains = ControllerGains()):
        """Args: num_features: n; K_hat: (3, 3) estimated intrinsics (pixels); gains: gains."""
        super().__init__()
        if gains.interaction not in INTERACTION_CHOICES:
            raise ValueError(f"interaction must be one of {INTERACTION_CHOICES}")
        self._n = int(num_features)
        self._K_hat = np.asarray(K_hat, float)
        self._gains = gains
        n = self._n
        self._ports = {name: self.DeclareVectorInputPort(name, size) for name, size in (
            ("features", 2 * n), ("valid", n), ("reference_features", 2 * n),
            ("reference_rate", 2 * n), ("reference_depths", n))}
        self.DeclareVectorOutputPort("V_WC_C", 6, self._calc)

    def _calc(self, context: Context, output: BasicVector) -> None:
        get = {name: port.Eval(context) for name, port in self._ports.items()}
        twist = tracking_twist(get["features"].reshape(-1, 2), get["valid"] > 0.5,
                               get["reference_features"].reshape(-1, 2),
                               get["reference_rate"].reshape(-1, 2), get["reference_depths"],
                               self._K_hat, self._gains)
        output.SetFromVector(np.concatenate([twist[3:], twist[:3]]))
