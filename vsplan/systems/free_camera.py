"""Free-flying camera mode: a kinematic camera integrating its twist, and an analytic camera.

No arm and no rendering: FreeFlyingCamera integrates the commanded twist exactly on SE(3), and
PinholeFeatureSensor projects the true object points with the true K (paper eq. 3), optionally
with per-frame image noise. PinholeFeatureSensor has the same output ports as DotFeatureTracker,
so the same reference and controller systems close the loop for fast batch work.
"""

from __future__ import annotations

import numpy as np
from pydrake.common.eigen_geometry import AngleAxis, Quaternion
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.systems.framework import BasicVector, Context, DiscreteValues, LeafSystem

from vsplan.geometry import project, skew
from vsplan.systems.features import FRAME_RATE_HZ

#: Largest angle between a dot's surface normal and its line of sight at which the dot detector
#: measures it, degrees: the rendered detector (features.dark_blob_centroids) kept a die dot seen
#: at 71 deg and lost one at 74 deg for half a second (docs/simulation.md, Fig. 2 arm seeds 0-2;
#: a disc seen at angle b is an ellipse of axis ratio 1 / cos b, a few pixels wide there), so
#: the analytic sensor loses a dot beyond 70 deg, and the simulator gives the planner the same
#: limit (`viewing_angle.max_deg`, vsplan.sim.simulation.make_problem).
DOT_MAX_VIEW_ANGLE_DEG = 70.0


def se3_exp(V_C: np.ndarray, dt: float) -> RigidTransform:
    """X_C0C1, the motion of a frame moving with constant body twist V_C for dt seconds.

    Args:
        V_C: (6,) [omega; v], angular (rad/s) and linear (units/s) velocity, expressed in the
            moving frame.
        dt: duration, seconds.
    """
    w, v = np.asarray(V_C[:3], float) * dt, np.asarray(V_C[3:], float) * dt
    theta = float(np.linalg.norm(w))
    W = skew(w)
    if theta < 1e-4:  # Taylor series: (1 - cos)/theta^2 and (theta - sin)/theta^3 cancel badly
        A, B = 0.5 - theta ** 2 / 24.0, 1.0 / 6.0 - theta ** 2 / 120.0
    else:
        A = (1.0 - np.cos(theta)) / theta ** 2
        B = (theta - np.sin(theta)) / theta ** 3
    if theta > 1e-12:
        rotation = RotationMatrix(AngleAxis(theta, w / theta))
    else:  # I + [w]x is a rotation to 1e-24; an axis w / theta would be inexact (underflow)
        rotation = RotationMatrix.ProjectToRotationMatrix(np.eye(3) + W)
    return RigidTransform(rotation, (np.eye(3) + A * W + B * W @ W) @ v)


def pose_to_vector(X: RigidTransform) -> np.ndarray:
    """(7,) [w, x, y, z, px, py, pz]: the unit quaternion of X's rotation, then its translation."""
    q = X.rotation().ToQuaternion()
    return np.concatenate([[q.w(), q.x(), q.y(), q.z()], X.translation()])


def vector_to_pose(x: np.ndarray) -> RigidTransform:
    """The RigidTransform of a (7,) pose_to_vector vector (the quaternion is normalized)."""
    q = np.asarray(x[:4], float)
    return RigidTransform(Quaternion(q / np.linalg.norm(q)), np.asarray(x[4:7], float))


class FreeFlyingCamera(LeafSystem):
    """A camera without a robot: X_WC <- X_WC * exp(V_C dt) every `period_s` (exact on SE(3)).

    The pose is state and the outputs depend on it only (no direct feedthrough): the camera
    breaks the algebraic loop sensor -> controller -> camera.

    .. pydrake_system::

        name: FreeFlyingCamera
        input_ports:
        - V_WC_C
        output_ports:
        - X_WC
        - pose_vector

    Ports:
        V_WC_C: (6,) camera spatial velocity [omega; v] in the camera frame, rad/s and m/s (W is
            in meters: a plan in other units needs its linear part scaled, see sim.servo).
        X_WC: RigidTransform, the camera pose in W (state; no direct feedthrough).
        pose_vector: (7,) the same pose as pose_to_vector: quaternion [w, x, y, z] of R_WC, then
            p_WC in meters (for LogVectorOutput).
    """

    def __init__(self, X_WC0: RigidTransform, period_s: float = 1.0 / FRAME_RATE_HZ):
        """Args: X_WC0: initial camera pose in W; period_s: integration period, seconds."""
        super().__init__()
        self._dt = float(period_s)
        self.DeclareVectorInputPort("V_WC_C", 6)
        self._pose = self.DeclareDiscreteState(pose_to_vector(X_WC0))
        self.DeclarePeriodicDiscreteUpdateEvent(period_s, 0.0, self._update)
        self.DeclareAbstractOutputPort("X_WC", lambda: AbstractValue.Make(RigidTransform()),
                                       self._calc_pose, prerequisites_of_calc={self.xd_ticket()})
        self.DeclareStateOutputPort("pose_vector", self._pose)

    def set_pose(self, context: Context, X_WC: RigidTransform) -> None:
        """Resets the camera pose in `context`."""
        context.SetDiscreteState(self._pose, pose_to_vector(X_WC))

    def pose(self, context: Context) -> RigidTransform:
        """The camera pose X_WC held in `context`."""
        return vector_to_pose(context.get_discrete_state(self._pose).value())

    def _update(self, context: Context, discrete_state: DiscreteValues) -> None:
        V = self.get_input_port().Eval(context)
        X_next = self.pose(context).multiply(se3_exp(V, self._dt))
        discrete_state.set_value(self._pose, pose_to_vector(X_next))

    def _calc_pose(self, context: Context, output: AbstractValue) -> None:
        output.set_value(self.pose(context))


