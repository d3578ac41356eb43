"""Timing law and reference trajectories: endpoints, rates, the reference source system."""

import numpy as np
from hypothesis import given, settings, strategies as st
from pydrake.common.eigen_geometry import Quaternion
from pydrake.math import RigidTransform, RotationMatrix

from vsplan.examples import K_HAT_PAPER, K_PAPER, fig1_scene
from vsplan.geometry import project
from vsplan.plans import Plan
from vsplan.systems.reference import (
    EndpointCorrectedTrajectory,
    FixedImageGoal,
    PlannedReference,
    StraightLineTrajectory,
    quintic_timing,
)


@given(st.floats(0.0, 20.0), st.floats(0.5, 10.0))
def test_quintic_timing_is_monotone_and_its_rate_is_the_derivative(t, T):
    a, rate = quintic_timing(t, T)
    assert 0.0 <= a <= 1.0 and rate >= 0.0
    h = 1e-6
    numeric = (quintic_timing(t + h, T)[0] - quintic_timing(t - h, T)[0]) / (2 * h)
    assert abs(numeric - rate) < 1e-5 * max(1.0, 1.0 / T)
    assert quintic_timing(0.0, T) == (0.0, 0.0) and quintic_timing(T, T)[0] == 1.0


def _line():
    scene = fig1_scene()
    q = scene.points_D()
    X0 = scene.X_DC_initial()
    p0, _ = project(K_PAPER, X0.rotation().matrix(), X0.translation(), q)
    p1, _ = project(K_PAPER, np.eye(3), np.zeros(3), q)
    return StraightLineTrajectory(X0, RigidTransform(), q, K_HAT_PAPER, p0 + 0.7, p1 - 0.4), p0, p1


def _independent_images(a, X0, q, p0, p1):
    """Eq. 28 along the straight line, computed here from the poses: t(a) = (1 - a) t0 (to the
    origin), R(a) the normalized linear interpolation of the quaternions (eq. 23, 26)."""
    def raw(s):
        w = (1 - s) * X0.rotation().ToQuaternion().wxyz() + s * np.array([1.0, 0, 0, 0])
        R = RotationMatrix(Quaternion(w / np.linalg.norm(w))).matrix()
        return project(K_HAT_PAPER, R, (1 - s) * X0.translation(), q)[0]
    return raw(a) + (1 - a) * (p0 - raw(0.0)) + a * (p1 - raw(1.0))


@settings(max_examples=25, deadline=None)
@given(st.floats(0.0, 1.0))
def test_straight_line_images_and_exact_rate_against_an_independent_path(a):
    line, p0, p1 = _line()
    X0, q = fig1_scene().X_DC_initial(), fig1_scene().points_D()
    start, end = p0 + 0.7, p1 - 0.4
    np.testing.assert_allclose(line.image_points(0.0), start, atol=1e-9)
    np.testing.assert_allclose(line.image_points(1.0), end, atol=1e-9)
    np.testing.assert_allclose(line.image_points(a), _independent_images(a, X0, q, start, end), atol=1e-8)
    h = 1e-6
    lo, hi = max(a - h, 0.0), min(a + h, 1.0)
    numeric = (_independent_images(hi, X0, q, start, end) - _independent_images(lo, X0, q, start, end)) / (hi - lo)
    # The rate is hundreds of pixels per unit abscissa; the (one-sided at a = 0, 1) difference is
    # within ~1e-3 px of it; a wrong rate (e.g. without eq. 28's correction c1 - c0, ~1 px) fails.
    np.testing.assert_allclose(line.image_points_rate(a), numeric, rtol=0, atol=5e-3)
    t0 = line.camera_pose(0.0).translation()
    np.testing.assert_allclose(line.camera_pose(a).translation(), (1 - a) * t0, atol=1e-12)
    assert np.all(line.depths(a) > 0)


def test_straight_line_rate_known_answer_for_a_pure_translation():
    # Camera moving along its optical axis from z = -d to 0 towards the point (x, 0, z_q):
    # u(a) = cx + fx x / (z_q + d (1 - a)), so du/da = fx x d / (z_q + d (1 - a))^2, v constant.
    d, x, z_q = 0.5, 0.1, 1.0
    q = np.array([[x, 0.0, z_q]])
    X0 = RigidTransform([0.0, 0.0, -d])
    p0, _ = project(K_HAT_PAPER, np.eye(3), X0.translation(), q)
    p1, _ = project(K_HAT_PAPER, np.eye(3), np.zeros(3), q)
    line = StraightLineTrajectory(X0, RigidTransform(), q, K_HAT_PAPER, p0, p1)
    assert line.translation_degree == 1 and isinstance(line, Plan)
    a = np.linspace(0, 1, 11)
    rate = line.image_points_rate(a)  # (11, 1, 2)
    np.testing.assert_allclose(rate[:, 0, 0], K_HAT_PAPER[0, 0] * x * d / (z_q + d * (1 - a)) ** 2, rtol=1e-12)
    np.testing.assert_allclose(rate[:, 0, 1], 0.0, atol=1e-12)
    np.testing.assert_allclose(line.depths(a)[:, 0], z_q + d * (1 - a), rtol=1e-12)


def test_straight_line_from_plan_keeps_the_plan_data(fig1_plan):
    line = StraightLineTrajectory.from_plan(fig1_plan)
    assert line.status == "reference" and line.units == fig1_plan.units
    assert line.image_size == fig1_plan.image_size
    np.testing.assert_allclose(line.image_points(0.0), fig1_plan.image_points(0.0), atol=1e-9)
    np.testing.assert_allclose(line.image_points(1.0), fig1_plan.image_points(1.0), atol=1e-9)
    middle = 0.5 * (fig1_plan.translation_at(0.0) + fig1_plan.translation_at(1.0))
    np.testing.assert_allclose(line.translation_at(0.5), middle, atol=1e-12)


def test_endpoint_correction_moves_the_ends_and_keeps_the_shape():
    line, p0, p1 = _line()
    moved = EndpointCorrectedTrajectory(line, p0, p1)
    np.testing.assert_allclose(moved.image_points(0.0), p0, atol=1e-9)
    np.testing.assert_allclose(moved.image_points(1.0), p1, atol=1e-9)
    a = np.array([0.2, 0.7])
    shift = (1 - a)[:, None, None] * (-0.7) + a[:, None, None] * 0.4  # towards p0 and p1
    np.testing.assert_allclose(moved.image_points(a), line.image_points(a) + shift, atol=1e-9)
    np.testing.assert_allclose(moved.image_points_rate(a), line.image_points_rate(a) + 1.1, atol=1e-9)


def test_reference_system_outputs_chain_rule_rate():
    line, _, _ = _line()
    T = 4.0
    system = PlannedReference(line, T)
    context = system.CreateDefaultContext()
    context.SetTime(1.3)
    a, da = quintic_timing(1.3, T)
    np.testing.assert_allclose(system.GetOutputPort("reference_features").Eval(context),
                               line.image_points(a).ravel())
    np.testing.assert_allclose(system.GetOutputPort("reference_rate").Eval(context),
                               da * line.image_points_rate(a).ravel())
    np.testing.assert_allclose(system.GetOutputPort("reference_depths").Eval(context), line.depths(a))
    context.SetTime(T + 1.0)
    assert not system.GetOutputPort("reference_rate").Eval(context).any()


def test_fixed_goal_is_constant():
    goal = FixedImageGoal(np.ones((3, 2)), np.array([1.0, 2.0, 3.0]))
    np.testing.assert_array_equal(goal.image_points(0.3), np.ones((3, 2)))
    assert not goal.image_points_rate(0.5).any()
