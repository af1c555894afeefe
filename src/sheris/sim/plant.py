"""``Plant``: what stands between the controller and the simulated robot on a real one.

Command path, per physics step: the commanded joint velocities arrive ``latency`` late, the
low-level controller samples them at ``hold_rate`` (zero-order hold), each axis follows its
sample through a second-order velocity loop (bandwidth, damping) saturated in speed and
acceleration, the stages lose speed to friction (stick-slip band, Coulomb, viscous), and the
snake's motors bend the snake through the cables' backlash and hysteresis
(:mod:`sheris.sim.plant_snake`). The result is the velocity handed to MuJoCo's actuators.

Measurement path, when the controller reads the state: the joints as MuJoCo has them (the
snake at its two motors: MuJoCo's bend plus the cables' gap, not at its bend),
``measurement_delay`` late, plus noise, quantised to the encoders' counts; the tip pose then
follows from the measured joints (the robot knows no better).

With :class:`PlantParams` all off, every stage is a pass-through; ``SimOptions.plant = None``
(the ideal plant) does not use this module at all.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np

from ..model.fields import ParameterError
from .plant_params import STAGES, PlantParams
from .plant_snake import Hysteresis

SNAKE = slice(5, 7)


def whole_steps(field: str, seconds: float, timestep: float) -> int:
    """``seconds`` as a whole number of timesteps; ``ParameterError`` naming ``field``."""
    steps = seconds / timestep
    n = round(steps)
    if abs(steps - n) > 1e-6 * max(1.0, steps):
        raise ParameterError(field, f"must be a whole number of timesteps ({timestep!r} s)",
                             seconds)
    return n


def _matmul3(X: list, Y: list) -> list:
    return [[sum(X[i][k] * Y[k][j] for k in range(3)) for j in range(3)] for i in range(3)]


def _expm3(M: list) -> list:
    """The matrix exponential of a 3x3 (nested lists): scaling and squaring around a Taylor
    series, on Python floats. (scipy's expm woke BLAS threads that then spun beside the
    simulation for the rest of the run, halving its speed on a 2-core host.)"""
    norm = max(sum(abs(x) for x in row) for row in M)
    squarings = max(0, math.ceil(math.log2(norm / 0.25))) if norm > 0.25 else 0
    scale = 0.5 ** squarings
    A = [[x * scale for x in row] for row in M]
    E = [[float(i == j) for j in range(3)] for i in range(3)]
    term = [row[:] for row in E]
    for n in range(1, 25):  # |A| <= 1/4: the 25th term is below 1e-30
        term = [[x / n for x in row] for row in _matmul3(term, A)]
        E = [[e + t for e, t in zip(er, tr)] for er, tr in zip(E, term)]
    for _ in range(squarings):
        E = _matmul3(E, E)
    return E


def second_order_zoh(bandwidth, damping, timestep: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact discretisation (input held over a step) of ``v'' = w² (u - v) - 2 zeta w v'``,
    ``w = 2 pi bandwidth``, per axis: ``A`` (n, 2, 2) and ``B`` (n, 2) on the state (v, v')."""
    A, B = [], []
    for f, z in zip(bandwidth, damping):
        w = 2.0 * math.pi * f
        E = _expm3([[0.0, timestep, 0.0],
                    [-w * w * timestep, -2.0 * z * w * timestep, w * w * timestep],
                    [0.0, 0.0, 0.0]])
        A.append([E[0][:2], E[1][:2]])
        B.append([E[0][2], E[1][2]])
    return np.array(A), np.array(B)


