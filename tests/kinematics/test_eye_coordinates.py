"""Eye coordinates <-> robot joints: round trips (hypothesis), the RCM error against geometry,
and the eye-coordinate Jacobians against finite differences."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from .fd import derivative, twist_jacobian

PROPERTY = settings(max_examples=150, deadline=None)
FD = settings(max_examples=40, deadline=None)

# Limits of the nominal file (the offset robot shares them).
_ROLL, _TILT, _SNAKE = 1.0471975511965976, 0.7853981633974483, 0.7853981633974483


def _angle(limit):
    return st.floats(-limit, limit, allow_nan=False)


eye_coordinates = st.tuples(st.floats(-0.015, 0.03), _angle(_ROLL), _angle(_TILT),
                            _angle(_SNAKE), _angle(_SNAKE)).map(np.array)
joints = st.tuples(*(st.floats(-0.05, 0.05) for _ in range(3)), _angle(_ROLL), _angle(_TILT),
                   _angle(_SNAKE), _angle(_SNAKE)).map(np.array)


def _shaft(robot, q):
    """Snake base point and shaft direction, read from the link frames."""
    S = robot.link_frames(q)[robot.frame_names.index("snake_base")]
    return S[:3, 3], S[:3, 2]


@PROPERTY
@given(q_eye=eye_coordinates)
def test_to_eye_inverts_from_eye(any_robot, q_eye):
    q = any_robot.from_eye(q_eye)
    back, rcm_error = any_robot.to_eye(q)
    np.testing.assert_allclose(back, q_eye, rtol=0, atol=1e-14)
    assert rcm_error < 1e-14
    # the meaning of dist: the snake base at trocar + dist * u, u the shaft direction
    p, u = _shaft(any_robot, q)
    np.testing.assert_allclose(p, any_robot.eye.instrument_trocar_in_base + q_eye[0] * u,
                               rtol=0, atol=1e-14)
    # the seed's order: (dist, roll_rod, pitch_rod, pitch_snake, yaw_snake)
    np.testing.assert_array_equal(q[3:], q_eye[[1, 2, 4, 3]])


@PROPERTY
@given(q_eye=eye_coordinates)
def test_from_eye_inverts_to_eye_on_the_rcm(any_robot, q_eye):
    q = any_robot.from_eye(q_eye)  # a configuration with zero RCM error
    np.testing.assert_allclose(any_robot.from_eye(any_robot.to_eye(q)[0]), q, rtol=0,
                               atol=1e-14)


@PROPERTY
@given(q=joints)
def test_rcm_error_is_the_distance_to_the_shaft_line(any_robot, q):
    p, u = _shaft(any_robot, q)
    s = any_robot.eye.instrument_trocar_in_base
    q_eye, rcm_error = any_robot.to_eye(q)
    assert abs(rcm_error - np.linalg.norm(np.cross(s - p, u))) < 1e-14
    assert abs(q_eye[0] - u @ (p - s)) < 1e-14
    e, _ = any_robot.rcm_error_vector(q)
    assert abs(np.linalg.norm(e) - rcm_error) < 1e-14
    assert abs(e @ u) < 1e-14                    # e is perpendicular to the shaft
    # projecting onto the RCM: same orientation and snake, snake base moved by -e
    q_rcm = any_robot.from_eye(q_eye)
    np.testing.assert_array_equal(q_rcm[3:], q[3:])
    p_rcm, _ = _shaft(any_robot, q_rcm)
    np.testing.assert_allclose(p_rcm, p - e, rtol=0, atol=1e-14)
    assert any_robot.to_eye(q_rcm)[1] < 1e-14


@FD
@given(q_eye=eye_coordinates)
def test_from_eye_jacobian(any_robot, q_eye):
    np.testing.assert_allclose(any_robot.from_eye_jacobian(q_eye),
                               derivative(any_robot.from_eye, q_eye), rtol=0, atol=1e-8)


@FD
@given(q=joints)
def test_eye_jacobian(any_robot, q):
    np.testing.assert_allclose(any_robot.eye_jacobian(q),
                               derivative(lambda x: any_robot.to_eye(x)[0], q), rtol=0,
                               atol=1e-8)


@FD
@given(q=joints)
def test_rcm_error_vector_jacobian(any_robot, q):
    _, J = any_robot.rcm_error_vector(q)
    np.testing.assert_allclose(J, derivative(lambda x: any_robot.rcm_error_vector(x)[0], q),
                               rtol=0, atol=1e-8)


@FD
@given(q_eye=eye_coordinates)
def test_tip_jacobian_eye(any_robot, q_eye):
    expected = twist_jacobian(lambda e: any_robot.forward(any_robot.from_eye(e)), q_eye)
    np.testing.assert_allclose(any_robot.tip_jacobian_eye(q_eye), expected, rtol=0, atol=1e-8)


@FD
@given(q_eye=eye_coordinates)
def test_eye_jacobians_are_inverse_on_the_rcm(any_robot, q_eye):
    """Chain rule: q_eye(q(q_eye)) = q_eye, so G(q) E(q_eye) = I (5x5)."""
    q = any_robot.from_eye(q_eye)
    np.testing.assert_allclose(any_robot.eye_jacobian(q) @ any_robot.from_eye_jacobian(q_eye),
                               np.eye(5), rtol=0, atol=1e-12)


def test_batches_match_single_calls(any_robot):
    rng = np.random.default_rng(21)
    Q = rng.uniform(any_robot.lower, any_robot.upper, (8, 7))
    q_eye, err = any_robot.to_eye_batch(Q)
    for i, q in enumerate(Q):
        single, e = any_robot.to_eye(q)
        np.testing.assert_array_equal(q_eye[i], single)
        assert err[i] == e
    back = any_robot.from_eye_batch(q_eye)
    for i in range(len(Q)):
        np.testing.assert_array_equal(back[i], any_robot.from_eye(q_eye[i]))
