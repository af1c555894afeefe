"""Where the forces act relative to the sensing segments, per configuration, batched.

The sensor needs, for each sample, the tip frame T seen from the snake base S (it depends only
on the snake's bend), the orientation of S in the base frame, and ``dist``: how far the snake
base has passed the trocar along the shaft (``Robot.to_eye``), so the sclera touches the shaft
``dist`` proximal of S. Segment j sits ``a_j`` proximal of S, so the tip frame seen from
segment j has the orientation of ``R_ST`` and the origin ``p_TS + a_j z``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, NamedTuple, Sequence

import numpy as np

from .. import _core
from ..geometry.arrays import frozen_array as _frozen
from ..kinematics import checks
from .ops import columns, matmul3, matmul3_bt, matvec3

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


class Columns(NamedTuple):
    """:class:`ShaftGeometry` component-major, for the math of :mod:`sheris.force.ops`: each
    number a float (one configuration) or an (N,) array; ``p[i]``, ``R_st[i][j]``..."""

    p: Sequence        #: tip in S (3)
    R_st: Sequence     #: orientation of T in S (3x3)
    R_bs: Sequence     #: orientation of S in B (3x3)
    s: Sequence        #: origin of S in B (3)
    dist: Any          #: trocar to S along the shaft

    @classmethod
    def of(cls, g: ShaftGeometry) -> Columns:
        """The columns of a geometry; floats when it has one row."""
        if len(g) == 1:
            return cls(g.tip_in_snake_base[0].tolist(), g.R_snake_base_tip[0].tolist(),
                       g.R_base_snake_base[0].tolist(), g.snake_base_in_base[0].tolist(),
                       float(g.dist[0]))
        return cls(columns(g.tip_in_snake_base), columns(g.R_snake_base_tip),
                   columns(g.R_base_snake_base), columns(g.snake_base_in_base), g.dist)

    def geometry(self) -> ShaftGeometry:
        """Back to rows: a read-only :class:`ShaftGeometry`."""
        return ShaftGeometry(_rows(self.p, 1), _rows(self.R_st, 2), _rows(self.R_bs, 2),
                             _rows(self.s, 1), _rows(self.dist, 0))


def _rows(c, ndim: int) -> np.ndarray:
    a = np.array(c, dtype=float)
    if a.ndim == ndim:  # floats: one configuration
        a = a[..., None]
    return _frozen(np.moveaxis(a, -1, 0))


def shaft_columns(R_base_tip, tip_in_base, R_zero, tip_zero, R0_t, p0, trocar) -> Columns:
    """The geometry from the tip pose (``R_base_tip``, ``tip_in_base``) and the tip pose with
    SHER's joints at zero (``R_zero``, ``tip_zero``), given the snake base at q = 0 (``R0_t``
    its rotation transposed, ``p0`` its origin) and the trocar, all in B."""
    R_st = matmul3(R0_t, R_zero)
    p = matvec3(R0_t, (tip_zero[0] - p0[0], tip_zero[1] - p0[1], tip_zero[2] - p0[2]))
    R_bs = matmul3_bt(R_base_tip, R_st)
    Rp = matvec3(R_bs, p)
    s = (tip_in_base[0] - Rp[0], tip_in_base[1] - Rp[1], tip_in_base[2] - Rp[2])
    dist = R_bs[0][2] * (s[0] - trocar[0]) + R_bs[1][2] * (s[1] - trocar[1]) \
        + R_bs[2][2] * (s[2] - trocar[2])
    return Columns(p, R_st, R_bs, s, dist)


class ShaftKinematics:
    """:class:`ShaftGeometry` from joint configurations, through the C++ core: one batched
    forward-kinematics call gives both poses a configuration needs.

    ``T_ST`` depends only on the snake's two joints, so it is the tip pose of the robot with
    SHER's joints at zero, seen from that configuration's (constant) snake base.
    """

    def __init__(self, robot):
        self.robot = robot
        self._model = robot.model
        frames = robot.link_frames(np.zeros(7))
        S0 = frames[robot.frame_names.index(SNAKE_BASE)]
        self._R0_t = S0[:3, :3].T.tolist()  # the snake base at q = 0, inverted
        self._p0 = S0[:3, 3].tolist()
        self._trocar = np.asarray(robot.eye.instrument_trocar_in_base, dtype=float).tolist()

    def _poses(self, q: np.ndarray) -> np.ndarray:
        """(2N, 4, 4): the tip poses at q (N, 7), then at q with SHER's joints at zero. q is
        checked already: the core directly (``Robot.forward_batch`` would check it again)."""
        n = len(q)
        both = np.zeros((2 * n, 7))
        both[:n] = q
        both[n:, 5:] = q[:, 5:]
        return _core.forward_batch(self._model, both)

    def columns(self, q: np.ndarray) -> Columns:
        """Array columns for a checked q (N, 7)."""
        T = self._poses(q)
        n = len(q)
        R, p = columns(T[:, :3, :3]), columns(T[:, :3, 3])
        return shaft_columns(R[..., :n], p[:, :n], R[..., n:], p[:, n:], self._R0_t,
                             self._p0, self._trocar)

    def columns_one(self, q: np.ndarray) -> Columns:
        """Float columns for one checked q (7,)."""
        T = self._poses(q[None])
        R, p = T[:, :3, :3].tolist(), T[:, :3, 3].tolist()
        return shaft_columns(R[0], p[0], R[1], p[1], self._R0_t, self._p0, self._trocar)

    def geometry(self, q) -> ShaftGeometry:
        """Geometry for q (7,) (N = 1) or (N, 7) (m, rad)."""
        q = np.asarray(q, dtype=float)
        if q.ndim == 1:
            return self.columns_one(checks.vector("q", q, 7)).geometry()
        return self.columns(checks.batch("q", q, 7)).geometry()
