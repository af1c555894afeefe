"""The OMPL side of the planner: the eye-coordinate state space and its validity callbacks.

OMPL state ``u = (dist / length_scale, roll_rod, pitch_rod, pitch_snake, yaw_snake)``: a 5-D
``RealVectorStateSpace`` bounded by the joint limits and the dist range. Scaling dist makes
OMPL's Euclidean metric weigh 1 rad of rod rotation like ``length_scale`` metres of insertion.
"""

from __future__ import annotations

import contextlib

import numpy as np
import ompl.base as ob
import ompl.util as ou

from .motion import MotionChecker

DIMENSION = 5


@contextlib.contextmanager
def quiet_ompl(level=ou.LOG_WARN):
    """OMPL's informational messages off for the duration (its log level is global)."""
    previous = ou.getLogLevel()
    ou.setLogLevel(level)
    try:
        yield
    finally:
        ou.setLogLevel(previous)


def eye_bounds(motion: MotionChecker) -> tuple[np.ndarray, np.ndarray]:
    """Lower and upper bounds of the eye coordinates (5,) the planner samples (m, rad)."""
    robot = motion.checker.robot
    o = motion.options
    dist_max = 2.0 * robot.eye.radius if o.dist_max is None else o.dist_max
    # q_eye = (dist, roll = q4, tilt = q5, pitch_snake = q7, yaw_snake = q6)
    low = np.array([o.dist_min, robot.lower[3], robot.lower[4], robot.lower[6], robot.lower[5]])
    high = np.array([dist_max, robot.upper[3], robot.upper[4], robot.upper[6], robot.upper[5]])
    return low, high


class EyeSpace:
    """An OMPL ``SpaceInformation`` over eye coordinates whose state validity and motion
    validation are sheris' checks (the motion at the planner's resolution, in one batch).

    The callbacks handed to OMPL hold the conversion and the checker only, never this object or
    its ``si``: a reference from Python back to the C++ owner would be a cycle the garbage
    collector cannot see.
    """

    def __init__(self, motion: MotionChecker):
        self.motion = motion
        self.conv = _Conversion(motion)
        self.scale, self.low, self.high = self.conv.scale, self.conv.low, self.conv.high
        self.space = ob.RealVectorStateSpace(DIMENSION)
        bounds = ob.RealVectorBounds(DIMENSION)
        for k in range(DIMENSION):
            bounds.setLow(k, float(self.low[k] * self.scale[k]))
            bounds.setHigh(k, float(self.high[k] * self.scale[k]))
        self.space.setBounds(bounds)
        self.si = ob.SpaceInformation(self.space)
        conv = self.conv
        self.si.setStateValidityChecker(
            lambda state: bool(motion.checker.valid_eye(conv.from_state(state)[None, :])[0]))
        self.validator = _MotionValidator(self.si, motion, conv)
        self.si.setMotionValidator(self.validator)
        self.samplers: list[_PoolSampler] = []  # the ones OMPL allocated, for their counts
        with quiet_ompl():
            self.si.setup()

    # ---- conversions (eye coordinates in m, rad; states in OMPL units) -------------------
    def to_state(self, q_eye, state=None):
        return self.conv.to_state(self.space.allocState() if state is None else state, q_eye)

    def from_state(self, state) -> np.ndarray:
        return self.conv.from_state(state)

    def to_units(self, q_eye) -> np.ndarray:
        return np.asarray(q_eye, dtype=float) * self.scale

    def from_units(self, u) -> np.ndarray:
        return np.asarray(u, dtype=float) / self.scale

    def use_pool_sampler(self, rng: np.random.Generator, batch: int = 4096) -> None:
        """Make OMPL draw valid states from batches of uniform samples checked at once
        (rejection sampling, as OMPL's own uniform valid-state sampler does one by one)."""
        motion, conv, samplers = self.motion, self.conv, self.samplers

        def allocate(si):
            sampler = _PoolSampler(si, motion, conv, rng, batch)
            samplers.append(sampler)
            return sampler

        self.si.setValidStateSamplerAllocator(allocate)


class _Conversion:
    """Eye coordinates (m, rad) <-> OMPL states (dist scaled), and the sampling bounds."""

    def __init__(self, motion: MotionChecker):
        self.scale = np.array([1.0 / motion.options.length_scale, 1.0, 1.0, 1.0, 1.0])
        self.low, self.high = eye_bounds(motion)

    def to_state(self, state, q_eye):
        u = np.asarray(q_eye, dtype=float) * self.scale
        for k in range(DIMENSION):
            state[k] = float(u[k])
        return state

    def from_state(self, state) -> np.ndarray:
        return np.array([state[k] for k in range(DIMENSION)]) / self.scale


class _MotionValidator(ob.MotionValidator):
    """OMPL motion validation by sheris: the straight line in eye coordinates, at the
    planner's resolution, every node checked in one batch."""

    def __init__(self, si, motion: MotionChecker, conv: _Conversion):
        super().__init__(si)
        self._motion = motion
        self._conv = conv
        self.calls = 0

    def checkMotion(self, s1, s2, *last_valid):  # noqa: N802 (OMPL's name)
        self.calls += 1
        return self._motion.check_motion(self._conv.from_state(s1), self._conv.from_state(s2))


class _PoolSampler(ob.ValidStateSampler):
    def __init__(self, si, motion: MotionChecker, conv: _Conversion, rng, batch: int):
        super().__init__(si)
        self._motion = motion
        self._conv = conv
        self._rng = rng
        self._batch = batch
        self._pool = np.zeros((0, DIMENSION))
        self.drawn = 0  # uniform samples drawn, valid or not

    def sample(self, state) -> bool:
        while not len(self._pool):
            x = self._rng.uniform(self._conv.low, self._conv.high, (self._batch, DIMENSION))
            self.drawn += len(x)
            self._pool = x[self._motion.checker.valid_eye(x)][::-1]
        self._conv.to_state(state, self._pool[-1])
        self._pool = self._pool[:-1]
        return True

    def sampleNear(self, state, near, distance) -> bool:  # noqa: N802 (OMPL's name)
        """A valid state within ``distance`` (OMPL units, per coordinate) of ``near``."""
        centre = self._conv.from_state(near) * self._conv.scale
        u = centre + self._rng.uniform(-distance, distance, (self._batch // 16, DIMENSION))
        x = np.clip(u / self._conv.scale, self._conv.low, self._conv.high)
        ok = np.flatnonzero(self._motion.checker.valid_eye(x))
        if not len(ok):
            return False
        self._conv.to_state(state, x[ok[0]])
        return True
