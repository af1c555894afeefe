"""Point velocities along the tool against the core's analytic tip Jacobian and finite
differences of its link frames."""

import numpy as np

from sheris.control.bodies import SNAKE_BASE_FRAME, TOOL_FRAME, ChainPoints


def _configs(robot, n=5, seed=0):
    rng = np.random.default_rng(seed)
    lo, hi = robot.lower * 0.5, robot.upper * 0.5
    return rng.uniform(lo, hi, (n, 7))


def test_frames_and_columns(any_robot):
    robot = any_robot
    pts = ChainPoints(robot)
    for q in _configs(robot):
        frames, cols = pts.frames_and_columns(q)
        assert np.allclose(frames, robot.link_frames(q))
        # the tip: the core's analytic Jacobian
        assert np.allclose(cols[:, -1].T, robot.jacobian(q)[:3], atol=1e-9, rtol=1e-7)
        # every origin: finite differences with a different step
        h = 1e-7
        for j in range(7):
            dq = np.zeros(7)
            dq[j] = h
            fd = (robot.link_frames(q + dq)[TOOL_FRAME:, :3, 3]
                  - robot.link_frames(q - dq)[TOOL_FRAME:, :3, 3]) / (2 * h)
            assert np.allclose(cols[j], fd, atol=1e-7)


def test_snake_rows_and_shaft_jacobian(robot):
    pts = ChainPoints(robot)
    rng = np.random.default_rng(5)
    for q in _configs(robot, 3, seed=1):
        frames, cols = pts.frames_and_columns(q)
        idx = [0, 7, pts.tip_index]
        g = rng.normal(size=(3, 3))
        rows = pts.snake_rows(cols, idx, g)
        for k, i in enumerate(idx):
            assert np.allclose(rows[k], g[k] @ cols[:, i + 1].T)
        # a point on the shaft line (beyond S0, not a frame origin): rigid body velocity
        o, s = frames[TOOL_FRAME, :3, 3], frames[SNAKE_BASE_FRAME, :3, 3]
        p = o + 0.7 * (s - o)
        J = pts.shaft_jacobian(frames, cols, p)
        h = 1e-7
        for j in range(7):
            dq = np.zeros(7)
            dq[j] = h
            fp, fm = robot.link_frames(q + dq), robot.link_frames(q - dq)
            pp = fp[TOOL_FRAME, :3, 3] + 0.7 * (fp[SNAKE_BASE_FRAME, :3, 3] - fp[TOOL_FRAME, :3, 3])
            pm = fm[TOOL_FRAME, :3, 3] + 0.7 * (fm[SNAKE_BASE_FRAME, :3, 3] - fm[TOOL_FRAME, :3, 3])
            assert np.allclose(J[:, j], (pp - pm) / (2 * h), atol=1e-7)
        assert np.allclose(J[:, 5:], 0.0, atol=1e-12)  # the snake does not move the shaft
