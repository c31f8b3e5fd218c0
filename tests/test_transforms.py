"""Quaternion maths against Drake's own implementation and closed forms."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pydrake.math import RollPitchYaw, RotationMatrix

from gaze_autonomy import transforms as tf

angles = st.floats(-np.pi, np.pi, allow_nan=False)


@settings(max_examples=50, deadline=None)
@given(angles, st.floats(-1.5, 1.5), angles)
def test_rpy_and_matrix_match_drake(r, p, y):
    q = tf.quat_from_rpy([r, p, y])
    R_drake = RotationMatrix(RollPitchYaw(r, p, y)).matrix()
    np.testing.assert_allclose(tf.quat_to_matrix(q), R_drake, atol=1e-12)
    np.testing.assert_allclose(tf.quat_to_matrix(tf.matrix_to_quat(R_drake)), R_drake, atol=1e-12)


def test_rotate_matches_matrix_and_composition():
    rng = np.random.default_rng(0)
    q1 = tf.quat_normalize(rng.normal(size=(20, 4)))
    q2 = tf.quat_normalize(rng.normal(size=(20, 4)))
    v = rng.normal(size=(20, 3))
    np.testing.assert_allclose(
        tf.quat_rotate(q1, v), np.einsum("nij,nj->ni", tf.quat_to_matrix(q1), v), atol=1e-12
    )
    np.testing.assert_allclose(
        tf.quat_rotate(tf.quat_multiply(q1, q2), v), tf.quat_rotate(q1, tf.quat_rotate(q2, v)),
        atol=1e-12,
    )
    xyz, q = tf.invert(*tf.compose(v, q1, -v, q2))
    back = tf.transform_points(xyz, q, tf.transform_points(*tf.compose(v, q1, -v, q2), v))
    np.testing.assert_allclose(back, v, atol=1e-12)


@pytest.mark.parametrize("tau", [0.0, 0.25, 0.5, 1.0])
def test_slerp_about_one_axis_is_linear_in_angle(tau):
    axis = np.array([0.0, 0.6, 0.8])
    q0 = tf.quat_from_axis_angle(axis, 0.2)
    q1 = tf.quat_from_axis_angle(axis, 1.4)
    expected = tf.quat_from_axis_angle(axis, 0.2 + tau * 1.2)
    np.testing.assert_allclose(tf.slerp(q0, q1, tau), expected, atol=1e-12)


def test_slerp_takes_the_short_arc():
    q0 = tf.quat_from_axis_angle([0, 0, 1.0], 0.1)
    q1 = -tf.quat_from_axis_angle([0, 0, 1.0], 0.3)  # same rotation as +, opposite sign
    mid = tf.slerp(q0, q1, 0.5)
    assert tf.quat_angle_rad(mid, tf.quat_from_axis_angle([0, 0, 1.0], 0.2)) < 1e-9


coordinates = st.floats(-1e3, 1e3, allow_nan=False, allow_subnormal=False)


@settings(max_examples=100, deadline=None)
@given(st.lists(coordinates, min_size=6, max_size=6))
def test_cross_gives_numpys_bits(ab):
    a, b = np.array(ab[:3]), np.array(ab[3:])
    assert np.array_equal(tf.cross(a, b), np.cross(a, b))
    # Broadcasting over rows, as the gaze maths calls it (N, 3) x (3,).
    rows = np.stack([a, b, a + b])
    assert np.array_equal(tf.cross(rows, b), np.cross(rows, b))


def test_quaternion_functions_refuse_arrays_of_the_wrong_width():
    with pytest.raises(ValueError, match="4 components"):
        tf.quat_to_matrix(np.zeros((2, 3)))
    with pytest.raises(ValueError, match="4 components"):
        tf.quat_multiply(np.zeros(4), np.zeros(5))
    with pytest.raises(ValueError, match="3 components"):
        tf.quat_from_rpy(np.zeros((1, 4)))