class Plant:
    """The realistic plant of one simulation (``params``, ``robot``'s limits, ``timestep`` s).
    ``ParameterError`` for times that are not whole numbers of timesteps."""

    def __init__(self, params: PlantParams, robot, timestep: float):
        if not isinstance(params, PlantParams):
            raise ValueError(f"plant: expected PlantParams (got {type(params).__name__})")
        self.params = params
        self._dt = timestep
        self._latency = whole_steps("plant.latency", params.latency, timestep)
        self._delay = whole_steps("plant.measurement_delay", params.measurement_delay, timestep)
        self._hold = 1
        if params.hold_rate is not None:
            rate = params.hold_rate
            if rate * timestep > 1.0 + 1e-9:
                raise ParameterError("plant.hold_rate", f"must be <= 1/timestep "
                                     f"({1.0 / timestep!r} Hz)", rate)
            try:
                self._hold = whole_steps("plant.hold_rate", 1.0 / rate, timestep)
            except ParameterError:
                raise ParameterError("plant.hold_rate", f"1/rate must be a whole number of "
                                     f"timesteps ({timestep!r} s)", rate) from None
        self._vmax = np.asarray(robot.velocity_limit, dtype=float)
        self._vmax_snake = self._vmax[5:7].tolist()
        self._amax = np.array([lim.acceleration for lim in robot.params.limits])
        a = params.actuators
        if a is not None:
            A, B = second_order_zoh(a.bandwidth, a.damping, timestep)
            self._coefficients = list(zip(*[c.tolist() for c in (
                A[:, 0, 0], A[:, 0, 1], B[:, 0], A[:, 1, 0], A[:, 1, 1], B[:, 1],
                self._amax * timestep, self._vmax, self._amax)]))
        f = params.friction
        if f is not None:
            self._friction_terms = [(b, c, 1.0 - v) for b, c, v in
                                    zip(f.breakaway, f.coulomb, f.viscous)]
        e = params.encoders
        self._count = np.array(e.steps) if e is not None else None
        self._noise = np.array(params.noise_std) if params.noise_std is not None else None
        self._snake = Hysteresis(params.snake) if params.snake is not None else None
        self._compliance = params.snake.compliance if params.snake is not None else 0.0
        self.reset(np.zeros(7), np.zeros(7), np.random.default_rng(0))

    def reset(self, q, qd, rng: np.random.Generator) -> None:
        """At rest at ``q`` (7,): no command pending, the plays relaxed, ``rng`` for the noise."""
        self._rng = rng
        self._pending: deque = deque()
        # The per-step state is in plain floats: for 7 numbers, Python's arithmetic is several
        # times faster than numpy's calls (the plant must keep the scene >= 20x real time).
        self._arrived = [0.0] * 7       # the latest command out of the latency
        self._held = [0.0] * 7          # the low-level controller's sample of it
        self._v = [0.0] * 7
        self._a = [0.0] * 7
        self._stuck = [True] * STAGES
        self._motor = [float(q[5]), float(q[6])]
        if self._snake is not None:
            self._snake.reset(self._motor)
        self._bend = list(self._motor)
        #: The cables' gap, motor - bend (2,) (rad), after the latest step: what the motors'
        #: encoders read beyond the bend MuJoCo has.
        self.gap = [0.0, 0.0]
        self._gap_rate = [0.0, 0.0]
        self._steps = 0
        rest = (np.asarray(q, dtype=float).tolist(), [0.0] * 7, self.gap, self._gap_rate)
        self._history = [rest] * (self._delay + 1)

    @property
    def motor(self) -> np.ndarray:
        """The snake's motor angles (yaw, pitch) (rad): the side the encoders see."""
        return np.array(self._motor)

    def command(self, qd) -> None:
        """A new velocity command (7,) (m/s, rad/s), arriving ``latency`` from now."""
        self._pending.append((self._steps + self._latency, [float(x) for x in qd]))

    def drive(self, q, qd, load=None) -> list:
        """One physics step from the true joints ``q``, ``qd`` (7,): the actuator velocities
        (7,) (m/s, rad/s) for MuJoCo during it. ``load`` (2,) (N m): the tip load's torque on
        the two bend joints (with ``SnakeActuation.stiffness`` the bend yields to it)."""
        k = self._steps
        if self._delay:
            self._record(k, q, qd)
        pending = self._pending
        while pending and pending[0][0] <= k:
            self._arrived = pending.popleft()[1]
        if k % self._hold == 0:
            self._held = self._arrived
        v = self._actuate(self._held) if self.params.actuators is not None else self._held
        self._v = v
        out = list(v)
        if self.params.friction is not None:
            self._friction(v, out)
        # The snake: the motor turns by v; the joint MuJoCo bends is the real bend.
        dt = self._dt
        motor = [self._motor[0] + v[5] * dt, self._motor[1] + v[6] * dt]
        self._motor = motor
        bend = self._snake.update_floats(motor) if self._snake is not None else motor
        if self._compliance and load is not None:  # the tip load bends the snake further
            bend = [bend[0] + self._compliance * float(load[0]),
                    bend[1] + self._compliance * float(load[1])]
        # MuJoCo's joint follows the bend at most at its speed limit (its ctrlrange): a sudden
        # yield to the tip load reaches it over a few steps, none of it lost.
        handed = self._bend
        for i in (0, 1):
            rate = (bend[i] - handed[i]) / dt
            vmax = self._vmax_snake[i]
            if rate > vmax:
                rate = vmax
            elif rate < -vmax:
                rate = -vmax
            out[5 + i] = rate
        bend = [handed[0] + out[5] * dt, handed[1] + out[6] * dt]
        self._bend = bend
        # What the motors' encoders read beyond the bend MuJoCo has (MuJoCo's velocity loop
        # lags motor and bend alike): the cables' gap, and its rate.
        self.gap = [motor[0] - bend[0], motor[1] - bend[1]]
        self._gap_rate = [v[5] - out[5], v[6] - out[6]]
        self._steps = k + 1
        return out

    def _actuate(self, u: list) -> list:
        v_new, a_new = [], []
        for v, a, ui, (a00, a01, b0, a10, a11, b1, dv, vmax, amax) in zip(
                self._v, self._a, u, self._coefficients):
            vn = a00 * v + a01 * a + b0 * ui
            an = a10 * v + a11 * a + b1 * ui
            # The acceleration bounds the speed change in a step; then the speed limit.
            # (Comparisons, not min/max calls: this runs 7 times a physics step.)
            if vn > v + dv:
                vn = v + dv
            elif vn < v - dv:
                vn = v - dv
            if vn > vmax:
                vn = vmax
            elif vn < -vmax:
                vn = -vmax
            if an > amax:
                an = amax
            elif an < -amax:
                an = -amax
            v_new.append(vn)
            a_new.append(an)
        self._a = a_new
        return v_new

    def _friction(self, v: list, out: list) -> None:
        stuck = self._stuck
        for i, (breakaway, coulomb, keep) in enumerate(self._friction_terms):
            speed = abs(v[i])
            stuck[i] = speed <= breakaway if stuck[i] else speed < coulomb
            if stuck[i] or speed <= coulomb:
                out[i] = 0.0
            else:
                moving = (speed - coulomb) * keep
                out[i] = moving if v[i] > 0.0 else -moving

    def _record(self, k: int, q, qd) -> None:
        """Keep what the sensors see at step ``k``: the joints, the snake at its motors."""
        self._history[k % len(self._history)] = (q.tolist(), qd.tolist(), self.gap,
                                                  self._gap_rate)

    def measure(self, q, qd) -> tuple[np.ndarray, np.ndarray]:
        """The measured joints and velocities (7,) now, given the true ``q``, ``qd``."""
        if self._delay:
            q, qd, gap, gap_rate = self._history[(self._steps - self._delay) % len(self._history)]
        else:
            gap, gap_rate = self.gap, self._gap_rate
        q_seen, qd_seen = np.array(q, dtype=float), np.array(qd, dtype=float)
        q_seen[5:7] += gap
        qd_seen[5:7] += gap_rate
        if self._noise is not None:
            q_seen += self._noise * self._rng.standard_normal(7)
        if self._count is not None:
            q_seen = np.round(q_seen / self._count) * self._count
        return q_seen, qd_seen
