"""The shipped 6-DOF arm (UR5 kinematics) with its eye-in-hand camera: loading and inverse kinematics.

Frames: W is the world (table top z = 0, z up, meters); the arm's base_link is welded at X_WBase;
the camera optical frame C is the URDF link ``camera_link`` (x right, y down, z forward), rigidly
mounted 0.05 m in front of the flange ``tool0``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from importlib import resources

import numpy as np
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix
from pydrake.multibody.inverse_kinematics import InverseKinematics
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import ModelInstanceIndex
from pydrake.solvers import Solve
from scipy.spatial import ConvexHull

from vsplan.errors import VsplanError

#: Name of the camera optical frame in the shipped URDF.
CAMERA_FRAME = "camera_link"
#: Name of the arm's base link in the shipped URDF.
BASE_FRAME = "base_link"
#: Capsules enclosing the URDF's link geometry, for clearance checks: (link, end A, end B, radius),
#: ends in the link frame, meters.
LINK_CAPSULES = (
    ("shoulder_link", (0.0, 0.0, -0.06), (0.0, 0.0, 0.06), 0.06),
    ("upper_arm_link", (0.0, -0.06, 0.0), (0.0, 0.06, 0.0), 0.06),
    ("upper_arm_link", (0.0, 0.0, 0.0), (0.0, 0.0, 0.425), 0.05),
    ("forearm_link", (0.0, -0.05, 0.0), (0.0, 0.05, 0.0), 0.05),
    ("forearm_link", (0.0, 0.0, 0.0), (0.0, 0.0, 0.39225), 0.04),
    ("wrist_1_link", (0.0, 0.0, 0.0), (0.0, 0.1, 0.0), 0.04),
    ("wrist_2_link", (0.0, 0.0, 0.0), (0.0, 0.0, 0.1), 0.04),
    ("wrist_3_link", (0.0, 0.04, 0.0), (0.0, 0.08, 0.0), 0.035),
    ("camera_link", (0.0, 0.0, -0.05), (0.0, 0.0, -0.004), 0.04),
)
#: A comfortable elbow-up configuration (radians) used to seed inverse kinematics.
Q_NOMINAL = np.array([0.0, -1.9, 1.9, -1.6, -1.5708, 0.0])


def arm_urdf_path() -> str:
    """Filesystem path of the shipped URDF (package data vsplan/models/ur5_camera.urdf)."""
    return str(resources.files("vsplan.models").joinpath("ur5_camera.urdf"))


@dataclass
class ArmConfig:
    """Placement and joint-level control of the arm.

    Attributes:
        base_position: (3,) position of base_link in W, meters.
        base_yaw_deg: rotation of base_link about W's z axis, degrees.
        time_step: period of the discrete MultibodyPlant, seconds.
        kp: proportional gain of the joint-level inverse-dynamics controller, 1/s^2.
        kd: derivative gain, 1/s.
        q_seed: (6,) seed of the inverse kinematics, radians (default Q_NOMINAL).
    """

    base_position: list[float] = field(default_factory=lambda: [-0.75, -0.1, 0.0])
    base_yaw_deg: float = 0.0
    time_step: float = 0.002
    kp: float = 400.0
    kd: float = 40.0
    q_seed: list[float] | None = None

    def X_WBase(self) -> RigidTransform:
        """Pose of the arm's base in W."""
        return RigidTransform(RollPitchYaw(0.0, 0.0, np.deg2rad(self.base_yaw_deg)),
                              np.asarray(self.base_position, float))


def add_arm(plant: MultibodyPlant, X_WBase: RigidTransform) -> ModelInstanceIndex:
    """Adds the shipped arm to `plant`, welded to the world at X_WBase.

    Args:
        plant: a MultibodyPlant that is not finalized yet.
        X_WBase: pose of base_link in W.

    Returns:
        The arm's model instance.
    """
    (instance,) = Parser(plant).AddModels(arm_urdf_path())
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName(BASE_FRAME, instance), X_WBase)
    return instance


def make_arm_plant(X_WBase: RigidTransform) -> MultibodyPlant:
    """A finalized continuous MultibodyPlant holding only the arm: the controller's model.

    Used by the joint-level controller, by differential and by full inverse kinematics.
    """
    plant = MultibodyPlant(0.0)
    add_arm(plant, X_WBase)
    plant.Finalize()
    return plant


