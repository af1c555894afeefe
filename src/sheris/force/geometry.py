"""Where the forces act relative to the sensing segments, per configuration, batched.

The sensor needs, for each sample, the tip frame T seen from the snake base S (it depends only
on the snake's bend), the orientation of S in the base frame, and ``dist``: how far the snake
base has passed the trocar along the shaft (``Robot.to_eye``), so the sclera touches the shaft
``dist`` proximal of S. Segment j sits ``a_j`` proximal of S, so the tip frame seen from
segment j has the orientation of ``R_ST`` and the origin ``p_TS + a_j z``.

:class:`ShaftGeometry` holds it as rows (N, ...); :class:`Columns` component-major, floats for
one configuration or arrays, for the math of :mod:`sheris.force.ops`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, NamedTuple, Sequence

import numpy as np

from .. import _core
from ..geometry.arrays import frozen_array as _frozen
from ..kinematics import checks
from .ops import columns, matmul3_bt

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

    @property
    def is_one(self) -> bool:
        """Whether the numbers are floats (one configuration)."""
        return isinstance(self.dist, float)

    def arrays(self) -> Columns:
        """The same with (1,) arrays in place of floats: numpy's inf/NaN semantics (a float
        division by zero raises) for one configuration used against many samples."""
        if not self.is_one:
            return self
        return Columns(*(np.array(v, dtype=float)[..., None] for v in self))

    def geometry(self) -> ShaftGeometry:
        """Back to rows: a read-only :class:`ShaftGeometry`."""
        if self.is_one:  # one read-only buffer, handed out as views
            (r0, r1, r2), (u0, u1, u2) = self.R_st, self.R_bs
            b = np.array((*self.p, *r0, *r1, *r2, *u0, *u1, *u2, *self.s, self.dist))
            b.setflags(write=False)
            return ShaftGeometry(b[None, 0:3], b[3:12].reshape(1, 3, 3),
                                 b[12:21].reshape(1, 3, 3), b[None, 21:24], b[24:25])
        return ShaftGeometry(*(_frozen(np.moveaxis(np.asarray(v), -1, 0)) for v in self))


def shaft_columns(T_base_tip, T_zero, R0_t, p0, trocar) -> Columns:
    """The geometry from the tip pose ``T_base_tip`` and the tip pose with SHER's joints at
    zero ``T_zero`` (their rows 0-2, ``T[i][j]`` for j = 0..3), given the snake base at q = 0
    (``R0_t`` its rotation transposed, ``p0`` its origin) and the trocar, all in B. Products
    written out, summed in index order."""
    (t00, t01, t02, t03), (t10, t11, t12, t13), (t20, t21, t22, t23) = T_base_tip[:3]
    (z00, z01, z02, z03), (z10, z11, z12, z13), (z20, z21, z22, z23) = T_zero[:3]
    (a00, a01, a02), (a10, a11, a12), (a20, a21, a22) = R0_t
    # R_ST = R0ᵀ R_zero; p_TS = R0ᵀ (p_zero - p0)
    R_st = ((a00 * z00 + a01 * z10 + a02 * z20, a00 * z01 + a01 * z11 + a02 * z21,
             a00 * z02 + a01 * z12 + a02 * z22),
            (a10 * z00 + a11 * z10 + a12 * z20, a10 * z01 + a11 * z11 + a12 * z21,
             a10 * z02 + a11 * z12 + a12 * z22),
            (a20 * z00 + a21 * z10 + a22 * z20, a20 * z01 + a21 * z11 + a22 * z21,
             a20 * z02 + a21 * z12 + a22 * z22))
    d0, d1, d2 = z03 - p0[0], z13 - p0[1], z23 - p0[2]
    p = (a00 * d0 + a01 * d1 + a02 * d2, a10 * d0 + a11 * d1 + a12 * d2,
         a20 * d0 + a21 * d1 + a22 * d2)
    # R_BS = R_BT R_STᵀ; p_S = p_T - R_BS p_TS
    R_bs = matmul3_bt(((t00, t01, t02), (t10, t11, t12), (t20, t21, t22)), R_st)
    (b00, b01, b02), (b10, b11, b12), (b20, b21, b22) = R_bs
    p0_, p1_, p2_ = p
    s = (t03 - (b00 * p0_ + b01 * p1_ + b02 * p2_), t13 - (b10 * p0_ + b11 * p1_ + b12 * p2_),
         t23 - (b20 * p0_ + b21 * p1_ + b22 * p2_))
    dist = b02 * (s[0] - trocar[0]) + b12 * (s[1] - trocar[1]) + b22 * (s[2] - trocar[2])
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
        n = len(q)
        T = columns(self._poses(q)[:, :3])  # (3, 4, 2N)
        return shaft_columns(T[..., :n], T[..., n:], self._R0_t, self._p0, self._trocar)

    def columns_one(self, q: np.ndarray) -> Columns:
        """Float columns for one checked q (7,)."""
        both = np.zeros((2, 7))
        both[0] = q
        both[1, 5:] = q[5:]
        T, Z = _core.forward_batch(self._model, both).tolist()
        return shaft_columns(T, Z, self._R0_t, self._p0, self._trocar)

    def geometry(self, q) -> ShaftGeometry:
        """Geometry for q (7,) (N = 1) or (N, 7) (m, rad)."""
        q = checks.array("q", q, "7 numbers or an (N, 7) array")
        if q.ndim == 1:
            return self.columns_one(checks.vector("q", q, 7)).geometry()
        q = checks.batch("q", q, 7)
        return (self.columns_one(q[0]) if len(q) == 1 else self.columns(q)).geometry()
