"""The scenario's typed structure: one dataclass per section of the scenario file, and the
structural pass that builds them from a mapping (unknown keys refused, scalars checked against
the type of their default by the one rule of vsplan.fileformat).

Values are checked further, and turned into arrays and poses, by vsplan.sim.scenario.resolve.
Each spec is a plain dataclass: a new key is one field with its default (and a line in
docs/simulation.md).
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from typing import Any

import numpy as np
from pydrake.math import RigidTransform, RotationMatrix

from vsplan.errors import VsplanError
from vsplan.examples import DOT_RADIUS_M, IMAGE_SIZE, K_PAPER
from vsplan.fileformat import (
    boolean,
    check_keys,
    excerpt,
    integer,
    join,
    mapping,
    number,
    numbers,
    sequence,
    string,
)
from vsplan.geometry import look_at
from vsplan.sim.arm import ArmConfig
from vsplan.sim.servo import LoopTiming
from vsplan.systems.controller import ControllerGains
from vsplan.systems.features import GATE_PX

FORMAT = 1
#: Distance below which a look-at's position and target (or its up and view directions) are
#: taken as coincident (parallel), meters.
DEGENERATE_M = 1e-9


@dataclass
class PoseSpec:
    """A camera pose in W by look-at: center `position`, optical axis through `target`.

    Attributes:
        position: (3,) camera center, meters.
        target: (3,) a point on the optical axis, meters.
        up: (3,) world direction shown "up" in the image before roll (not parallel to the axis).
        roll_deg: rotation about the optical axis, degrees (geometry.look_at's convention).
    """

    position: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.5])
    target: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.03])
    up: list[float] = field(default_factory=lambda: [0.0, 0.0, 1.0])
    roll_deg: float = 0.0

    def X_WC(self, where: str = "camera pose") -> RigidTransform:
        """The pose as a RigidTransform (camera axes x right, y down, z forward).

        Raises:
            VsplanError: naming `where` for wrong shapes or a degenerate look-at.
        """
        position, target, up = (checked_array(getattr(self, k), (3,), f"{where}.{k}")
                                for k in ("position", "target", "up"))
        view = target - position
        if np.linalg.norm(view) <= DEGENERATE_M:
            raise VsplanError(f"'{where}' is a degenerate pose: 'position' equals 'target' (no view direction)")
        if np.linalg.norm(np.cross(view / np.linalg.norm(view), up)) <= DEGENERATE_M * max(1.0, np.linalg.norm(up)):
            raise VsplanError(f"'{where}' is a degenerate pose: 'up' is zero or parallel to the view "
                              "direction (target - position)")
        R = look_at(position, target, up, np.deg2rad(self.roll_deg))
        return RigidTransform(RotationMatrix(R), position)


@dataclass
class TargetSpec:
    """The observed object.

    Attributes:
        dice: "paper" for the three dice of paper Fig. 1 (faces 2, 3, 4), or "" for none.
        points: (n, 3) explicit object points in W, meters, drawn as dark discs (arm mode).
        normal: (3,) normal of the explicit discs (toward the cameras).
        disc_radius: radius of the explicit discs, meters.
        scale_points: indices of two points whose distance is known (CAD), or [] for no scale.
        model: hand the planner the object's points as its model (`model_points`, meters):
            the target is a known object, so the pose of each view comes from PnP.
        viewing_angle: hand the planner the dots' surface normals (`viewing_angle`, limit
            DOT_MAX_VIEW_ANGLE_DEG): "auto" with the model, "on" always, "off" never.
    """

    dice: str = ""
    points: list[list[float]] = field(default_factory=list)
    normal: list[float] = field(default_factory=lambda: [0.0, 0.0, 1.0])
    disc_radius: float = DOT_RADIUS_M
    scale_points: list[int] = field(default_factory=lambda: [0, 1])
    model: bool = False
    viewing_angle: str = "auto"


@dataclass
class CamerasSpec:
    """The true initial and desired camera poses (teaching by showing)."""

    initial: PoseSpec | None = None
    desired: PoseSpec | None = None


@dataclass
class ObstacleSpec:
    """A sphere obstacle in W: center (meters) and radius (meters)."""

    center: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    radius: float = 0.05


@dataclass
class CameraSpec:
    """The camera and what the planner is told about it.

    Attributes:
        K: (3, 3) true intrinsics, pixels (default eq. 37).
        K_hat: (3, 3) intrinsics given to the planner and controller (default: K).
        image_size: (width, height), pixels.
        noise_px: half-width of the uniform noise added to the taught image points, pixels.
        measurement_noise_px: per-frame uniform noise of the free camera's features, pixels.
        frame_rate_hz: camera frames per second.
        seed: seed of all noise.
        render_window: arm mode: the tracker's camera renders only the window it searches
            (WindowedColorCamera: the same pixels, fewer of them; docs/simulation.md
            "Performance"); false: every frame whole.
        K_hat_uncertainty: what the planner is told of K_hat's error, the problem's
            `calibration_uncertainty` ({focal_rel, principal_px}; empty: none).
    """

    K: list[list[float]] = field(default_factory=lambda: K_PAPER.tolist())
    K_hat: list[list[float]] | None = None
    image_size: list[int] = field(default_factory=lambda: list(IMAGE_SIZE))
    noise_px: float = 0.0
    measurement_noise_px: float = 0.0
    frame_rate_hz: float = LoopTiming.frame_rate_hz
    seed: int = 0
    render_window: bool = True
    K_hat_uncertainty: dict = field(default_factory=dict)


@dataclass
class RobotSpec:
    """Arm or free-flying camera.

    Attributes:
        mode: "arm" (rendered images, arm under joint control) or "free" (analytic camera).
        base_position: (3,) arm base in W, meters.
        base_yaw_deg: arm base rotation about z, degrees.
        time_step: MultibodyPlant period, seconds.
        kp, kd: joint-level controller gains.
        q_seed: (6,) inverse-kinematics seed, radians, or [] for the default.
        diff_ik_period_s: period of the differential-IK commands, seconds.
        camera_link_points: arm runs with a known scale give the planner, as extra
            `planner.camera_points`, the vertices of a polytope enclosing the links rigid with the
            camera (housing, wrist 3: arm.camera_link_points), so that they are certified to keep
            `planner.obstacle_clearance` from every obstacle like the camera center.
    """

    mode: str = "free"
    base_position: list[float] = field(default_factory=lambda: list(ArmConfig().base_position))
    base_yaw_deg: float = ArmConfig.base_yaw_deg
    time_step: float = ArmConfig.time_step
    kp: float = ArmConfig.kp
    kd: float = ArmConfig.kd
    q_seed: list[float] = field(default_factory=list)
    diff_ik_period_s: float = LoopTiming.diff_ik_period_s
    camera_link_points: bool = True


@dataclass
class ControllerSpec:
    """The tracking controller.

    Attributes:
        reference: "plan" (track the certified plan), "straight_line" (baseline: track the
            delta = 1 trajectory between the estimated endpoints) or "goal" (classic IBVS).
        gain: lambda, 1/s.
        max_linear_speed: m/s (plan units/s).
        max_angular_speed: rad/s.
        interaction: "reference", "current" or "mean", or "" for the default of the reference
            ("current" for goal, else "reference").
        tracking_time_s: time T at which the timing law reaches a = 1, seconds.
        gate_px: feature association gate, pixels (arm mode).
    """

    reference: str = "plan"
    gain: float = ControllerGains.gain
    max_linear_speed: float = ControllerGains.max_linear_speed
    max_angular_speed: float = ControllerGains.max_angular_speed
    interaction: str = ""
    tracking_time_s: float = LoopTiming.tracking_time_s
    gate_px: float = GATE_PX


@dataclass
class SuccessSpec:
    """Tolerances of success: pose errors w.r.t. the true desired pose over the final window."""

    translation_m: float = 0.005
    rotation_deg: float = 0.5
    window_s: float = 1.0


@dataclass
class Scenario:
    """A closed-loop simulation scenario (format 1). See the module docstring."""

    format: int = FORMAT
    name: str = "scenario"
    description: str = ""
    scene: str = ""
    target: TargetSpec | None = None
    cameras: CamerasSpec = field(default_factory=CamerasSpec)
    obstacles: list[ObstacleSpec] | None = None
    workspace: list[dict] = field(default_factory=list)
    camera: CameraSpec = field(default_factory=CameraSpec)
    planner: dict = field(default_factory=dict)
    robot: RobotSpec = field(default_factory=RobotSpec)
    controller: ControllerSpec = field(default_factory=ControllerSpec)
    success: SuccessSpec = field(default_factory=SuccessSpec)
    duration_s: float = 12.0


_NESTED = {(Scenario, "target"): TargetSpec, (Scenario, "cameras"): CamerasSpec,
           (Scenario, "camera"): CameraSpec, (Scenario, "robot"): RobotSpec,
           (Scenario, "controller"): ControllerSpec, (Scenario, "success"): SuccessSpec,
           (CamerasSpec, "initial"): PoseSpec, (CamerasSpec, "desired"): PoseSpec}


#: List-valued keys whose items are mappings validated later (by the problem schema).
_MAPPING_LISTS = {"workspace"}


def typed_spec(cls, data: Any, where: str):
    """Builds dataclass `cls` from a mapping, refusing unknown keys and wrong scalar types."""
    if not isinstance(data, dict):
        raise VsplanError(f"'{where}' must be a mapping of keys (got {excerpt(data)})")
    check_keys(data, where, {f.name for f in fields(cls)})
    defaults = cls()
    kwargs = {}
    for key, value in data.items():
        path = join(where, key)
        if (cls, key) in _NESTED and value is not None:
            kwargs[key] = typed_spec(_NESTED[cls, key], value, path)
        elif key == "obstacles" and value is not None:
            kwargs[key] = [typed_spec(ObstacleSpec, v, f"{path}[{i}]") for i, v in enumerate(sequence(value, path))]
        elif key in _MAPPING_LISTS:
            kwargs[key] = [mapping(v, f"{path}[{i}]") for i, v in enumerate(sequence(value, path))]
        else:
            kwargs[key] = _scalar(getattr(defaults, key), value, path)
    return cls(**kwargs)


def _scalar(default: Any, value: Any, path: str) -> Any:
    """Checks `value` against the type of the field's default (the one rule of fileformat)."""
    if isinstance(default, bool):
        return boolean(value, path)
    if isinstance(default, str):
        return string(value, path)
    if isinstance(default, int):
        return integer(value, path)
    if isinstance(default, float):
        return number(value, path)
    if isinstance(default, dict):
        return mapping(value, path)
    for i, item in enumerate(sequence(value, path)):  # lists of numbers, or of lists of numbers
        numbers(item, f"{path}[{i}]", (None,) if isinstance(item, list) else ())
    return value


def checked_array(value: Any, shape: tuple, path: str) -> np.ndarray:
    """`value` as a finite float array of `shape` (-1 first: any number of rows), naming `path`."""
    try:
        array = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise VsplanError(f"'{path}' must be numbers of shape {shape}") from None
    if array.shape != shape and not (shape[0] == -1 and array.ndim == 2 and array.shape[1] == shape[1]):
        raise VsplanError(f"'{path}' must have shape {shape} (got {array.shape})")
    if not np.all(np.isfinite(array)):
        raise VsplanError(f"'{path}' must be finite")
    return array