def visible(p_px: np.ndarray, depth: np.ndarray, image_size: tuple[int, int]) -> np.ndarray:
    """(n,) bool: in front of the camera and inside the image [0, w] x [0, h] (pixels)."""
    w, h = image_size
    return (depth > 0) & (p_px[:, 0] >= 0) & (p_px[:, 0] <= w) & (p_px[:, 1] >= 0) & (p_px[:, 1] <= h)


def occluded(camera_W: np.ndarray, points_W: np.ndarray, spheres_W: np.ndarray) -> np.ndarray:
    """(n,) bool: the sight line from the camera center to point i passes through a sphere.

    Args:
        camera_W: (3,) camera center, meters.
        points_W: (n, 3) object points, meters.
        spheres_W: (m, 4) sphere centers and radii, meters.

    Returns:
        True where the segment [camera, point] comes closer than the radius to a sphere's center
        (a camera inside a sphere sees nothing).
    """
    points_W = np.asarray(points_W, float).reshape(-1, 3)
    spheres_W = np.asarray(spheres_W, float).reshape(-1, 4)
    if not len(spheres_W):
        return np.zeros(len(points_W), bool)
    d = points_W - camera_W                                         # (n, 3)
    to_c = spheres_W[None, :, :3] - camera_W                        # (1, m, 3)
    s = np.clip(np.einsum("nk,nmk->nm", d, np.broadcast_to(to_c, (len(d),) + to_c.shape[1:]))
                / np.maximum(np.sum(d * d, axis=1), 1e-300)[:, None], 0.0, 1.0)
    closest = camera_W + s[..., None] * d[:, None, :]                # (n, m, 3)
    distance = np.linalg.norm(closest - spheres_W[None, :, :3], axis=2)
    return np.any(distance < spheres_W[None, :, 3], axis=1)


def too_oblique(camera_W: np.ndarray, points_W: np.ndarray, normals_W: np.ndarray,
            max_deg: float = DOT_MAX_VIEW_ANGLE_DEG) -> np.ndarray:
    """(n,) bool: point i is seen more than `max_deg` from its unit surface normal (or from
    behind); False for NaN normals (points without a surface)."""
    d = np.asarray(camera_W, float) - np.asarray(points_W, float).reshape(-1, 3)
    cosine = np.einsum("nk,nk->n", d, np.asarray(normals_W, float).reshape(-1, 3))
    with np.errstate(invalid="ignore"):
        return cosine < np.cos(np.radians(max_deg)) * np.linalg.norm(d, axis=1)


