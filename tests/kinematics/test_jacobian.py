"""The analytic tip Jacobian against finite differences of the forward kinematics."""

from __future__ import annotations

import numpy as np

from .fd import twist_jacobian



def test_jacobian_vs_finite_differences(any_robot):
    rng = np.random.default_rng(11)
    for q in rng.uniform(any_robot.lower, any_robot.upper, (40, 7)):
        J = any_robot.jacobian(q)
        # central differences: error ~ h^2 |f'''| ~ 1e-12 * O(1) plus rounding 1e-16/h
        np.testing.assert_allclose(J, twist_jacobian(any_robot.forward, q), rtol=0, atol=1e-8)


def test_jacobian_at_limits_and_zero(robot):
    for q in (np.zeros(7), robot.lower.copy(), robot.upper.copy()):
        np.testing.assert_allclose(robot.jacobian(q), twist_jacobian(robot.forward, q),
                                   rtol=0, atol=1e-8)


def test_jacobian_batch_matches_single(robot):
    Q = np.random.default_rng(12).uniform(robot.lower, robot.upper, (10, 7))
    J = robot.jacobian_batch(Q)
    assert J.shape == (10, 6, 7)
    for q, Ji in zip(Q, J):
        np.testing.assert_array_equal(Ji, robot.jacobian(q))


def test_stage_columns_are_the_axes(robot):
    """Physics identity: a stage translates the tip along its axis without turning it."""
    J = robot.jacobian(np.random.default_rng(13).uniform(robot.lower, robot.upper))
    np.testing.assert_allclose(J[:3, :3], np.eye(3), atol=1e-15)
    np.testing.assert_allclose(J[3:, :3], 0.0, atol=0)


def test_snake_columns_at_straight_snake(robot):
    """With a straight snake, a yaw rate turns the tip about S's y axis at the DoF's rate, and
    the tip point moves like the tip of a chain of equal bends: sum over the n virtual joints of
    (1/n) w x (p_tip - o_j)."""
    q = np.zeros(7)
    frames = robot.link_frames(q)
    S = frames[robot.frame_names.index("snake_base")]
    J = robot.jacobian(q)
    np.testing.assert_allclose(J[3:, 5], S[:3, 1], atol=1e-15)
    np.testing.assert_allclose(J[3:, 6], S[:3, 0], atol=1e-15)
    tip = frames[-1][:3, 3]
    n = robot.params.snake.joint_count
    yaw_origins = [frames[i][:3, 3] for i, name in enumerate(robot.frame_names)
                   if name.startswith("snake_yaw_")]
    v = sum(np.cross(S[:3, 1], tip - o) for o in yaw_origins) / n
    np.testing.assert_allclose(J[:3, 5], v, atol=1e-16)
