"""The I²RIS cable actuation: the bend follows the motor through backlash and hysteresis.

Model (per DoF, rad): the cables' backlash is a play operator of half-width ``c`` on the motor
angle, ``b = play_c(motor)``; the bend is a Prandtl–Ishlinskii operator on it,
``bend = w0 b + sum_i w_i play_{r_i}(b)``. Every play operator is rate independent (its output
depends on the order of the input's values, not on their timing) and monotone, so with
``w0 > 0, w_i >= 0`` the model is invertible along any monotone move (:meth:`inverse`): the
compensator's feedforward. :func:`identify` fits ``c, w0, w_i`` (thresholds given) to a record of
motor angles and measured bends with scipy (a bounded scalar search on ``c``, a bounded linear
least squares for the weights, which the output is linear in).
"""

from __future__ import annotations

import numpy as np

from .plant_params import SnakeActuation


class Hysteresis:
    """Backlash + Prandtl–Ishlinskii on ``channels`` DoF (yaw, pitch); angles in rad."""

    def __init__(self, params: SnakeActuation, channels: int = 2):
        self.params = params
        self._c = float(params.backlash)
        self._w0 = float(params.linear_weight)
        self._r = np.asarray(params.thresholds, dtype=float)
        self._w = np.asarray(params.weights, dtype=float)
        self._channels = channels
        self._plays = list(zip(self._r.tolist(), self._w.tolist()))
        self.reset(np.zeros(channels))

    def reset(self, motor) -> None:
        """Relaxed at ``motor`` (channels,): every play centred on it."""
        # State in plain floats (the plant updates it every physics step; see update_floats).
        self._bs = [float(m) for m in motor]
        self._ps = [[b] * len(self._r) for b in self._bs]

    @property
    def _b(self) -> np.ndarray:
        return np.array(self._bs)

    @property
    def _p(self) -> np.ndarray:
        return np.array(self._ps).reshape(self._channels, len(self._r))

    def update_floats(self, motor) -> list:
        """:meth:`update` on a list of floats, returning a list (the plant's per-step path)."""
        c, w0, plays = self._c, self._w0, self._plays
        out = []
        for k, m in enumerate(motor):
            b = self._bs[k]  # comparisons, not min/max calls: every physics step
            if b < m - c:
                b = m - c
            elif b > m + c:
                b = m + c
            self._bs[k] = b
            p = self._ps[k]
            y = w0 * b
            for i, (r, w) in enumerate(plays):
                pi = p[i]
                if pi < b - r:
                    pi = p[i] = b - r
                elif pi > b + r:
                    pi = p[i] = b + r
                y += w * pi
            out.append(y)
        return out

    def update(self, motor) -> np.ndarray:
        """Move the motor to ``motor`` (channels,) (rad); returns the bend (rad)."""
        return np.array(self.update_floats([float(m) for m in motor]))

    @property
    def bend(self) -> np.ndarray:
        """The bend of the current state (rad)."""
        return np.array(self.bend_floats())

    def bend_floats(self) -> list:
        """:attr:`bend` as a list of floats (the compensator's per-cycle path)."""
        w0, w = self._w0, self._plays
        return [w0 * b + sum(wi * pi for (_, wi), pi in zip(w, p))
                for b, p in zip(self._bs, self._ps)]

    def inverse(self, bend, motor) -> np.ndarray:
        """The motor angles (channels,) that bring the bend to ``bend`` from the current state
        with the motor now at ``motor``, by one monotone move (no state change)."""
        return np.array(self.inverse_floats([float(x) for x in bend],
                                            [float(m) for m in motor]))

    def inverse_floats(self, bend: list, motor: list) -> list:
        """:meth:`inverse` on lists of floats."""
        out = list(motor)
        now = self.bend_floats()
        for k in range(self._channels):
            b, p = self._bs[k], self._ps[k]
            if bend[k] > now[k]:
                out[k] = self._up(bend[k], b, p, self._c)
            elif bend[k] < now[k]:
                out[k] = -self._up(-bend[k], -b, [-x for x in p], self._c)
        return out

    def _up(self, target: float, b: float, p: list, c: float) -> float:
        """The motor angle that raises the bend to ``target``: the output of b' >= b is
        ``w0 b' + sum w_i max(p_i, b' - r_i)``, piecewise linear; then motor = b' + c."""
        plays = self._plays
        knees = [pi + r for pi, (r, _) in zip(p, plays)]  # where play i starts to move
        x = b
        y = self._w0 * b + sum(wi * pi for (_, wi), pi in zip(plays, p))
        slope = self._w0 + sum(wi for (_, wi), knee in zip(plays, knees) if knee <= b)
        for i in sorted(range(len(knees)), key=knees.__getitem__):
            if knees[i] <= b:
                continue
            y_knee = y + slope * (knees[i] - x)
            if y_knee >= target:
                break
            x, y = knees[i], y_knee
            slope += plays[i][1]
        return x + (target - y) / slope + c

    def run(self, motor) -> np.ndarray:
        """The bends (N, channels) of a motor sequence (N, channels) from the current state."""
        motor = np.asarray(motor, dtype=float)
        return np.array([self.update(m) for m in motor])


