import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from pydrake.math import RollPitchYaw, RotationMatrix

from vsplan.geometry import (aligned_euler_parameters, euler_matrix, euler_parameters, look_at,
                             project, rotation_from_euler_parameters)

angles = st.floats(-np.pi, np.pi, allow_nan=False)
vec4 = st.lists(st.floats(-3, 3, allow_nan=False), min_size=4, max_size=4).filter(
    lambda v: np.linalg.norm(v) > 1e-2)


@given(angles, st.floats(-1.5, 1.5), angles)
def test_euler_matrix_of_xi_is_the_rotation(roll, pitch, yaw):
    R = RotationMatrix(RollPitchYaw(roll, pitch, yaw)).matrix()
    xi = euler_parameters(R)
    assert np.isclose(np.linalg.norm(xi), 1.0)
    assert xi[3] >= 0  # theta in [0, pi]
    np.testing.assert_allclose(euler_matrix(xi), R, atol=1e-12)


@given(vec4)
def test_euler_matrix_is_scaled_rotation(r):
    r = np.array(r)
    R = rotation_from_euler_parameters(r)
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
    assert np.isclose(np.linalg.det(R), 1.0)
    np.testing.assert_allclose(euler_matrix(r), (r @ r) * R, atol=1e-9)


@given(vec4)
def test_euler_matrix_matches_drake_quaternion(r):
    from pydrake.common.eigen_geometry import Quaternion
    r = np.array(r) / np.linalg.norm(r)
    q = Quaternion(w=r[3], x=r[0], y=r[1], z=r[2])
    np.testing.assert_allclose(euler_matrix(r), RotationMatrix(q).matrix(), atol=1e-12)


@settings(max_examples=50)
@given(angles, st.floats(-1.5, 1.5), angles, angles, st.floats(-1.5, 1.5), angles)
def test_aligned_parameters_have_non_negative_dot(a, b, c, d, e, f):
    R1 = RotationMatrix(RollPitchYaw(a, b, c)).matrix()
    R2 = RotationMatrix(RollPitchYaw(d, e, f)).matrix()
    x1, x2 = aligned_euler_parameters(R1, R2)
    assert x1 @ x2 >= 0
    np.testing.assert_allclose(euler_matrix(x2), R2, atol=1e-12)


@given(st.lists(vec4, min_size=1, max_size=5))
def test_stacked_euler_parameters_give_stacked_matrices(rows):
    r = np.array(rows)
    np.testing.assert_allclose(euler_matrix(r), np.array([euler_matrix(x) for x in r]), atol=1e-12)
    R = rotation_from_euler_parameters(r)
    assert R.shape == (len(rows), 3, 3)
    np.testing.assert_allclose(R, np.array([rotation_from_euler_parameters(x) for x in r]), atol=1e-12)
    np.testing.assert_allclose(R @ np.swapaxes(R, 1, 2), np.broadcast_to(np.eye(3), R.shape), atol=1e-12)


def test_projection_known_answer():
    K = np.array([[400.0, 0, 320], [0, 300, 240], [0, 0, 1]])
    p, depth = project(K, np.eye(3), np.zeros(3), np.array([[0.1, -0.2, 2.0]]))
    np.testing.assert_allclose(p, [[340.0, 210.0]])
    np.testing.assert_allclose(depth, [2.0])


def test_look_at_points_the_optical_axis():
    R = look_at(np.array([1.0, 0, 0]), np.zeros(3))
    np.testing.assert_allclose(R[:, 2], [-1, 0, 0], atol=1e-12)
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
    assert R[:, 1] @ [0, 0, 1] < 0  # image "down" points down in the world
