"""The Sampson stage of the two-view refinement (vsplan.estimation.epipolar)."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from pydrake.math import RotationMatrix, RollPitchYaw

from vsplan.estimation import epipolar as ep
from vsplan.estimation.two_view import normalized_coordinates
from vsplan.examples import random_scene
from vsplan.problem import problem_from_dict


def views(problem):
    m_des = normalized_coordinates(problem.intrinsics, problem.points_desired)
    m_ini = normalized_coordinates(problem.intrinsics, problem.points_initial)
    return m_des[:, :2] / m_des[:, 2:], m_ini[:, :2] / m_ini[:, 2:]


def true_pose(scene):
    X = scene.X_DC_initial().inverse()  # x_ini = R x_des + t
    return X.rotation().matrix(), X.translation() / np.linalg.norm(X.translation())


def angle_deg(R1, R2):
    return np.degrees(np.arccos(np.clip((np.trace(R1.T @ R2) - 1) / 2, -1.0, 1.0)))


def test_sampson_distance_of_a_sideways_translation_is_half_the_row_gap_in_pixels():
    """t = (1, 0, 0), R = I: epipolar lines are image rows, and the nearest exact pair moves
    each point by half the row gap d, so the distance is |d| fy / sqrt(2)."""
    f = np.array([800.0, 600.0])
    x_des = np.array([[0.1, 0.20], [-0.3, 0.05]])
    x_ini = np.array([[0.4, 0.21], [0.2, 0.02]])
    r = ep.sampson_residuals(np.eye(3)[None], np.array([[1.0, 0.0, 0.0]]), x_des, x_ini, f)[0]
    np.testing.assert_allclose(np.abs(r), np.abs(x_des[:, 1] - x_ini[:, 1]) * f[1] / np.sqrt(2), rtol=1e-12)


@settings(max_examples=20, deadline=None)
@given(st.integers(0, 10_000), st.integers(5, 20))
def test_jacobian_matches_central_differences(seed, n):
    rng = np.random.default_rng(seed)
    problem = problem_from_dict(random_scene(n, seed).to_problem(noise_px=1.0, seed=seed))
    x_des, x_ini = views(problem)
    K = problem.intrinsics
    f = np.array([K[0, 0], K[1, 1]])
    R0, t0 = true_pose(random_scene(n, seed))
    S = 4
    R = np.array([RotationMatrix(RollPitchYaw(rng.normal(0, 0.1, 3))).matrix() @ R0 for _ in range(S)])
    t = t0 + rng.normal(0, 0.2, (S, 3))
    t /= np.linalg.norm(t, axis=1, keepdims=True)
    model = ep._Views(x_des, x_ini, f)
    r, parts = model.residuals(R, t)
    J = model.jacobian(R, r, parts)
    h = 1e-6
    numeric = np.zeros_like(J)
    for k in range(6):
        step = np.zeros((S, 6))
        step[:, k] = h
        plus, minus = ep._moved(R, t, step), ep._moved(R, t, -step)
        numeric[:, :, k] = (model.residuals(*plus)[0] - model.residuals(*minus)[0]) / (2 * h)
    np.testing.assert_allclose(J, numeric, atol=1e-6 * np.max(np.abs(J)))


@settings(max_examples=15, deadline=None)
@given(st.integers(0, 10_000), st.integers(6, 20))
def test_exact_views_refine_to_the_true_pose_from_nearby_starts(seed, n):
    """Noise-free views: every start within 6 deg and 0.3 of the truth reaches the true essential
    matrix (the Sampson cost is zero there and nowhere else near it)."""
    rng = np.random.default_rng(seed)
    scene = random_scene(n, seed)
    x_des, x_ini = views(problem_from_dict(scene.to_problem()))
    R0, t0 = true_pose(scene)
    S = 5
    R = np.array([RotationMatrix(RollPitchYaw(rng.uniform(-0.06, 0.06, 3))).matrix() @ R0 for _ in range(S)])
    t = t0 + rng.uniform(-0.3, 0.3, (S, 3)) / np.sqrt(3)
    R, t, cost = ep.refine_essential(R, t, x_des, x_ini, np.array([400.0, 300.0]))
    assert np.all(cost < 1e-8)
    for Rk, tk in zip(R, t):
        assert ep.same_essential(tk, Rk, t0, R0, 1e-9)


def test_starts_refine_independently_of_each_other():
    """Refining several starts at once gives each the result it gets alone (own damping, own
    stopping test)."""
    rng = np.random.default_rng(7)
    scene = random_scene(9, 7)
    x_des, x_ini = views(problem_from_dict(scene.to_problem(noise_px=1.0, seed=7)))
    R0, t0 = true_pose(scene)
    f = np.array([400.0, 300.0])
    R = np.array([RotationMatrix(RollPitchYaw(rng.normal(0, 0.3, 3))).matrix() @ R0 for _ in range(6)])
    t = t0 + rng.normal(0, 0.5, (6, 3))
    together = ep.refine_essential(R, t, x_des, x_ini, f)
    for k in range(6):
        alone = ep.refine_essential(R[k:k + 1], t[k:k + 1], x_des, x_ini, f)
        np.testing.assert_allclose(together[0][k], alone[0][0], atol=1e-12)
        np.testing.assert_allclose(together[2][k], alone[2][0], rtol=1e-12)


def test_the_noisy_minimum_fits_better_than_the_truth_and_lies_near_it():
    scene = random_scene(12, 3)
    x_des, x_ini = views(problem_from_dict(scene.to_problem(noise_px=0.2, seed=3)))
    R0, t0 = true_pose(scene)
    f = np.array([400.0, 300.0])
    R, t, cost = ep.refine_essential(R0[None], t0[None], x_des, x_ini, f)
    truth = np.sum(ep.sampson_residuals(R0[None], t0[None], x_des, x_ini, f) ** 2)
    assert cost[0] < truth
    assert angle_deg(R[0], R0) < 2.0 and np.degrees(np.arccos(t[0] @ t0)) < 5.0


def test_the_four_decompositions_share_the_essential_matrix_and_no_other():
    rng = np.random.default_rng(1)
    R = RotationMatrix(RollPitchYaw(rng.normal(0, 0.5, 3))).matrix()
    t = rng.normal(size=3)
    t /= np.linalg.norm(t)
    poses = list(ep.decompositions(R, t))
    assert len(poses) == 4
    for Rk, tk in poses:
        np.testing.assert_allclose(Rk @ Rk.T, np.eye(3), atol=1e-12)
        assert np.linalg.det(Rk) > 0
        assert ep.same_essential(tk, Rk, t, R, 1e-12)
    assert angle_deg(poses[2][0], R) > 179.9  # the twisted pair: a half turn about t
    other = RotationMatrix(RollPitchYaw([0.0, 0.01, 0.0])).matrix() @ R
    assert not ep.same_essential(t, other, t, R, 1e-7)