def _regressors(motor: np.ndarray, backlash: float, thresholds: np.ndarray) -> np.ndarray:
    """Columns [b, play_r1(b), ...] (N * channels, 1 + len(r)) of a motor record, relaxed at its
    first sample."""
    n, ch = motor.shape
    c = backlash
    b = motor[0].copy()
    p = np.repeat(b[:, None], len(thresholds), axis=1)
    out = np.empty((n, ch, 1 + len(thresholds)))
    for k in range(n):
        b = np.minimum(np.maximum(b, motor[k] - c), motor[k] + c)
        p = np.minimum(np.maximum(p, b[:, None] - thresholds), b[:, None] + thresholds)
        out[k, :, 0] = b
        out[k, :, 1:] = p
    return out.reshape(n * ch, -1)


def identify(motor, bend, thresholds, *, max_backlash: float = 0.1) -> SnakeActuation:
    """Fit backlash and weights to ``motor`` and measured ``bend`` (N, channels) (rad), the
    record starting at rest (relaxed) at its first sample. ``thresholds`` (rad, increasing) are
    the play operators' half-widths; ``max_backlash`` bounds the search (rad). ``ValueError`` for
    arrays that do not match or are not finite."""
    motor = np.asarray(motor, dtype=float)
    bend = np.asarray(bend, dtype=float)
    if motor.ndim == 1:
        motor, bend = motor[:, None], bend[:, None] if bend.ndim == 1 else bend
    if motor.shape != bend.shape or len(motor) < 10:
        raise ValueError(f"bend: expected the motor record's shape {motor.shape} with at least "
                         f"10 samples (got {bend.shape})")
    if not (np.all(np.isfinite(motor)) and np.all(np.isfinite(bend))):
        raise ValueError("motor, bend: must be finite")
    from scipy.optimize import lsq_linear, minimize_scalar  # here: seconds to import

    r = np.asarray(thresholds, dtype=float)
    y = bend.ravel()

    def fit(c: float):
        X = _regressors(motor, c, r)
        sol = lsq_linear(X, y, bounds=(np.r_[1e-6, np.zeros(len(r))], np.inf))
        return sol

    best = minimize_scalar(lambda c: fit(c).cost, bounds=(0.0, max_backlash), method="bounded",
                           options={"xatol": 1e-6})
    c = float(best.x)
    w = fit(c).x
    return SnakeActuation(backlash=c, linear_weight=float(w[0]), thresholds=tuple(r.tolist()),
                          weights=tuple(float(v) for v in w[1:]))


class SnakeCompensator:
    """The controller's inverse-model feedforward for the snake's cables.

    The simulation hands the controller the state with the snake at its *modelled bend*
    (:meth:`bend`: the model run on the measured motor angles) instead of the motor angles, so
    its kinematics place the tip where the snake really bends it and its own feedback closes
    the loop on that bend. Its snake velocities, meant for the bend, are turned into motor
    velocities (:meth:`motor_velocity`) through the model's inverse run on the commanded motor
    path (feedforward only: a loop closed on the measured
    motor at the control rate would fight the actuators' delay and lag), within the motor's
    position and speed limits. ``model``: the identified :class:`SnakeActuation`; ``robot``
    for the limits and the tip pose; ``period`` the control period (s)."""

    def __init__(self, model: SnakeActuation, robot, period: float):
        self._seen = Hysteresis(model)       # on the measured motor angles
        self._commanded = Hysteresis(model)  # on the commanded motor path
        self._robot = robot
        self._period = float(period)
        self._vmax = np.asarray(robot.velocity_limit[5:7], dtype=float).tolist()
        self._lower = np.asarray(robot.lower[5:7], dtype=float).tolist()
        self._upper = np.asarray(robot.upper[5:7], dtype=float).tolist()
        self._started = False
        self._motor = [0.0, 0.0]
        self._velocity = [0.0, 0.0]

    def reset(self) -> None:
        """Relax the model at the next measured motor angles (the plant at rest)."""
        self._started = False

    def bend(self, motor) -> list:
        """Advance the model to the measured ``motor`` (2,) angles; the modelled bend (rad)."""
        motor = [float(motor[0]), float(motor[1])]
        if not self._started:
            for h in (self._seen, self._commanded):
                h.reset(motor)
            self._motor = motor
            self._velocity = [0.0, 0.0]
            self._started = True
            return self._seen.bend_floats()
        return self._seen.update_floats(motor)

    def motor_velocity(self, bend_rate, elapsed: float) -> list:
        """The motor velocities (2,) (rad/s) that move the commanded bend at ``bend_rate``
        (rad/s), looking one period ahead; the commanded motor path first advances by the
        previous velocities over ``elapsed`` s (the time since the previous command)."""
        T = self._period
        lower, upper, vmax = self._lower, self._upper, self._vmax
        if elapsed > 0.0:
            self._motor = [min(max(m + v * elapsed, lo), hi) for m, v, lo, hi in
                           zip(self._motor, self._velocity, lower, upper)]
            self._commanded.update_floats(self._motor)
        target = [min(max(b + float(r) * T, lo), hi) for b, r, lo, hi in
                  zip(self._commanded.bend_floats(), bend_rate, lower, upper)]
        motor = [min(max(m, lo), hi) for m, lo, hi in
                 zip(self._commanded.inverse_floats(target, self._motor), lower, upper)]
        self._velocity = [min(max((m - m0) / T, -v), v) for m, m0, v in
                          zip(motor, self._motor, vmax)]
        return list(self._velocity)
