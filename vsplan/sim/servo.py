"""Closed servo loops: reference -> controller -> (arm | free camera) -> camera -> features.

Two diagram builders share the reference (PlannedReference) and controller
(ImageTrackingController) systems:

* MakeArmServoLoop: the rendered ServoingStation; DotFeatureTracker on the color image;
  CameraVelocityToJointCommand (differential IK) driving the arm's joint-level controller.
* MakeFreeCameraServoLoop: FreeFlyingCamera and PinholeFeatureSensor (analytic projection).

run_servo_loop simulates either for a given time and returns the recorded samples.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
from pydrake.math import RigidTransform
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput, VectorLogSink

from vsplan.sim.arm import CAMERA_FRAME, make_arm_plant
from vsplan.sim.station import MakeServoingStation, StationConfig
from vsplan.systems.camera_to_joints import CameraVelocityToJointCommand
from vsplan.systems.controller import ControllerGains, ImageTrackingController
from vsplan.systems.features import DotFeatureTracker
from vsplan.systems.free_camera import FreeFlyingCamera, PinholeFeatureSensor
from vsplan.systems.recorder import ServoRecorder
from vsplan.systems.reference import ImageTrajectory, PlannedReference


@dataclass
class LoopTiming:
    """Rates of the loop.

    Attributes:
        frame_rate_hz: camera frames per second (feature measurement and recording).
        tracking_time_s: T of the timing law a(t): the reference reaches the goal at T.
        diff_ik_period_s: period of the differential-IK joint commands (arm only), seconds.
    """

    frame_rate_hz: float = 30.0
    tracking_time_s: float = 8.0
    diff_ik_period_s: float = 0.01


@dataclass
class ServoLoop:
    """A built loop and handles to the systems whose state must be initialized or read."""

    diagram: Diagram
    features: DotFeatureTracker | PinholeFeatureSensor
    recorder: ServoRecorder
    camera: FreeFlyingCamera | None = None
    joint_command: CameraVelocityToJointCommand | None = None
    station: Diagram | None = None
    arm_logger: VectorLogSink | None = None


def _connect_control(builder: DiagramBuilder, features, trajectory: ImageTrajectory,
                     K_hat: np.ndarray, gains: ControllerGains, timing: LoopTiming,
                     control_period_s: float):
    n = len(np.asarray(trajectory.depths(0.0)))
    period = control_period_s
    reference = builder.AddNamedSystem("reference", PlannedReference(
        trajectory, timing.tracking_time_s, sample_period_s=period))
    controller = builder.AddNamedSystem("controller", ImageTrackingController(n, K_hat, gains))
    for name in ("features", "valid"):
        builder.Connect(features.GetOutputPort(name), controller.GetInputPort(name))
    for name in ("reference_features", "reference_rate", "reference_depths"):
        builder.Connect(reference.GetOutputPort(name), controller.GetInputPort(name))
    recorder = builder.AddNamedSystem("recorder", ServoRecorder(n, 1.0 / timing.frame_rate_hz))
    builder.Connect(features.GetOutputPort("features"), recorder.GetInputPort("features"))
    builder.Connect(features.GetOutputPort("valid"), recorder.GetInputPort("valid"))
    builder.Connect(controller.GetOutputPort("V_WC_C"), recorder.GetInputPort("V_WC_C"))
    return controller, recorder


def MakeFreeCameraServoLoop(points_W: np.ndarray, K: np.ndarray, image_size: tuple[int, int],
                            X_WC0: RigidTransform, trajectory: ImageTrajectory, K_hat: np.ndarray,
                            gains: ControllerGains, timing: LoopTiming,
                            noise_px: float = 0.0, seed: int = 0) -> ServoLoop:
    """The free-flying camera loop (no arm, analytic projection with the true K).

    Args:
        points_W: (n, 3) true object points in W.
        K: (3, 3) true intrinsics, pixels.
        image_size: (width, height), pixels.
        X_WC0: initial camera pose in W.
        trajectory: the reference image trajectory (a Plan, FixedImageGoal, ...).
        K_hat: (3, 3) intrinsics used by the controller.
        gains: controller gains.
        timing: frame rate and timing law.
        noise_px: per-frame uniform image noise half-width, pixels.
        seed: noise seed.
    """
    builder = DiagramBuilder()
    period = 1.0 / timing.frame_rate_hz
    camera = builder.AddNamedSystem("free_camera", FreeFlyingCamera(X_WC0, period))
    sensor = builder.AddNamedSystem("features", PinholeFeatureSensor(points_W, K, image_size, period,
                                                                    noise_px, seed))
    builder.Connect(camera.GetOutputPort("X_WC"), sensor.GetInputPort("X_WC"))
    controller, recorder = _connect_control(builder, sensor, trajectory, K_hat, gains, timing,
                                            period)
    builder.Connect(controller.GetOutputPort("V_WC_C"), camera.GetInputPort("V_WC_C"))
    builder.Connect(camera.GetOutputPort("X_WC"), recorder.GetInputPort("X_WC"))
    diagram = builder.Build()
    diagram.set_name("FreeCameraServoLoop")
    return ServoLoop(diagram, sensor, recorder, camera=camera)


def MakeArmServoLoop(config: StationConfig, q0: np.ndarray, initial_features_px: np.ndarray,
                     trajectory: ImageTrajectory, K_hat: np.ndarray, gains: ControllerGains,
                     timing: LoopTiming, gate_px: float = 25.0) -> ServoLoop:
    """The rendered arm loop: station, dot tracker, controller, differential IK.

    Args:
        config: the station (arm, scene, true K).
        q0: (6,) initial joint positions, radians (the taught initial pose).
        initial_features_px: (n, 2) features of the taught initial image, pixels.
        trajectory: the reference image trajectory.
        K_hat: (3, 3) intrinsics used by the controller.
        gains: controller gains.
        timing: frame rate, timing law, differential-IK period.
        gate_px: association gate of the tracker, pixels.
    """
    builder = DiagramBuilder()
    station = builder.AddNamedSystem("station", MakeServoingStation(config))
    tracker = builder.AddNamedSystem("features", DotFeatureTracker(
        initial_features_px, config.image_size, 1.0 / timing.frame_rate_hz, gate_px))
    builder.Connect(station.GetOutputPort("camera.color_image"), tracker.GetInputPort("color_image"))
    controller, recorder = _connect_control(builder, tracker, trajectory, K_hat, gains, timing,
                                            timing.diff_ik_period_s)
    command = builder.AddNamedSystem("joint_command", CameraVelocityToJointCommand(
        make_arm_plant(config.arm.X_WBase()), CAMERA_FRAME, q0, timing.diff_ik_period_s))
    builder.Connect(controller.GetOutputPort("V_WC_C"), command.GetInputPort("V_WC_C"))
    builder.Connect(command.GetOutputPort("desired_state"), station.GetInputPort("arm.desired_state"))
    builder.Connect(station.GetOutputPort("camera.X_WC"), recorder.GetInputPort("X_WC"))
    arm_logger = LogVectorOutput(station.GetOutputPort("arm.state"), builder,
                                 1.0 / timing.frame_rate_hz)
    diagram = builder.Build()
    diagram.set_name("ArmServoLoop")
    return ServoLoop(diagram, tracker, recorder, joint_command=command, station=station,
                     arm_logger=arm_logger)


def run_servo_loop(loop: ServoLoop, sim_time_s: float, initial_features_px: np.ndarray,
                   q0: np.ndarray | None = None) -> tuple[dict[str, np.ndarray], float]:
    """Simulates a loop from its initial state for `sim_time_s` seconds.

    Args:
        loop: a loop from MakeArmServoLoop or MakeFreeCameraServoLoop.
        sim_time_s: simulated time, seconds.
        initial_features_px: (n, 2) features held before the first frame, pixels.
        q0: (6,) initial joint positions of the arm, radians (arm loops only).

    Returns:
        The recorder's arrays (ServoRecorder.arrays, plus "q" (N, 6) measured joint positions for
        arm loops) and the wall-clock time, seconds.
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
    loop.recorder.clear()
    start = time.perf_counter()
    simulator.Initialize()
    simulator.AdvanceTo(sim_time_s)
    wall = time.perf_counter() - start
    arrays = loop.recorder.arrays()
    if loop.arm_logger is not None:
        log = loop.arm_logger.FindLog(context)
        q = log.data()[:6].T
        arrays["q"] = q[np.searchsorted(log.sample_times(), arrays["t"] - 1e-9)]
    return arrays, wall
