"""Point velocities along the tool (the oracle's twist sums) against the core's analytic tip
Jacobian and finite differences of its link frames."""

import numpy as np

from sheris.control.bodies import SNAKE_BASE_FRAME, TOOL_FRAME

from .reference_rows import ChainPoints


def _configs(robot, n=5, seed=0):
    rng = np.random.default_rng(seed)
    lo, hi = robot.lower * 0.5, robot.upper * 0.5
    return rng.uniform(lo, hi, (n, 7))


def test_frames_and_columns(any_robot):
    robot = any_robot
    pts = ChainPoints(robot)
    assert robot.frame_names[TOOL_FRAME] == "tool" and robot.frame_names[SNAKE_BASE_FRAME] == "snake_base"
    for q in _configs(robot):
        frames, cols = pts.frames_and_columns(q)
        assert np.allclose(frames, robot.link_frames(q))
        # the tip: the core's analytic Jacobian
        assert np.allclose(cols[:, -1].T, robot.jacobian(q)[:3], atol=1e-12, rtol=1e-10)
        # every origin: central differences
        h = 1e-7
        for j in range(7):
            dq = np.zeros(7)
            dq[j] = h
            fd = (robot.link_frames(q + dq)[TOOL_FRAME:, :3, 3]
                  - robot.link_frames(q - dq)[TOOL_FRAME:, :3, 3]) / (2 * h)
            assert np.allclose(cols[j], fd, atol=1e-7)
        assert np.all(cols[5:, :2] == 0.0)  # the snake moves neither S0 nor its own base
