"""Timing law and reference trajectories: endpoints, rates, the reference source system."""

import numpy as np
from hypothesis import given, settings, strategies as st
from pydrake.math import RigidTransform

from vsplan.examples import K_HAT_PAPER, K_PAPER, fig1_scene
from vsplan.geometry import project
from vsplan.systems.reference import (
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


@settings(max_examples=25, deadline=None)
@given(st.floats(0.0, 1.0))
def test_straight_line_endpoints_rates_and_translation(a):
    line, p0, p1 = _line()
    np.testing.assert_allclose(line.image_points(0.0), p0 + 0.7, atol=1e-9)
    np.testing.assert_allclose(line.image_points(1.0), p1 - 0.4, atol=1e-9)
    h = 1e-5
    lo, hi = max(a - h, 0), min(a + h, 1)
    numeric = (line.image_points(hi) - line.image_points(lo)) / (hi - lo)
    np.testing.assert_allclose(line.image_points_rate(a), numeric, rtol=1e-4, atol=1e-3)
    t0 = line.camera_pose(0.0).translation()
    np.testing.assert_allclose(line.camera_pose(a).translation(), (1 - a) * t0, atol=1e-12)
    assert np.all(line.depths(a) > 0)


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
