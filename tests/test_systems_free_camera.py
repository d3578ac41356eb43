"""Free-flying camera: SE(3) integration, analytic sensor, and closed loops converging."""

import numpy as np
from hypothesis import given, settings, strategies as st
from pydrake.math import RigidTransform, RollPitchYaw

from vsplan.examples import K_HAT_PAPER, K_PAPER, fig1_scene
from vsplan.geometry import project
from vsplan.rotations import rotation_angle_deg
from vsplan.sim.servo import LoopTiming, MakeFreeCameraServoLoop, run_servo_loop
from vsplan.systems.controller import ControllerGains
from vsplan.systems.free_camera import PinholeFeatureSensor, se3_exp, vector_to_pose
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
    return np.linalg.norm(X[:3, 3]), rotation_angle_deg(X[:3, :3])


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


def test_pinhole_sensor_reports_nothing_before_its_first_frame():
    sensor = PinholeFeatureSensor(np.array([[0.0, 0.0, 1.0], [0.1, 0.0, 1.0]]), K_PAPER, (640, 480))
    context = sensor.CreateDefaultContext()
    np.testing.assert_array_equal(sensor.GetOutputPort("valid").Eval(context), [0.0, 0.0])
    np.testing.assert_array_equal(sensor.GetOutputPort("ever_lost").Eval(context), [0.0, 0.0])


def test_loop_without_initial_features_does_not_jump_in_its_first_frame():
    """A loop simulated from its default context (no set_features) holds still for one frame
    (it used to see every feature at (0, 0), valid, and jump 5.8 mm / 1.5 deg)."""
    from pydrake.systems.analysis import Simulator

    scene = fig1_scene()
    q, X0 = scene.points_D(), scene.X_DC_initial()
    p1, z1 = project(K_PAPER, np.eye(3), np.zeros(3), q)
    loop = MakeFreeCameraServoLoop(q, K_PAPER, (640, 480), X0, FixedImageGoal(p1, z1), K_PAPER,
                                   ControllerGains(), LoopTiming())
    simulator = Simulator(loop.diagram)
    simulator.AdvanceTo(1.5 / 30.0)             # frames at t = 0 and 1/30
    X = loop.camera.pose(loop.camera.GetMyContextFromRoot(simulator.get_context()))
    first = loop.loggers["pose"].FindLog(simulator.get_context()).data()[:, 1]
    np.testing.assert_allclose(vector_to_pose(first).GetAsMatrix4(), X0.GetAsMatrix4(), atol=1e-12)
    step = X0.inverse().multiply(X)             # the second frame moves toward the goal, a little
    assert 0 < np.linalg.norm(step.translation()) < 0.02


def test_logs_belong_to_each_simulation():
    """Two simulations of one diagram keep their own samples (the logs live in the context)."""
    from pydrake.systems.analysis import Simulator

    scene = fig1_scene()
    q, X0 = scene.points_D(), scene.X_DC_initial()
    p1, z1 = project(K_PAPER, np.eye(3), np.zeros(3), q)
    loop = MakeFreeCameraServoLoop(q, K_PAPER, (640, 480), X0, FixedImageGoal(p1, z1), K_PAPER,
                                   ControllerGains(), LoopTiming())
    short, long = Simulator(loop.diagram), Simulator(loop.diagram)
    short.AdvanceTo(0.2)
    long.AdvanceTo(0.5)
    sizes = [loop.loggers["features"].FindLog(s.get_context()).num_samples() for s in (short, long)]
    assert sizes == [7, 16]


def test_pinhole_sensor_reports_points_hidden_by_a_sphere():
    # Camera at the origin looking along +z; points 1 m ahead; a sphere of radius 0.1 at z = 0.5
    # on the sight line of the first point only.
    points = np.array([[0.0, 0.0, 1.0], [0.3, 0.0, 1.0]])
    sphere = np.array([[0.0, 0.0, 0.5, 0.1]])
    sensor = PinholeFeatureSensor(points, K_PAPER, (640, 480), spheres_W=sphere)
    _, seen = sensor.measure(RigidTransform())
    np.testing.assert_array_equal(seen, [False, True])
    # The same sphere behind the camera or beyond the points hides nothing.
    for z in (-0.5, 1.5):
        behind = PinholeFeatureSensor(points, K_PAPER, (640, 480), spheres_W=[[0.0, 0.0, z, 0.1]])
        assert behind.measure(RigidTransform())[1].all()
    # The second sight line x = 0.3 z passes d = 0.15 / sqrt(1.09) = 0.1437 m from (0, 0, 0.5):
    # a sphere there 1 mm smaller leaves the second point seen, 1 mm larger hides it.
    d = 0.15 / np.sqrt(1.09)
    for radius, seen_expected in ((d - 1e-3, True), (d + 1e-3, False)):
        s = PinholeFeatureSensor(points[1:], K_PAPER, (640, 480), spheres_W=[[0.0, 0.0, 0.5, radius]])
        assert s.measure(RigidTransform())[1][0] == seen_expected
    # A camera inside a sphere sees nothing.
    inside = PinholeFeatureSensor(points, K_PAPER, (640, 480), spheres_W=[[0.0, 0.0, 0.0, 0.05]])
    assert not inside.measure(RigidTransform())[1].any()
