"""Random samples of the reachable workspace inside the eye (for tests, benchmarks, studies)."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np


class ReachableSample(NamedTuple):
    """N reachable configurations: joints q (N, 7) (m, rad), eye coordinates q_eye (N, 5), tip
    positions in the eye frame (N, 3) (m) and tip directions (N, 3) (unit)."""

    q: np.ndarray
    q_eye: np.ndarray
    positions_in_eye: np.ndarray
    directions: np.ndarray


def random_reachable(robot, n: int, rng: np.random.Generator, *,
                     dist_range: tuple[float, float] = (0.0, 0.025)) -> ReachableSample:
    """n configurations with the shaft through the trocar: eye coordinates uniform within the
    joint limits and ``dist_range`` (m), kept when all 7 joints are within limits and the tip lies
    at least the eye's retina margin inside the sphere."""
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise ValueError(f"n: expected a whole number >= 1 (got {n!r})")
    lo, hi = robot.lower, robot.upper
    out_q, out_x = [], []
    while sum(len(a) for a in out_q) < n:
        m = 4 * n
        x = np.column_stack([rng.uniform(dist_range[0], dist_range[1], m),
                             rng.uniform(lo[3], hi[3], m), rng.uniform(lo[4], hi[4], m),
                             rng.uniform(lo[6], hi[6], m), rng.uniform(lo[5], hi[5], m)])
        q = robot.from_eye_batch(x)
        tips = robot.forward_batch(q)
        inside = robot.eye.depth_inside(tips[:, :3, 3]) >= robot.eye.retina_margin
        ok = np.all((q >= lo) & (q <= hi), axis=1) & inside
        out_q.append(q[ok])
        out_x.append(x[ok])
    q = np.concatenate(out_q)[:n]
    x = np.concatenate(out_x)[:n]
    tips = robot.forward_batch(q)
    return ReachableSample(q, x, robot.eye.to_eye(tips[:, :3, 3]),
                           np.ascontiguousarray(tips[:, :3, 2]))
