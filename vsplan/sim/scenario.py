"""Scenario files (format 1): what a closed-loop simulation runs, validated with one-line errors.

A scenario names the target (the paper's dice or explicit points), the true initial and desired
camera poses, obstacles, the true and estimated intrinsics, image noise, planner options, the
robot (arm or free camera), the controller and the duration. All poses and points are in the world
frame W (table top z = 0, z up, meters). The schema is documented in docs/simulation.md; every key
except `format` has a default, and `scene: fig1` (or `fig3`) starts from the known-answer scenes of
vsplan.examples, whose values the other keys override.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np
from pydrake.math import RigidTransform, RotationMatrix

from vsplan.errors import VsplanError
from vsplan.fileformat import (
    boolean, check_format, check_keys, excerpt, integer, join, mapping, number, numbers,
    read_mapping, sequence, shipped_files, string,
)
from vsplan.examples import DOT_RADIUS_M, IMAGE_SIZE, K_PAPER, Die, Sphere, fig1_scene, fig3_scene, paper_dice
from vsplan.geometry import look_at
from vsplan.problem import planner_options
from vsplan.sim.arm import ArmConfig
from vsplan.sim.servo import LoopTiming
from vsplan.sim.station import Disc, StationConfig
from vsplan.systems.controller import ControllerGains
from vsplan.systems.features import GATE_PX

FORMAT = 1
SCENES = {"fig1": fig1_scene, "fig3": fig3_scene}
REFERENCES = ("plan", "straight_line", "goal")
MODES = ("arm", "free")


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
        position, target, up = (_matrix(getattr(self, k), (3,), f"{where}.{k}")
                                for k in ("position", "target", "up"))
        try:
            R = look_at(position, target, up, np.deg2rad(self.roll_deg))
        except ValueError as error:
            raise VsplanError(f"'{where}': {error}") from None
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
    """

    dice: str = ""
    points: list[list[float]] = field(default_factory=list)
    normal: list[float] = field(default_factory=lambda: [0.0, 0.0, 1.0])
    disc_radius: float = DOT_RADIUS_M
    scale_points: list[int] = field(default_factory=lambda: [0, 1])
    model: bool = False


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
    """

    K: list[list[float]] = field(default_factory=lambda: K_PAPER.tolist())
    K_hat: list[list[float]] | None = None
    image_size: list[int] = field(default_factory=lambda: list(IMAGE_SIZE))
    noise_px: float = 0.0
    measurement_noise_px: float = 0.0
    frame_rate_hz: float = LoopTiming.frame_rate_hz
    seed: int = 0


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
    """Tolerances of success: final pose errors w.r.t. the true desired pose."""

    translation_m: float = 0.005
    rotation_deg: float = 0.5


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


def _typed(cls, data: Any, where: str):
    """Builds dataclass `cls` from a mapping, refusing unknown keys and wrong scalar types."""
    if not isinstance(data, dict):
        raise VsplanError(f"'{where}' must be a mapping of keys (got {excerpt(data)})")
    check_keys(data, where, {f.name for f in fields(cls)})
    defaults = cls()
    kwargs = {}
    for key, value in data.items():
        path = join(where, key)
        if (cls, key) in _NESTED and value is not None:
            kwargs[key] = _typed(_NESTED[cls, key], value, path)
        elif key == "obstacles" and value is not None:
            kwargs[key] = [_typed(ObstacleSpec, v, f"{path}[{i}]") for i, v in enumerate(sequence(value, path))]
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


def scenario_from_dict(data: Any, name: str = "scenario") -> Scenario:
    """Validates a scenario dictionary (as read from YAML).

    Raises:
        VsplanError: with a one-line message naming the offending key.
    """
    if not isinstance(data, dict):
        raise VsplanError("a scenario must be a mapping of keys (format, target, cameras, ...)")
    check_format(data, FORMAT, "scenario")
    scenario = _typed(Scenario, {"name": name, **data}, "")
    planner_options(scenario.planner)  # planner keys checked now, not after teaching
    resolve(scenario)  # checks shapes and values now, before anything is simulated
    return scenario


def load_scenario(path: str | Path) -> Scenario:
    """Reads and validates a scenario YAML file; a bare name loads a shipped scenario.

    Raises:
        VsplanError: one line naming the file and the offending key.
    """
    path = Path(path)
    shipped = shipped_scenarios()
    if not path.exists() and path.suffix == "":
        if path.name not in shipped:
            raise VsplanError(f"no scenario file or shipped scenario named '{path}' "
                              f"(shipped: {', '.join(shipped)})")
        path = Path(shipped[path.name])
    data = read_mapping(path, "scenario")
    try:
        return scenario_from_dict(data, name=path.stem)
    except VsplanError as error:
        raise VsplanError(f"{path}: {error}") from None


def shipped_scenarios() -> dict[str, str]:
    """Name -> path of the scenario files shipped in vsplan/data/scenarios."""
    return shipped_files("data/scenarios")


@dataclass
class ResolvedScenario:
    """A scenario turned into arrays and poses (all in W unless said otherwise).

    Attributes:
        spec: the validated Scenario.
        points_W: (n, 3) true object points, meters.
        dice: dice to draw (arm mode).
        discs_W: (n_discs, 3) explicit points drawn as discs, with `disc_normal` and radius.
        X_WC_initial, X_WC_desired: true camera poses.
        obstacles_W: sphere obstacles.
        K, K_hat: (3, 3) true and estimated intrinsics.
        image_size: (width, height).
        scale_points: (i, j) or None.
        planner: planner options for the problem file.
    """

    spec: Scenario
    points_W: np.ndarray
    dice: list[Die]
    discs_W: np.ndarray
    X_WC_initial: RigidTransform
    X_WC_desired: RigidTransform
    obstacles_W: list[Sphere]
    K: np.ndarray
    K_hat: np.ndarray
    image_size: tuple[int, int]
    scale_points: tuple[int, int] | None
    planner: dict


def _matrix(value: Any, shape: tuple, path: str) -> np.ndarray:
    try:
        array = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise VsplanError(f"'{path}' must be numbers of shape {shape}") from None
    if array.shape != shape and not (shape[0] == -1 and array.ndim == 2 and array.shape[1] == shape[1]):
        raise VsplanError(f"'{path}' must have shape {shape} (got {array.shape})")
    if not np.all(np.isfinite(array)):
        raise VsplanError(f"'{path}' must be finite")
    return array


def _intrinsics(value: Any, path: str) -> np.ndarray:
    K = _matrix(value, (3, 3), path)
    if K[0, 0] <= 0 or K[1, 1] <= 0 or np.any(K[2] != [0.0, 0.0, 1.0]) or K[1, 0] != 0:
        raise VsplanError(f"'{path}' must be upper triangular with positive focal lengths and last row 0 0 1")
    return K


def resolve(scenario: Scenario) -> ResolvedScenario:
    """Turns a validated scenario into arrays and poses, applying `scene` defaults.

    Raises:
        VsplanError: for wrong shapes or values (one line, naming the key).
    """
    s = scenario
    if s.scene and s.scene not in SCENES:
        raise VsplanError(f"unknown scene '{s.scene}' in 'scene' (expected one of {', '.join(SCENES)})")
    base = SCENES[s.scene]() if s.scene else None
    dice, discs, points = _target(s, base)
    X_ini = (s.cameras.initial.X_WC("cameras.initial") if s.cameras.initial
             else (base.X_WC_initial if base else None))
    X_des = (s.cameras.desired.X_WC("cameras.desired") if s.cameras.desired
             else (base.X_WC_desired if base else None))
    if X_ini is None or X_des is None:
        raise VsplanError("'cameras.initial' and 'cameras.desired' are required without 'scene'")
    if s.obstacles is None:
        obstacles = list(base.obstacles_W) if base else []
    else:
        obstacles = [_obstacle(o, i) for i, o in enumerate(s.obstacles)]
    K = _intrinsics(s.camera.K, "camera.K")
    K_hat = _intrinsics(s.camera.K_hat, "camera.K_hat") if s.camera.K_hat is not None else K.copy()
    size = _matrix(s.camera.image_size, (2,), "camera.image_size")
    if np.any(size < 16) or np.any(size != np.round(size)):
        raise VsplanError("'camera.image_size' must be two integers (width, height) of at least 16")
    _check_values(s)
    scale = _scale(s.target.scale_points if s.target else [0, 1], len(points))
    planner = {**(base.planner if base else {}), **s.planner}
    return ResolvedScenario(s, points, dice, discs, X_ini, X_des, obstacles, K, K_hat,
                            (int(size[0]), int(size[1])), scale, planner)


def _target(s: Scenario, base) -> tuple[list[Die], np.ndarray, np.ndarray]:
    if s.target is None:
        if base is None:
            raise VsplanError("'target' is required without 'scene'")
        return paper_dice(), np.zeros((0, 3)), np.array(base.points_W, float)
    t = s.target
    if t.dice not in ("", "paper"):
        raise VsplanError(f"unknown dice set '{t.dice}' in 'target.dice' (expected 'paper')")
    dice = paper_dice() if t.dice == "paper" else []
    discs = _matrix(t.points, (-1, 3), "target.points") if t.points else np.zeros((0, 3))
    _matrix(t.normal, (3,), "target.normal")
    if t.disc_radius <= 0:
        raise VsplanError("'target.disc_radius' must be positive")
    points = np.vstack([d.dot_centers_W() for d in dice] + [discs])
    if len(points) < 4:
        raise VsplanError(f"the target needs at least 4 points (got {len(points)})")
    return dice, discs, points


def _obstacle(o: ObstacleSpec, i: int) -> Sphere:
    center = _matrix(o.center, (3,), f"obstacles[{i}].center")
    if o.radius <= 0:
        raise VsplanError(f"'obstacles[{i}].radius' must be positive")
    return Sphere(tuple(center), float(o.radius))


def _scale(indices: list[int], n: int) -> tuple[int, int] | None:
    if not indices:
        return None
    in_range = all(isinstance(i, int) and not isinstance(i, bool) and 0 <= i < n for i in indices)
    if len(indices) != 2 or not in_range or indices[0] == indices[1]:
        raise VsplanError(f"'target.scale_points' must be two distinct point indices in [0, {n})")
    return int(indices[0]), int(indices[1])


def _check_values(s: Scenario) -> None:
    checks = [
        (s.robot.mode in MODES, f"unknown mode '{s.robot.mode}' in 'robot.mode' (expected arm or free)"),
        (s.controller.reference in REFERENCES, f"unknown reference '{s.controller.reference}' in "
                                               f"'controller.reference' (expected {', '.join(REFERENCES)})"),
        (s.controller.interaction in ("", "reference", "current", "mean"),
         f"unknown interaction '{s.controller.interaction}' in 'controller.interaction'"),
        (s.duration_s > 0, "'duration_s' must be positive"),
        (s.camera.frame_rate_hz > 0, "'camera.frame_rate_hz' must be positive"),
        (s.camera.noise_px >= 0, "'camera.noise_px' must be non-negative"),
        (s.camera.measurement_noise_px >= 0, "'camera.measurement_noise_px' must be non-negative"),
        (s.controller.gain > 0, "'controller.gain' must be positive"),
        (s.controller.max_linear_speed > 0, "'controller.max_linear_speed' must be positive"),
        (s.controller.max_angular_speed > 0, "'controller.max_angular_speed' must be positive"),
        (s.controller.tracking_time_s >= 0, "'controller.tracking_time_s' must be non-negative"),
        (s.robot.time_step > 0, "'robot.time_step' must be positive"),
        (s.robot.diff_ik_period_s > 0, "'robot.diff_ik_period_s' must be positive"),
        (len(s.robot.q_seed) in (0, 6), "'robot.q_seed' must be 6 joint angles or empty"),
    ]
    _matrix(s.robot.base_position, (3,), "robot.base_position")
    for ok, message in checks:
        if not ok:
            raise VsplanError(message)


def make_station_config(r: ResolvedScenario) -> StationConfig:
    """The StationConfig (arm, dice, discs, obstacles, true K) of a resolved scenario."""
    robot = r.spec.robot
    arm = ArmConfig(list(robot.base_position), robot.base_yaw_deg, robot.time_step, robot.kp,
                    robot.kd, list(robot.q_seed) or None)
    target = r.spec.target
    normal = tuple(target.normal) if target else (0.0, 0.0, 1.0)
    radius = target.disc_radius if target else DOT_RADIUS_M
    discs = [Disc(tuple(c), normal, radius) for c in r.discs_W]
    return StationConfig(K=r.K, image_size=r.image_size, arm=arm, dice=r.dice, discs=discs,
                         obstacles_W=r.obstacles_W)
