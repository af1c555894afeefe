"""Adversarial controller inputs shared by the tests and the benchmark: states that jump every
cycle, built from a fixed seed so that both see the same cycles.

Units: m, rad; targets in the eye frame E (as :class:`~sheris.control.TipTarget`).
"""

from __future__ import annotations

import numpy as np

from .target import TipTarget

#: Standard deviation of the random offsets of a jumping state, per joint (m for the stages,
#: rad for roll, tilt and the snake's yaw and pitch): the shaft near the trocar, the snake bent.
JUMP_SPREAD = np.array([2e-5, 2e-5, 2e-5, 0.05, 0.05, 0.3, 0.3])


def aimed(robot, point_in_eye, dist_extra: float = 0.0) -> np.ndarray:
    """Joints (7,) with the shaft aimed from the trocar at ``point_in_eye`` (m, eye frame), the
    snake straight, the tip ``dist_extra`` (m) short of the point (no IK needed)."""
    trocar = robot.eye.instrument_trocar_in_base
    v = robot.eye.to_base(np.asarray(point_in_eye, dtype=float)) - trocar
    u = v / np.linalg.norm(v)
    tilt = np.arcsin(u[1])
    roll = np.arctan2(-u[0], -u[2])
    dist = np.linalg.norm(v) - robot.params.snake.length - dist_extra
    return robot.from_eye(np.array([dist, roll, tilt, 0.0, 0.0]))


def jumping_cycles(robot, n: int, seed: int) -> list[tuple[np.ndarray, TipTarget]]:
    """``n`` random (q, target) pairs, every one a jump of the state: the shaft aimed through
    the trocar at a point within 8 mm of the eye's centre, offset by :data:`JUMP_SPREAD` (RCM
    errors, bent snakes), some up to 0.01 beyond the joint limits; the target anywhere within
    20 mm of the centre with a random direction."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        q = aimed(robot, rng.uniform(-0.008, 0.008, 3))
        q += rng.normal(size=7) * JUMP_SPREAD
        q = np.clip(q, robot.lower - 0.01, robot.upper + 0.01)
        out.append((q, TipTarget.make(rng.uniform(-0.02, 0.02, 3), rng.normal(size=3))))
    return out
