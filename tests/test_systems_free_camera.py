"""Free-flying camera: SE(3) integration, analytic sensor, and closed loops converging."""

import numpy as np
from hypothesis import given, settings, strategies as st
from pydrake.math import RigidTransform, RollPitchYaw

from vsplan.examples import K_HAT_PAPER, K_PAPER, fig1_scene
from vsplan.geometry import project
from vsplan.sim.servo import LoopTiming, MakeFreeCameraServoLoop, run_servo_loop
from vsplan.systems.controller import ControllerGains
from vsplan.systems.free_camera import PinholeFeatureSensor, se3_exp
from vsplan.systems.reference import FixedImageGoal, StraightLineTrajectory

twists = st.lists(st.floats(-2.0, 2.0), min_size=6, max_size=6).map(np.array)


@settings(max_examples=40, deadline=None)
@given(twists, st.floats(0.001, 0.5))
def test_se3_exp_composes_and_matches_small_steps(V, dt):
    half = se3_exp(V, dt / 2)
    np.testing.assert_allclose(half.multiply(half).GetAsMatrix4(), se3_exp(V, dt).GetAsMatrix4(),
                               atol=1e-9)
    X = RigidTransform()
    for _ in range(2000):
        step = se3_exp(V, dt / 2000)
        X = X.multiply(step)
    np.testing.assert_allclose(X.GetAsMatrix4(), se3_exp(V, dt).GetAsMatrix4(), atol=1e-6)


def test_pinhole_sensor_reports_points_leaving_the_image():
    q_W = np.array([[0.0, 0.0, 1.0], [0.3, 0.0, 1.0], [0.0, 0.0, -1.0]])
    sensor = PinholeFeatureSensor(q_W, K_PAPER, (640, 480))
    p, seen = sensor.measure(RigidTransform())
    np.testing.assert_allclose(p[0], [320.0, 240.0])
    np.testing.assert_array_equal(seen, [True, True, False])
    _, seen = sensor.measure(RigidTransform([-0.6, 0.0, 0.0]))
    np.testing.assert_array_equal(seen, [True, False, False])


def _final_error(log):
    X = log["X_WC"][-1]
    angle = np.degrees(np.arccos(np.clip((np.trace(X[:3, :3]) - 1) / 2, -1, 1)))
    return np.linalg.norm(X[:3, 3]), angle


def test_free_camera_tracks_a_straight_line_with_coarse_calibration():
    scene = fig1_scene()
    q = scene.points_D()                      # W = F_des here
    X0 = scene.X_DC_initial()
    p0, _ = project(K_PAPER, X0.rotation().matrix(), X0.translation(), q)
    p1, _ = project(K_PAPER, np.eye(3), np.zeros(3), q)
    line = StraightLineTrajectory(X0, RigidTransform(), q, K_HAT_PAPER, p0, p1)
    loop = MakeFreeCameraServoLoop(q, K_PAPER, (640, 480), X0, line, K_HAT_PAPER,
                                   ControllerGains(), LoopTiming(tracking_time_s=5.0))
    log, _ = run_servo_loop(loop, 8.0, p0)
    dist, angle = _final_error(log)
    assert dist < 1e-3 and angle < 0.05
    assert (log["valid"] > 0.5).all()
    # The camera followed the line: its center stays near the segment from t0 to 0.
    t0 = X0.translation()
    centers = log["X_WC"][:, :3, 3]
    along = np.clip(centers @ t0 / (t0 @ t0), 0, 1)
    assert np.max(np.linalg.norm(centers - along[:, None] * t0, axis=1)) < 0.02


def test_classic_ibvs_retreats_for_a_large_rotation_about_the_optical_axis():
    q = np.array([[x, y, 0.5] for x in (-0.1, 0.1) for y in (-0.1, 0.1)])
    p1, z1 = project(K_PAPER, np.eye(3), np.zeros(3), q)
    X0 = RigidTransform(RollPitchYaw(0.0, 0.0, 0.8 * np.pi), [0.0, 0.0, 0.0])
    p0, _ = project(K_PAPER, X0.rotation().matrix(), X0.translation(), q)
    loop = MakeFreeCameraServoLoop(q, K_PAPER, (640, 480), X0, FixedImageGoal(p1, z1), K_PAPER,
                                   ControllerGains(interaction="current", max_linear_speed=2.0),
                                   LoopTiming(tracking_time_s=0.0))
    log, _ = run_servo_loop(loop, 15.0, p0)
    retreat = -np.min(log["X_WC"][:, 2, 3])
    assert retreat > 0.3
    dist, angle = _final_error(log)
    assert dist < 1e-3 and angle < 0.05


def test_sensor_noise_is_bounded_and_repeatable():
    q_W = np.array([[0.0, 0.0, 1.0], [0.1, 0.05, 1.2]])
    sensor = PinholeFeatureSensor(q_W, K_PAPER, (640, 480), noise_px=1.0, seed=3)
    exact, _ = PinholeFeatureSensor(q_W, K_PAPER, (640, 480)).measure(RigidTransform())
    frames = [sensor.measure(RigidTransform(), t)[0] for t in (0.0, 1 / 30, 2 / 30)]
    assert all(np.max(np.abs(f - exact)) <= 1.0 for f in frames)
    assert np.max(np.abs(frames[0] - frames[1])) > 0      # fresh noise every frame
    np.testing.assert_array_equal(sensor.measure(RigidTransform(), 1 / 30)[0], frames[1])
