"""Interaction matrix, saturation and the tracking law against the pinhole model."""

import numpy as np
from hypothesis import given, settings, strategies as st
from pydrake.math import RigidTransform, RollPitchYaw

from vsplan.examples import K_HAT_PAPER, K_PAPER, fig1_scene
from vsplan.geometry import project
from vsplan.systems.controller import (
    ControllerGains,
    ImageTrackingController,
    interaction_matrix,
    normalized_points,
    saturate_twist,
    tracking_twist,
)
from vsplan.systems.free_camera import se3_exp

twists = st.lists(st.floats(-1.0, 1.0), min_size=6, max_size=6).map(np.array)


@settings(max_examples=40, deadline=None)
@given(twists)
def test_interaction_matrix_predicts_the_image_motion(twist):
    """d x / dt = L (v, omega) for the normalized projections of points in front of the camera."""
    rng = np.random.default_rng(0)
    q_C = np.column_stack([rng.uniform(-0.2, 0.2, (7, 2)), rng.uniform(0.4, 1.0, 7)])
    x0, z0 = project(np.eye(3), np.eye(3), np.zeros(3), q_C)
    h = 1e-6
    dX = se3_exp(np.concatenate([twist[3:], twist[:3]]), h)   # camera moves by (omega, v) h
    x1, _ = project(np.eye(3), dX.rotation().matrix(), dX.translation(), q_C)
    np.testing.assert_allclose((x1 - x0).ravel() / h, interaction_matrix(x0, z0) @ twist,
                               atol=1e-4)


@given(twists, st.floats(0.01, 1.0), st.floats(0.01, 2.0))
def test_saturation_keeps_direction_and_bounds(twist, v_max, w_max):
    out = saturate_twist(twist, v_max, w_max)
    assert np.linalg.norm(out[:3]) <= v_max + 1e-12 and np.linalg.norm(out[3:]) <= w_max + 1e-12
    assert np.linalg.norm(np.cross(out[:3], twist[:3])) < 1e-9
    assert np.all(out * twist >= -1e-15)


def test_law_is_zero_on_the_reference_and_feeds_forward_the_rate():
    scene = fig1_scene()
    p, z = project(K_PAPER, np.eye(3), np.zeros(3), scene.points_D())
    gains = ControllerGains(max_linear_speed=10, max_angular_speed=10)
    ones = np.ones(len(p), bool)
    assert np.allclose(tracking_twist(p, ones, p, 0 * p, z, K_PAPER, gains), 0.0)
    # Pure feed-forward: the reference moving as a known twist is reproduced exactly (true K, Z).
    twist = np.array([0.01, -0.02, 0.03, 0.1, -0.05, 0.2])
    x = normalized_points(K_PAPER, p)
    rate = (interaction_matrix(x, z) @ twist).reshape(-1, 2) * [K_PAPER[0, 0], K_PAPER[1, 1]]
    np.testing.assert_allclose(tracking_twist(p, ones, p, rate, z, K_PAPER, gains), twist, atol=1e-9)


def test_law_decreases_the_error_despite_calibration_error():
    """One small step of classic IBVS with K_hat (eq. 38) reduces the true image error."""
    scene = fig1_scene()
    q = scene.points_D()
    p_goal, z = project(K_PAPER, np.eye(3), np.zeros(3), q)
    X = RigidTransform(RollPitchYaw(0.05, -0.04, 0.1), [0.02, -0.01, 0.03])
    p, _ = project(K_PAPER, X.rotation().matrix(), X.translation(), q)
    twist = tracking_twist(p, np.ones(len(q), bool), p_goal, 0 * p, z, K_HAT_PAPER,
                           ControllerGains(interaction="current"))
    X1 = X.multiply(se3_exp(np.concatenate([twist[3:], twist[:3]]), 0.05))
    p1, _ = project(K_PAPER, X1.rotation().matrix(), X1.translation(), q)
    assert np.linalg.norm(p1 - p_goal) < 0.97 * np.linalg.norm(p - p_goal)


def test_lost_features_are_ignored_and_too_few_stop_the_camera():
    scene = fig1_scene()
    p, z = project(K_PAPER, np.eye(3), np.zeros(3), scene.points_D())
    shifted = p + [3.0, 0.0]
    corrupt = shifted.copy()
    corrupt[0] += 500.0
    valid = np.ones(len(p), bool)
    valid[0] = False
    g = ControllerGains()
    all_but_0 = tracking_twist(corrupt, valid, p, 0 * p, z, K_PAPER, g)
    reference = tracking_twist(shifted[1:], valid[1:], p[1:], 0 * p[1:], z[1:], K_PAPER, g)
    np.testing.assert_allclose(all_but_0, reference)
    few = np.zeros(len(p), bool)
    few[:3] = True
    assert not tracking_twist(shifted, few, p, 0 * p, z, K_PAPER, g).any()


def test_controller_system_ports_use_drake_spatial_velocity_order():
    scene = fig1_scene()
    p, z = project(K_PAPER, np.eye(3), np.zeros(3), scene.points_D())
    n = len(p)
    system = ImageTrackingController(n, K_PAPER, ControllerGains(max_linear_speed=10,
                                                                 max_angular_speed=10))
    context = system.CreateDefaultContext()
    shifted = p + [5.0, 0.0]
    for name, value in (("features", shifted.ravel()), ("valid", np.ones(n)),
                        ("reference_features", p.ravel()), ("reference_rate", np.zeros(2 * n)),
                        ("reference_depths", z)):
        system.GetInputPort(name).FixValue(context, value)
    out = system.get_output_port().Eval(context)
    twist = tracking_twist(shifted, np.ones(n, bool), p, 0 * p, z, K_PAPER, ControllerGains(
        max_linear_speed=10, max_angular_speed=10))
    np.testing.assert_allclose(out, np.concatenate([twist[3:], twist[:3]]))
