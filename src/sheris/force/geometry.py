"""Where the forces act relative to the sensing segments, per configuration, batched.

The sensor needs, for each sample, the tip frame T seen from the snake base S (it depends only
on the snake's bend), the orientation of S in the base frame, and ``dist``: how far the snake
base has passed the trocar along the shaft (``Robot.to_eye``), so the sclera touches the shaft
``dist`` proximal of S. Segment j sits ``a_j`` proximal of S, so the tip frame seen from
segment j has the orientation of ``R_ST`` and the origin ``p_TS + a_j z``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..kinematics import checks
from ..geometry.arrays import frozen_array as _frozen

SNAKE_BASE = "snake_base"


@dataclass(frozen=True)
class ShaftGeometry:
    """Per-sample geometry of the instrument (leading dimension N, or 1 for all samples).

    Attributes:
        tip_in_snake_base: (N, 3) m, the tool tip in frame S.
        R_snake_base_tip: (N, 3, 3) orientation of T in S.
        R_base_snake_base: (N, 3, 3) orientation of S (and S0) in B.
        snake_base_in_base: (N, 3) m, origin of S in B.
        dist: (N,) m, how far the snake base has passed the trocar point along the shaft; the
            sclera contact (the shaft point nearest the trocar) lies ``dist`` proximal of S.
    """

    tip_in_snake_base: np.ndarray
    R_snake_base_tip: np.ndarray
    R_base_snake_base: np.ndarray
    snake_base_in_base: np.ndarray
    dist: np.ndarray

    def __len__(self) -> int:
        return len(self.dist)

    @property
    def shaft_axis_in_base(self) -> np.ndarray:
        """(N, 3) z of S in B: the shaft direction toward the tip."""
        return self.R_base_snake_base[:, :, 2]

    @property
    def tip_in_base(self) -> np.ndarray:
        return self.snake_base_in_base + np.einsum("nij,nj->ni", self.R_base_snake_base,
                                                   self.tip_in_snake_base)

    def point_on_shaft_in_base(self, proximal) -> np.ndarray:
        """(N, 3) the shaft points ``proximal`` (m, (N,) or scalar) proximal of S, in B."""
        return self.snake_base_in_base - np.asarray(proximal, dtype=float)[..., None] \
            * self.shaft_axis_in_base

    @classmethod
    def straight(cls, snake_length: float, dist) -> ShaftGeometry:
        """A straight snake with S = B (a calibration rig): the tip ``snake_length`` (m) along
        z, the contact ``dist`` (m, scalar or (N,)) proximal of S."""
        dist = np.atleast_1d(np.asarray(dist, dtype=float))
        n = len(dist)
        tip = np.zeros((n, 3))
        tip[:, 2] = snake_length
        eye = np.broadcast_to(np.eye(3), (n, 3, 3))
        return cls(_frozen(tip), _frozen(eye), _frozen(eye), _frozen(np.zeros((n, 3))),
                   _frozen(dist))


class ShaftKinematics:
    """Batched :class:`ShaftGeometry` from joint configurations, through the C++ core.

    ``T_ST`` depends only on the snake's two joints, so it is the tip pose of the robot with
    SHER's joints at zero, seen from that configuration's (constant) snake base.
    """

    def __init__(self, robot):
        self.robot = robot
        frames = robot.link_frames(np.zeros(7))
        S0 = frames[robot.frame_names.index(SNAKE_BASE)]
        self._R0_t = np.ascontiguousarray(S0[:3, :3].T)  # the snake base at q = 0, inverted
        self._p0 = S0[:3, 3].copy()
        self._trocar = np.array(robot.eye.instrument_trocar_in_base, dtype=float)

    def geometry(self, q) -> ShaftGeometry:
        """Geometry for q (7,) (N = 1) or (N, 7) (m, rad)."""
        q = np.asarray(q, dtype=float)
        if q.ndim == 1:
            q = checks.vector("q", q, 7)[None, :]
        else:
            q = checks.batch("q", q, 7)
        T_base_tip = self.robot.forward_batch(q)
        q_snake = np.zeros_like(q)
        q_snake[:, 5:] = q[:, 5:]
        T_zero = self.robot.forward_batch(q_snake)  # T_BS(0) T_ST(q6, q7)
        R_st = self._R0_t @ T_zero[:, :3, :3]
        p_ts = (T_zero[:, :3, 3] - self._p0) @ self._R0_t.T
        R_bs = T_base_tip[:, :3, :3] @ np.swapaxes(R_st, 1, 2)
        p_s = T_base_tip[:, :3, 3] - np.einsum("nij,nj->ni", R_bs, p_ts)
        dist = np.einsum("ni,ni->n", R_bs[:, :, 2], p_s - self._trocar)
        return ShaftGeometry(_frozen(p_ts), _frozen(R_st), _frozen(R_bs), _frozen(p_s),
                             _frozen(dist))
