"""The frames of the chain are consistent with each other and with robot-model.md."""

from __future__ import annotations

import numpy as np
import pytest

from sheris.geometry import origin_matrix


def _rot(axis, angle):
    c, s = np.cos(angle), np.sin(angle)
    if axis == "x":
        return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


@pytest.fixture(scope="module")
def configurations(robot):
    return np.random.default_rng(31).uniform(robot.lower, robot.upper, (25, 7))


def test_names_and_shapes(robot):
    n = robot.params.snake.joint_count
    assert len(robot.frame_names) == 5 + 2 + 2 * n + 1
    assert robot.frame_names[:7] == robot.joint_names[:5] + ("tool", "snake_base")
    assert robot.frame_names[7:11] == ("snake_yaw_01a", "snake_yaw_01b", "snake_pitch_02a",
                                       "snake_pitch_02b")
    assert robot.frame_names[-1] == "tip"
    assert robot.link_frames(np.zeros(7)).shape == (len(robot.frame_names), 4, 4)


def test_frames_are_rigid(any_robot, configurations):
    for q in configurations:
        F = any_robot.link_frames(q)
        R = F[:, :3, :3]
        np.testing.assert_allclose(R @ R.transpose(0, 2, 1), np.broadcast_to(np.eye(3), R.shape),
                                   atol=1e-14)
        np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=1e-14)
        np.testing.assert_array_equal(F[:, 3], np.broadcast_to([0, 0, 0, 1], (len(F), 4)))


def test_tip_frame_is_forward(any_robot, configurations):
    for q in configurations:
        np.testing.assert_allclose(any_robot.link_frames(q)[-1], any_robot.forward(q),
                                   rtol=0, atol=1e-15)
    frames = any_robot.link_frames_batch(configurations)
    np.testing.assert_allclose(frames[:, -1], any_robot.forward_batch(configurations), atol=0)
    for q, F in zip(configurations, frames):
        np.testing.assert_array_equal(F, any_robot.link_frames(q))


def test_tool_and_snake_base_on_the_shaft(any_robot, configurations):
    names = any_robot.frame_names
    mount = origin_matrix(any_robot.params.tool.mount)
    L = any_robot.params.tool.shaft_length
    for q in configurations:
        F = any_robot.link_frames(q)
        tilt, tool, base = F[4], F[names.index("tool")], F[names.index("snake_base")]
        np.testing.assert_allclose(tool, tilt @ mount, atol=1e-15)
        np.testing.assert_allclose(base[:3, :3], tool[:3, :3], atol=0)
        # the snake base lies on the shaft line, shaft_length down from S0
        np.testing.assert_allclose(base[:3, 3], tool[:3, 3] + L * tool[:3, 2], atol=1e-15)


def test_rolling_joint_geometry(any_robot, configurations):
    """Rolling joint k: Rot(a_k, t/2) Trans(0,0,2r) Rot(a_k, t/2) Trans(0,0,l_link), t = 2q/n."""
    snake = any_robot.params.snake
    n, r, l = snake.joint_count, snake.rolling_radius, snake.link_length
    for q in configurations:
        F = any_robot.link_frames(q)
        chain = F[6:]  # snake base, the 2n virtual joints, tip
        for j in range(1, 2 * n + 1):
            k = (j + 1) // 2
            prev, cur = chain[j - 1], chain[j]
            axis, dof = ("y", q[5]) if k % 2 else ("x", q[6])
            np.testing.assert_allclose(cur[:3, :3], prev[:3, :3] @ _rot(axis, dof / n),
                                       atol=1e-15)
            step = 0.0 if j == 1 else (2 * r if j % 2 == 0 else l)
            np.testing.assert_allclose(cur[:3, 3], prev[:3, 3] + step * prev[:3, 2], atol=1e-16)
        last, tip = chain[-2], chain[-1]
        np.testing.assert_allclose(tip[:3, :3], last[:3, :3], atol=0)
        np.testing.assert_allclose(tip[:3, 3], last[:3, 3] + (l + snake.tip_length) * last[:3, 2],
                                   atol=1e-16)


@pytest.mark.parametrize("dof, plane_normal", [(5, 1), (6, 0)], ids=["yaw", "pitch"])
def test_single_dof_bends_in_its_plane(robot, dof, plane_normal):
    """robot-model.md: yaw alone bends the tip in the tool's x-z plane by exactly q6, pitch
    alone in the y-z plane by exactly q7."""
    for angle in np.linspace(robot.lower[dof], robot.upper[dof], 7):
        q = np.zeros(7)
        q[3], q[4] = 0.4, -0.3
        q[dof] = angle
        F = robot.link_frames(q)
        S, tip = F[robot.frame_names.index("snake_base")], F[-1]
        local = S[:3, :3].T @ (tip[:3, 3] - S[:3, 3])
        assert abs(local[plane_normal]) < 1e-16
        cos = np.clip(S[:3, 2] @ tip[:3, 2], -1, 1)
        assert abs(np.arccos(cos) - abs(angle)) < 1e-12
        np.testing.assert_allclose(tip[:3, plane_normal], S[:3, plane_normal], atol=1e-15)


def test_straight_snake_tip_on_the_shaft_axis(robot):
    q = np.array([0.01, -0.02, 0.03, 0.5, -0.4, 0.0, 0.0])
    F = robot.link_frames(q)
    S, tip = F[robot.frame_names.index("snake_base")], F[-1]
    np.testing.assert_allclose(tip[:3, 3], S[:3, 3] + robot.params.snake.length * S[:3, 2],
                               atol=1e-16)