def solve_camera_ik(plant: MultibodyPlant, X_WC: RigidTransform,
                    q_seed: np.ndarray | None = None, tol_m: float = 1e-4,
                    tol_rad: float = 1e-4, what: str = "pose") -> np.ndarray:
    """Joint positions that put the camera frame C at X_WC, within the joint limits.

    Args:
        plant: the arm plant of make_arm_plant.
        X_WC: desired camera pose in W.
        q_seed: initial guess, radians (default Q_NOMINAL).
        tol_m, tol_rad: accepted position and orientation errors, meters and radians.
        what: name of the pose for the error message ("initial pose", ...).

    Returns:
        (6,) joint positions, radians.

    Raises:
        VsplanError: when no configuration within the tolerances and joint limits is found.
    """
    frame_C = plant.GetFrameByName(CAMERA_FRAME)
    seeds = [np.asarray(q_seed if q_seed is not None else Q_NOMINAL, float)]
    seeds += [seeds[0] + d for d in (np.array([0.5, 0, 0, 0, 0, 0]), np.array([-0.5, 0, 0, 0, 0, 0]),
                                      np.array([0, 0.3, -0.3, 0, 0, 0]))]
    for seed in seeds:
        ik = InverseKinematics(plant)
        ik.AddPositionConstraint(frame_C, np.zeros(3), plant.world_frame(),
                                 X_WC.translation() - tol_m / 2, X_WC.translation() + tol_m / 2)
        ik.AddOrientationConstraint(frame_C, RotationMatrix(), plant.world_frame(),
                                    X_WC.rotation(), tol_rad / 2)
        prog = ik.get_mutable_prog()
        prog.AddQuadraticErrorCost(np.eye(6), seed, ik.q())
        prog.SetInitialGuess(ik.q(), seed)
        result = Solve(prog)
        if result.is_success():
            q = result.GetSolution(ik.q())
            dp, dR = _pose_error(plant, q, X_WC)
            if dp <= tol_m and dR <= tol_rad:
                return q
    raise VsplanError(f"the arm cannot reach the {what}: no joint configuration puts the camera at "
                      f"{np.round(X_WC.translation(), 3).tolist()} m (W) within the joint limits")


def camera_pose_W(plant: MultibodyPlant, q: np.ndarray) -> RigidTransform:
    """X_WC, the camera pose in W at joint positions q (forward kinematics)."""
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, q)
    return plant.GetFrameByName(CAMERA_FRAME).CalcPoseInWorld(context)


def _pose_error(plant: MultibodyPlant, q: np.ndarray, X_WC: RigidTransform) -> tuple[float, float]:
    X = camera_pose_W(plant, q)
    dp = float(np.linalg.norm(X.translation() - X_WC.translation()))
    dR = X.rotation().inverse().multiply(X_WC.rotation()).ToAngleAxis().angle()
    lo, hi = plant.GetPositionLowerLimits(), plant.GetPositionUpperLimits()
    if np.any(q < lo - 1e-9) or np.any(q > hi + 1e-9):
        return (np.inf, np.inf)
    return (dp, float(dR))


def camera_rigid_capsules(plant: MultibodyPlant | None = None
                           ) -> list[tuple[str, np.ndarray, np.ndarray, float]]:
    """The LINK_CAPSULES of the links welded to the camera, with their ends in the camera frame C.

    These links (camera housing, wrist 3 and the flange) move rigidly with C, so every point of
    them follows t(a) + R(a) o like the camera center (docs/method.md, camera points). The
    links behind the last joint (wrist 2 and the rest) are not included.

    Args:
        plant: the arm plant of make_arm_plant (default: one at the identity base pose).

    Returns:
        (link name, end A in C, end B in C, radius) per capsule, meters.
    """
    plant = plant if plant is not None else make_arm_plant(RigidTransform())
    context = plant.CreateDefaultContext()
    frame_C = plant.GetFrameByName(CAMERA_FRAME)
    welded = {body.name() for body in plant.GetBodiesWeldedTo(frame_C.body())}
    out = []
    for link, a, b, r in LINK_CAPSULES:
        if link in welded:
            X_CL = plant.GetFrameByName(link).CalcPose(context, frame_C)
            out.append((link, X_CL.multiply(np.array(a, float)), X_CL.multiply(np.array(b, float)), r))
    return out


def ball_polytope(radius: float, directions: int = 20) -> np.ndarray:
    """Vertices of a convex polytope that contains the ball of `radius` about the origin.

    `directions` points of a Fibonacci lattice on the unit sphere, scaled so that the smallest
    distance from the origin to a face of their convex hull is `radius` (20 points: 1.22 times
    the radius at the vertices).
    """
    k = np.arange(directions) + 0.5
    z = 1.0 - 2.0 * k / directions
    phi = np.pi * (1.0 + np.sqrt(5.0)) * k
    unit = np.c_[np.sqrt(1.0 - z * z) * np.cos(phi), np.sqrt(1.0 - z * z) * np.sin(phi), z]
    inradius = float(np.min(-ConvexHull(unit).equations[:, 3]))
    return unit * (radius / inradius)


def camera_link_points(plant: MultibodyPlant | None = None, directions: int = 20) -> np.ndarray:
    """Points in the camera frame C whose convex hull contains every capsule rigid with the camera.

    For the planner's `camera_points` (docs/formats.md). A capsule (segment AB, radius r) lies
    in the convex hull of A + V and B + V, V the vertices of ball_polytope(r); only the vertices
    of the hull of all capsules are kept. Vertices suffice: on each sub-interval the planner
    certifies one half-space per obstacle that the camera center and every camera point satisfy
    (docs/method.md), and a half-space that holds at the vertices holds on their hull, so the
    certificate covers the whole capsules, not only the points.

    Args:
        plant: the arm plant of make_arm_plant (default: one at the identity base pose).
        directions: vertices of each ball's polytope (more: tighter, more constraints).

    Returns:
        (m, 3) points in C, meters (40 points for the shipped arm with the default).
    """
    capsules = camera_rigid_capsules(plant)
    if not capsules:
        return np.zeros((0, 3))
    points = np.vstack([end + ball_polytope(r, directions)
                        for _, a, b, r in capsules for end in (a, b)])
    return points[np.sort(ConvexHull(points).vertices)]
