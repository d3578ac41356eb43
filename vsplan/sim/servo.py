"""Closed servo loops: reference -> controller -> (arm | free camera) -> camera -> features.

Helpers in the style of Drake's ``Add...(builder, ...)`` functions add the pieces of a loop to a
DiagramBuilder and return the systems whose ports are left to connect:

* AddPlannedServoLoop: PlannedReference + ImageTrackingController from a feature source's
  `features` and `valid` ports to a camera-twist output port.
* AddFreeFlyingCamera: FreeFlyingCamera + PinholeFeatureSensor (analytic projection).
* AddArmVelocityCommand: CameraVelocityToJointCommand (differential IK) driving a station's arm.
* AddServoLoggers: LogVectorOutput sinks of the features, validity, twist and camera pose.

MakeFreeCameraServoLoop and MakeArmServoLoop build the two loops of `vsplan simulate` from these;
run_servo_loop simulates either and returns the logs as arrays.

Units. The controller's twist is in *plan units*/s (its interaction matrix uses the plan's depths):
meters/s for a plan with a CAD scale (units "m"), ||t_ini||/s for a normalized plan.
FreeFlyingCamera in a world in meters and CameraVelocityToJointCommand take m/s:
AddPlannedServoLoop's `meters_per_plan_unit` converts (1 for metric plans).

Algebraic loop. ImageTrackingController has direct feedthrough (its twist is computed from its
inputs); every loop closes through a block whose outputs depend on its state only:
PinholeFeatureSensor and DotFeatureTracker (features), FreeFlyingCamera (pose) and
CameraVelocityToJointCommand (joint command). PlannedReference depends on time only.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
from pydrake.math import RigidTransform
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import Context, Diagram, DiagramBuilder, OutputPort
from pydrake.systems.primitives import LogVectorOutput, MatrixGain, VectorLogSink

from vsplan.sim.arm import CAMERA_FRAME, camera_pose_W, make_arm_plant
from vsplan.sim.station import MakeServoingStation, StationConfig
from vsplan.systems.camera_to_joints import DIFF_IK_PERIOD_S, CameraVelocityToJointCommand
from vsplan.systems.controller import ControllerGains, ImageTrackingController
from vsplan.systems.features import FRAME_RATE_HZ, GATE_PX, DotFeatureTracker
from vsplan.systems.free_camera import FreeFlyingCamera, PinholeFeatureSensor, vector_to_pose
from vsplan.systems.reference import ImageTrajectory, PlannedReference


@dataclass
class LoopTiming:
    """Rates of the loop (the defaults of scenario files too).

    Attributes:
        frame_rate_hz: camera frames per second (feature measurement and logging).
        tracking_time_s: T of the timing law a(t): the reference reaches the goal at T.
        diff_ik_period_s: period of the differential-IK joint commands (arm only), seconds.
    """

    frame_rate_hz: float = FRAME_RATE_HZ
    tracking_time_s: float = 8.0
    diff_ik_period_s: float = DIFF_IK_PERIOD_S


@dataclass
class PlannedServo:
    """What AddPlannedServoLoop added: the systems and the twist to connect to a robot.

    Attributes:
        reference: the PlannedReference.
        controller: the ImageTrackingController.
        V_WC_C: output port of the commanded camera twist [omega; v] in C, rad/s and m/s
            (plan units/s times meters_per_plan_unit).
    """

    reference: PlannedReference
    controller: ImageTrackingController
    V_WC_C: OutputPort


def AddPlannedServoLoop(builder: DiagramBuilder, trajectory: ImageTrajectory,
                        features_port: OutputPort, valid_port: OutputPort, K_hat: np.ndarray,
                        gains: ControllerGains = ControllerGains(),
                        tracking_time_s: float = LoopTiming.tracking_time_s,
                        control_period_s: float | None = None,
                        meters_per_plan_unit: float = 1.0) -> PlannedServo:
    """Adds the reference and the tracking controller, fed by a feature source.

    .. code-block:: text

        PlannedReference --reference_features, reference_rate, reference_depths--+
        features_port, valid_port ------------------------------------------------+-->
            ImageTrackingController --V_WC_C--> [MatrixGain diag(1, 1, 1, s, s, s)] --> V_WC_C

    The controller has direct feedthrough: close the loop through a feature source or robot
    whose outputs depend on its state only (all of vsplan's do).

    Args:
        builder: the DiagramBuilder; systems are named "reference", "controller" (and
            "plan_to_meters" when meters_per_plan_unit != 1).
        trajectory: a Plan or another ImageTrajectory (plan units).
        features_port: (2n,) measured features, pixels (DotFeatureTracker, PinholeFeatureSensor).
        valid_port: (n,) validity flags of the same source.
        K_hat: (3, 3) intrinsics used by the controller, pixels.
        gains: controller gains (speeds in plan units/s).
        tracking_time_s: T of the timing law, seconds.
        control_period_s: period at which the controller is evaluated (the reference is tabulated
            there exactly), seconds, or None.
        meters_per_plan_unit: s, meters per plan unit: 1 for a metric plan (units "m"); for a
            normalized plan the true ||t_ini|| in meters, else the robot moves in the wrong unit.

    Returns:
        The added systems and the twist port (m/s) to connect to FreeFlyingCamera or
        CameraVelocityToJointCommand.
    """
    n = len(np.asarray(trajectory.depths(0.0)))
    reference = builder.AddNamedSystem("reference", PlannedReference(
        trajectory, tracking_time_s, sample_period_s=control_period_s))
    controller = builder.AddNamedSystem("controller", ImageTrackingController(n, K_hat, gains))
    builder.Connect(features_port, controller.GetInputPort("features"))
    builder.Connect(valid_port, controller.GetInputPort("valid"))
    for name in ("reference_features", "reference_rate", "reference_depths"):
        builder.Connect(reference.GetOutputPort(name), controller.GetInputPort(name))
    twist = controller.GetOutputPort("V_WC_C")
    if meters_per_plan_unit != 1.0:
        scale = np.diag([1.0, 1.0, 1.0] + [float(meters_per_plan_unit)] * 3)
        gain = builder.AddNamedSystem("plan_to_meters", MatrixGain(scale))
        builder.Connect(twist, gain.get_input_port())
        twist = gain.get_output_port()
    return PlannedServo(reference, controller, twist)


def AddFreeFlyingCamera(builder: DiagramBuilder, points_W: np.ndarray, K: np.ndarray,
                        image_size: tuple[int, int], X_WC0: RigidTransform,
                        frame_period_s: float = 1.0 / FRAME_RATE_HZ, noise_px: float = 0.0,
                        seed: int = 0, spheres_W: np.ndarray | None = None,
                        normals_W: np.ndarray | None = None
                        ) -> tuple[FreeFlyingCamera, PinholeFeatureSensor]:
    """Adds a FreeFlyingCamera ("free_camera") and its PinholeFeatureSensor ("features").

    The camera's X_WC is connected to the sensor. Left to connect: the camera's `V_WC_C` input
    (m/s, rad/s) and the sensor's `features` and `valid` outputs.

    Args:
        builder: the DiagramBuilder.
        points_W: (n, 3) true object points in W, meters.
        K: (3, 3) true intrinsics, pixels.
        image_size: (width, height), pixels.
        X_WC0: initial camera pose in W.
        frame_period_s: frame and integration period, seconds.
        noise_px: per-frame uniform image noise half-width, pixels.
        seed: noise seed.
        spheres_W: (m, 4) sphere obstacles (center in W, radius; meters) hiding points.
        normals_W: (n, 3) surface normals of the points in W (seen too obliquely: lost), or None.
    """
    camera = builder.AddNamedSystem("free_camera", FreeFlyingCamera(X_WC0, frame_period_s))
    sensor = builder.AddNamedSystem("features", PinholeFeatureSensor(
        points_W, K, image_size, frame_period_s, noise_px, seed, spheres_W, normals_W))
    builder.Connect(camera.GetOutputPort("X_WC"), sensor.GetInputPort("X_WC"))
    return camera, sensor


def AddArmVelocityCommand(builder: DiagramBuilder, station: Diagram, config: StationConfig,
                          q0: np.ndarray, period_s: float = DIFF_IK_PERIOD_S
                          ) -> CameraVelocityToJointCommand:
    """Adds differential IK ("joint_command") driving a ServoingStation's `arm.desired_state`.

    Left to connect: its `V_WC_C` input, m/s and rad/s.

    Args:
        builder: the DiagramBuilder holding `station`.
        station: a MakeServoingStation diagram added to builder.
        config: the station's configuration (arm placement).
        q0: (6,) initial joint positions, radians.
        period_s: command period, seconds.
    """
    command = builder.AddNamedSystem("joint_command", CameraVelocityToJointCommand(
        make_arm_plant(config.arm.X_WBase()), CAMERA_FRAME, q0, period_s))
    builder.Connect(command.GetOutputPort("desired_state"), station.GetInputPort("arm.desired_state"))
    return command


def AddServoLoggers(builder: DiagramBuilder, features_port: OutputPort, valid_port: OutputPort,
                    twist_port: OutputPort, pose_port: OutputPort,
                    period_s: float) -> dict[str, VectorLogSink]:
    """LogVectorOutput sinks ("log_features", ...) sampling every `period_s` from t = 0.

    Args:
        builder: the DiagramBuilder.
        features_port, valid_port: the feature source's outputs.
        twist_port: the commanded twist [omega; v].
        pose_port: a vector port of the camera pose: FreeFlyingCamera's `pose_vector`, or a
            station's `arm.state` (the pose is then the forward kinematics of q).
        period_s: sampling period, seconds.

    Returns:
        The sinks by key: "features", "valid", "V_WC_C", "pose". Their logs live in the context
        (logger.FindLog(context)), one per simulation.
    """
    ports = {"features": features_port, "valid": valid_port, "V_WC_C": twist_port,
             "pose": pose_port}
    loggers = {}
    for key, port in ports.items():
        loggers[key] = LogVectorOutput(port, builder, period_s)
        loggers[key].set_name(f"log_{key}")
    return loggers


@dataclass
class ServoLoop:
    """A built loop and handles to the systems whose state must be initialized or read."""

    diagram: Diagram
    features: DotFeatureTracker | PinholeFeatureSensor
    loggers: dict[str, VectorLogSink] = field(default_factory=dict)
    camera: FreeFlyingCamera | None = None
    joint_command: CameraVelocityToJointCommand | None = None
    station: Diagram | None = None
    station_config: StationConfig | None = None


def MakeFreeCameraServoLoop(points_W: np.ndarray, K: np.ndarray, image_size: tuple[int, int],
                            X_WC0: RigidTransform, trajectory: ImageTrajectory, K_hat: np.ndarray,
                            gains: ControllerGains, timing: LoopTiming,
                            noise_px: float = 0.0, seed: int = 0,
                            spheres_W: np.ndarray | None = None,
                            normals_W: np.ndarray | None = None) -> ServoLoop:
    """The free-flying camera loop (no arm, analytic projection with the true K).

    Args:
        points_W: (n, 3) true object points in W.
        K: (3, 3) true intrinsics, pixels.
        image_size: (width, height), pixels.
        X_WC0: initial camera pose in W.
        trajectory: the reference image trajectory (a Plan, FixedImageGoal, ...), meters.
        K_hat: (3, 3) intrinsics used by the controller.
        gains: controller gains.
        timing: frame rate and timing law.
        noise_px: per-frame uniform image noise half-width, pixels.
        seed: noise seed.
        spheres_W: (m, 4) sphere obstacles (center in W, radius; meters) hiding points.
        normals_W: (n, 3) surface normals of the points in W (seen too obliquely: lost), or None.
    """
    builder = DiagramBuilder()
    period = 1.0 / timing.frame_rate_hz
    camera, sensor = AddFreeFlyingCamera(builder, points_W, K, image_size, X_WC0, period,
                                         noise_px, seed, spheres_W, normals_W)
    servo = AddPlannedServoLoop(builder, trajectory, sensor.GetOutputPort("features"),
                                sensor.GetOutputPort("valid"), K_hat, gains,
                                timing.tracking_time_s, period)
    builder.Connect(servo.V_WC_C, camera.GetInputPort("V_WC_C"))
    loggers = AddServoLoggers(builder, sensor.GetOutputPort("features"),
                              sensor.GetOutputPort("valid"), servo.V_WC_C,
                              camera.GetOutputPort("pose_vector"), period)
    diagram = builder.Build()
    diagram.set_name("FreeCameraServoLoop")
    return ServoLoop(diagram, sensor, loggers, camera=camera)


def MakeArmServoLoop(config: StationConfig, q0: np.ndarray, initial_features_px: np.ndarray,
                     trajectory: ImageTrajectory, K_hat: np.ndarray, gains: ControllerGains,
                     timing: LoopTiming, gate_px: float = GATE_PX,
                     render_window: bool = True) -> ServoLoop:
    """The rendered arm loop: station, dot tracker, controller, differential IK.

    .. code-block:: text

        features.search_window --> station.camera.window
        station.camera.window_image, camera.window_origin --> features (DotFeatureTracker)

    Args:
        config: the station (arm, scene, true K).
        q0: (6,) initial joint positions, radians (the taught initial pose).
        initial_features_px: (n, 2) features of the taught initial image, pixels.
        trajectory: the reference image trajectory, meters (the arm takes m/s).
        K_hat: (3, 3) intrinsics used by the controller.
        gains: controller gains.
        timing: frame rate, timing law, differential-IK period.
        gate_px: association gate of the tracker, pixels.
        render_window: the tracker sees only its search window (camera.window_image: the
            whole image's pixels there but for a few rounded edges, far fewer rendered); false:
            the whole image (camera.color_image).
    """
    builder = DiagramBuilder()
    station = builder.AddNamedSystem("station", MakeServoingStation(config))
    tracker = builder.AddNamedSystem("features", DotFeatureTracker(
        initial_features_px, config.image_size, 1.0 / timing.frame_rate_hz, gate_px))
    if render_window:
        builder.Connect(tracker.GetOutputPort("search_window"), station.GetInputPort("camera.window"))
        builder.Connect(station.GetOutputPort("camera.window_image"), tracker.GetInputPort("color_image"))
        builder.Connect(station.GetOutputPort("camera.window_origin"),
                        tracker.GetInputPort("image_origin"))
    else:
        builder.Connect(station.GetOutputPort("camera.color_image"), tracker.GetInputPort("color_image"))
    servo = AddPlannedServoLoop(builder, trajectory, tracker.GetOutputPort("features"),
                                tracker.GetOutputPort("valid"), K_hat, gains,
                                timing.tracking_time_s, timing.diff_ik_period_s)
    command = AddArmVelocityCommand(builder, station, config, q0, timing.diff_ik_period_s)
    builder.Connect(servo.V_WC_C, command.GetInputPort("V_WC_C"))
    loggers = AddServoLoggers(builder, tracker.GetOutputPort("features"),
                              tracker.GetOutputPort("valid"), servo.V_WC_C,
                              station.GetOutputPort("arm.state"), 1.0 / timing.frame_rate_hz)
    diagram = builder.Build()
    diagram.set_name("ArmServoLoop")
    return ServoLoop(diagram, tracker, loggers, joint_command=command, station=station,
                     station_config=config)


def servo_log(loop: ServoLoop, context: Context) -> dict[str, np.ndarray]:
    """The logged samples of a simulated loop as arrays.

    Returns:
        t (N,), X_WC (N, 4, 4) camera pose in W, features_px (N, n, 2), valid (N, n),
        V_WC_C (N, 6), and for arm loops q (N, 6) measured joint positions (radians).
    """
    logs = {key: logger.FindLog(context) for key, logger in loop.loggers.items()}
    pose = logs["pose"].data().T
    out = {"t": logs["features"].sample_times().copy(),
           "features_px": logs["features"].data().T.reshape(len(pose), -1, 2).copy(),
           "valid": logs["valid"].data().T.copy(), "V_WC_C": logs["V_WC_C"].data().T.copy()}
    if loop.station is None:
        out["X_WC"] = np.array([vector_to_pose(x).GetAsMatrix4() for x in pose])
    else:
        plant = make_arm_plant(loop.station_config.arm.X_WBase())
        out["q"] = pose[:, :plant.num_positions()].copy()
        out["X_WC"] = np.array([camera_pose_W(plant, q).GetAsMatrix4() for q in out["q"]])
    return out


def run_servo_loop(loop: ServoLoop, sim_time_s: float, initial_features_px: np.ndarray,
                   q0: np.ndarray | None = None) -> tuple[dict[str, np.ndarray], float]:
    """Simulates a loop from its initial state for `sim_time_s` seconds.

    Args:
        loop: a loop from MakeArmServoLoop or MakeFreeCameraServoLoop.
        sim_time_s: simulated time, seconds.
        initial_features_px: (n, 2) features held before the first frame, pixels.
        q0: (6,) initial joint positions of the arm, radians (arm loops only).

    Returns:
        The logged arrays (servo_log) and the wall-clock time of the simulation, seconds.
    """
    simulator = Simulator(loop.diagram)
    context = simulator.get_mutable_context()
    features_context = loop.features.GetMyMutableContextFromRoot(context)
    loop.features.set_features(features_context, initial_features_px)
    if loop.station is not None:
        plant = loop.station.GetSubsystemByName("plant")
        plant.SetPositions(plant.GetMyMutableContextFromRoot(context), q0)
        loop.joint_command.set_joint_positions(
            loop.joint_command.GetMyMutableContextFromRoot(context), q0)
    start = time.perf_counter()
    simulator.Initialize()
    simulator.AdvanceTo(sim_time_s)
    wall = time.perf_counter() - start
    return servo_log(loop, context), wall