class PinholeFeatureSensor(LeafSystem):
    """Analytic camera: projects the true object points every `period_s` (paper eq. 3).

    Drop-in replacement for a renderer + DotFeatureTracker (same output ports). A point behind
    the camera, outside the image, hidden by a sphere obstacle (its sight line from the camera
    center passes through the sphere) or seen beyond DOT_MAX_VIEW_ANGLE_DEG from its surface
    normal (when normals are given) is reported lost (valid = 0) and holds its last position.
    Before the first frame (t = 0, or set_features) every feature is invalid (valid = 0,
    features 0, ever_lost 0), so that a controller wired to it commands nothing until it
    has measured. Outputs depend on the state only: the sensor breaks the algebraic loop.

    .. pydrake_system::

        name: PinholeFeatureSensor
        input_ports:
        - X_WC
        output_ports:
        - features
        - valid
        - num_lost
        - ever_lost

    Ports:
        X_WC: RigidTransform, camera pose in W.
        features: (2n,) projections (u1, v1, ...), pixels, plus optional uniform noise.
        valid: (n,) 1.0 for visible points.
        num_lost: (1,) number of points not visible in the latest frame.
        ever_lost: (n,) 1.0 for every point that has been invisible at least once (sticky).
    """

    def __init__(self, points_W: np.ndarray, K: np.ndarray, image_size: tuple[int, int],
                 period_s: float = 1.0 / FRAME_RATE_HZ, noise_px: float = 0.0, seed: int = 0,
                 spheres_W: np.ndarray | None = None, normals_W: np.ndarray | None = None):
        """Args:
            points_W: (n, 3) object points in W.
            K: (3, 3) true intrinsics, pixels.
            image_size: (width, height), pixels.
            period_s: frame period, seconds (first frame at t = 0).
            noise_px: half-width of uniform noise added to every coordinate of every frame.
            seed: seed of the noise.
            spheres_W: (m, 4) sphere obstacles (center in W and radius, meters) that hide the
                points behind them; None for none.
            normals_W: (n, 3) unit surface normals of the points in W (NaN rows: no surface),
                or None for none.
        """
        super().__init__()
        self._points = np.asarray(points_W, float)
        self._spheres = np.zeros((0, 4)) if spheres_W is None else np.asarray(spheres_W, float).reshape(-1, 4)
        self._normals = (np.full(self._points.shape, np.nan) if normals_W is None
                         else np.asarray(normals_W, float).reshape(-1, 3))
        self._K = np.asarray(K, float)
        self._size = tuple(image_size)
        self._noise = float(noise_px)
        self._seed = int(seed)
        n = len(self._points)
        self.DeclareAbstractInputPort("X_WC", AbstractValue.Make(RigidTransform()))
        self._features = self.DeclareDiscreteState(2 * n)
        self._valid = self.DeclareDiscreteState(np.zeros(n))  # nothing measured yet
        self._ever_lost = self.DeclareDiscreteState(n)
        self.DeclarePeriodicDiscreteUpdateEvent(period_s, 0.0, self._update)
        self.DeclareForcedDiscreteUpdateEvent(self._update)  # a frame on demand
        self.DeclareStateOutputPort("features", self._features)
        self.DeclareStateOutputPort("valid", self._valid)
        self.DeclareVectorOutputPort("num_lost", 1, self._calc_num_lost,
                                     prerequisites_of_calc={self.xd_ticket()})
        self.DeclareStateOutputPort("ever_lost", self._ever_lost)

    def set_features(self, context: Context, features_px: np.ndarray) -> None:
        """Sets the features held before the first frame, (n, 2) pixels; all valid."""
        context.SetDiscreteState(self._features, np.asarray(features_px, float).ravel())
        context.SetDiscreteState(self._valid, np.ones(len(self._points)))
        context.SetDiscreteState(self._ever_lost, np.zeros(len(self._points)))

    def measure(self, X_WC: RigidTransform, t: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
        """(n, 2) projections (pixels) and (n,) visibility from camera pose X_WC.

        A point is visible in front of the camera, inside the image, not hidden by a sphere and
        within DOT_MAX_VIEW_ANGLE_DEG of its normal.
        The noise of a frame is a function of (seed, t) only, so that runs repeat exactly.
        """
        p, depth = project(self._K, X_WC.rotation().matrix(), X_WC.translation(), self._points)
        if self._noise > 0:
            rng = np.random.default_rng([self._seed, int(round(t * 1e6))])
            p = p + rng.uniform(-self._noise, self._noise, p.shape)
        hidden = occluded(X_WC.translation(), self._points, self._spheres) | \
            too_oblique(X_WC.translation(), self._points, self._normals)
        return p, visible(p, depth, self._size) & ~hidden

    def _update(self, context: Context, discrete_state: DiscreteValues) -> None:
        p, seen = self.measure(self.get_input_port().Eval(context), context.get_time())
        held = context.get_discrete_state(self._features).value().reshape(-1, 2)
        p = np.where(seen[:, None], p, held)
        ever = np.maximum(context.get_discrete_state(self._ever_lost).value(), ~seen)
        discrete_state.set_value(self._features, p.ravel())
        discrete_state.set_value(self._valid, seen.astype(float))
        discrete_state.set_value(self._ever_lost, ever.astype(float))

    def _calc_num_lost(self, context: Context, output: BasicVector) -> None:
        valid = context.get_discrete_state(self._valid).value()
        output.SetFromVector([float(len(valid) - np.sum(valid > 0.5))])
