"""The constrained velocity controller: one small dense QP on the 7 joint velocities per cycle.

Decision variables: the joint speeds as fractions of their (scaled) limits, ``x = qd / v``,
and one slack per constraint group (``rcm``, ``retina``, ``lens``, ``light_pipe``).

    minimise  |J_v qd - v*|^2 + l^2 |P (J_w qd - w*)|^2        tip twist tracking (5 DoF)
              + w_rcm |J_e qd + k_rcm e|^2                       drive the RCM error back
              + lambda |x|^2 (+ snake posture, position task)    damping
              + rho . s                                          slack (exact penalty)
    subject to A qd - s_group <= b                               :mod:`.constraints`
               max(-v, eta_q (q_min + m - q)) <= qd <= min(v, eta_q (q_max - m - q)),  s >= 0

with v* = v_ff + K_p (p* - p) and w* = w_ff + K_d (d x d*), each saturated; P projects out the
tip's roll about its own axis (not controllable). Tracking residuals are in units of a
reference speed, so the QP is well scaled without the solver's equilibration.

The joint box (speeds and position limits) is never relaxed; the slacks make the QP always
feasible. A slack above the solver's noise means no command met every constraint: the cycle
is ``relaxed`` (the robot recovers as fast as the box allows), and the output names the groups.
If the solver fails the command is a safe stop (zero velocity). Whatever the solver returns is
checked against the robot's real limits before it leaves: a violation is an internal error that
latches a ``fault`` (zero velocity until :meth:`ControllerData.reset`), never a silent clamp.
"""

from __future__ import annotations

import math
import time
from typing import NamedTuple

import numpy as np

from .. import _core
from .config import ControllerConfig
from .constraints import GROUPS, ROW_GROUP, ROWS, Clearances, ConstraintModel
from .qp import DenseQP
from .target import TipTarget

#: Speed (m/s) that scales the QP's residuals to order one.
REFERENCE_SPEED = 1e-3
#: Slack (in units of REFERENCE_SPEED) above which a cycle counts as relaxed: well above the
#: solver's tolerance, far below any physical speed (1 nm/s).
RELAXED_SLACK = 1e-6

STATUSES = ("ok", "relaxed", "safe_stop", "fault")


class ControlOutput(NamedTuple):
    """One cycle's result.

    Attributes:
        qd: the joint velocity command (7,) in m/s and rad/s; always finite and within limits.
        status: ``ok``; ``relaxed`` (a constraint group could not be met, see ``relaxed``);
            ``safe_stop`` (the solver failed; qd is zero); ``fault`` (internal error; zero).
        relaxed: names of the relaxed constraint groups.
        slack: the slack of each group of :data:`~sheris.control.constraints.GROUPS` (m/s).
        clearances: the state's distances to every boundary (m).
        position_error: |p* - p| (m).
        direction_error: angle between the tip direction and the target's (rad; 0 without one).
        iterations: QP iterations.
        message: why a cycle was not ``ok``.
    """

    qd: np.ndarray
    status: str
    relaxed: tuple[str, ...]
    slack: np.ndarray
    clearances: Clearances
    position_error: float
    direction_error: float
    iterations: int
    message: str = ""


class ControllerData:
    """The mutable part of a controller (Model/Data split): the QP workspace with its warm
    start and the latched fault."""

    def __init__(self, controller: Controller):
        c = controller.config
        self.qp = DenseQP(7 + len(GROUPS), ROWS, c.solver_tolerance, c.solver_max_iterations)
        self.fault: str = ""

    def reset(self) -> None:
        """Clear a latched fault and the warm start."""
        self.fault = ""
        self.qp.reset()


class Controller:
    """The constrained velocity controller of a robot (immutable; state in ControllerData)."""

    def __init__(self, robot, config: ControllerConfig | None = None):
        config = ControllerConfig() if config is None else config
        if not isinstance(config, ControllerConfig):
            raise ValueError(f"config: expected a ControllerConfig (got {config!r})")
        self.robot = robot
        self.config = config
        self.constraints = ConstraintModel(robot, config)
        self._core = robot.model
        self.speed = config.speed_fraction * robot.velocity_limit  # the box's speeds
        span = robot.upper - robot.lower
        self.lower_soft = robot.lower + config.joint_margin * span
        self.upper_soft = robot.upper - config.joint_margin * span
        self.centre = np.array(robot.eye.centre_in_base)
        n = 7 + len(GROUPS)
        self._H = np.zeros((n, n))
        self._g = np.zeros(n)
        self._g[7:] = config.slack_weight
        self._C = np.zeros((ROWS, n))
        self._C[np.arange(ROWS), 7 + ROW_GROUP] = -1.0
        self._H[7:, 7:] = np.eye(len(GROUPS))  # strictly convex in the slacks
        self._lower = np.zeros(n)  # slacks >= 0
        self._upper = np.full(n, 1e6)
        self._M = np.zeros((8, 7))
        self._t = np.zeros(8)
        self._rs = 1.0 / REFERENCE_SPEED
        self._column_scale = self.speed * self._rs
        self._inv_speed = 1.0 / self.speed
        self._rcm_root = math.sqrt(config.rcm_weight)
        self._rcm_target = -config.rcm_gain * self._rcm_root
        self._damping = config.damping * np.eye(7)
        # posture (position task): weight |qd_snake + k q_snake|^2 in rad/s
        s = self.speed[5:7]
        self._posture_H = config.posture_weight * np.diag(s * s)
        self._posture_g = config.posture_weight * s * config.posture_gain

    def new_data(self) -> ControllerData:
        """A fresh workspace for this controller."""
        return ControllerData(self)

    # ---- the joint box --------------------------------------------------------------------
    def velocity_bounds(self, q) -> tuple[np.ndarray, np.ndarray]:
        """The joint speed box at q (m/s, rad/s): the speed limits, tightened near the position
        limits by a vector-field inequality (joint_eta) that keeps ``joint_margin`` clear; where
        q is already past a margin it demands a recovery. Never empty."""
        c = self.config
        lo = np.maximum(-self.speed, c.joint_eta * (self.lower_soft - q))
        hi = np.minimum(self.speed, c.joint_eta * (self.upper_soft - q))
        return np.minimum(lo, self.speed), np.maximum(hi, -self.speed)

    # ---- one cycle ------------------------------------------------------------------------
    def step(self, data: ControllerData, q, target: TipTarget) -> ControlOutput:
        """One control cycle: the joint velocity command (7,) for joints q (7,) toward
        ``target``. ``ValueError`` if q is not 7 finite numbers or target not a TipTarget."""
        q = np.asarray(q, dtype=float)
        if q.shape != (7,) or not np.isfinite(q).all():
            raise ValueError(f"q: expected 7 finite numbers (got {q!r})")
        if not isinstance(target, TipTarget):
            raise ValueError(f"target: expected a TipTarget (got {target!r})")
        c = self.config
        # The kinematics core directly: q is checked above, once.
        frames, columns = self.constraints.points.frames_and_columns(q)
        J = _core.jacobian(self._core, q)
        e, J_e = _core.rcm_error_vector(self._core, q)
        A, b, clear = self.constraints.rows(frames, columns, e, J_e)

        # Objective rows M x ~ t (x = qd / speed), each in units of the reference speed:
        # tip velocity (3), direction rate across the tip axis (2), RCM error rate (3).
        tip = frames[-1]
        R = tip[:3, :3]
        err_p = target.position_in_eye + self.centre - tip[:3, 3]
        err_norm = math.sqrt(float(err_p @ err_p))
        M = self._M
        t = self._t
        M[:3] = J[:3]
        t[:3] = _saturate(target.velocity_in_eye + c.position_gain * err_p, c.max_tip_speed)
        d_star = target.direction_in_eye
        dir_err = 0.0
        if d_star is not None:
            d = R[:, 2]
            axis = _cross3(d, d_star)
            dir_err = math.atan2(math.sqrt(float(axis @ axis)), float(d @ d_star))
        if d_star is not None and c.task == "pose":
            w_star = _saturate(target.angular_velocity_in_eye + c.direction_gain * axis,
                               c.max_tip_angular_speed)
            # Only the two rotations across the tip's axis move its direction.
            across = R[:, :2].T
            M[3:5] = (across @ J[3:]) * c.direction_length
            t[3:5] = (across @ w_star) * c.direction_length
        else:
            M[3:5] = 0.0
            t[3:5] = 0.0
        M[5:] = J_e * self._rcm_root
        t[5:] = e * self._rcm_target
        M *= self._column_scale  # speed / reference speed, per joint
        H7 = M.T @ M
        g7 = -(M.T @ (t * self._rs))
        H7 += self._damping
        if c.task == "position" and c.posture_weight > 0.0:
            H7[5:7, 5:7] += self._posture_H
            g7[5:7] += self._posture_g * q[5:7]
        H = self._H
        g = self._g
        H[:7, :7] = H7
        g[:7] = g7
        C = self._C
        C[:, :7] = A * self._column_scale
        lo, hi = self.velocity_bounds(q)
        lower = self._lower
        upper = self._upper
        lower[:7] = lo * self._inv_speed
        upper[:7] = hi * self._inv_speed

        if data.fault:
            return self._stop(clear, err_norm, dir_err, "fault", data.fault, 0)
        x, solved, iterations = data.qp.solve(H, g, C, b * self._rs, lower, upper)
        if not solved or not np.isfinite(x).all():
            data.qp.reset()
            return self._stop(clear, err_norm, dir_err, "safe_stop",
                              f"QP not solved in {iterations} iterations", iterations)
        qd = x[:7] * self.speed
        problem = self._limit_violation(q, qd)
        if problem:
            data.fault = problem
            return self._stop(clear, err_norm, dir_err, "fault", problem, iterations)
        slack = x[7:]
        if (slack > RELAXED_SLACK).any():
            relaxed = tuple(GROUPS[i] for i in np.flatnonzero(slack > RELAXED_SLACK))
            return ControlOutput(qd, "relaxed", relaxed, slack * REFERENCE_SPEED, clear, err_norm,
                                 dir_err, iterations, f"relaxed: {', '.join(relaxed)}")
        return ControlOutput(qd, "ok", (), slack * REFERENCE_SPEED, clear, err_norm, dir_err,
                             iterations, "")

    def _limit_violation(self, q, qd) -> str:
        """A description of how qd breaks the robot's real limits, or '' (the QP's box lies
        strictly inside them, so anything here is an internal error)."""
        robot = self.robot
        nxt = q + qd * self.config.timestep
        # the common case in few numpy calls: within the speeds, and the next q within limits
        if (np.abs(qd) <= robot.velocity_limit).all() and (nxt >= robot.lower).all() \
                and (nxt <= robot.upper).all():
            return ""
        inside = (q >= robot.lower) & (q <= robot.upper)
        bad = (np.abs(qd) > robot.velocity_limit) \
            | (inside & ((nxt < robot.lower) | (nxt > robot.upper))) \
            | (~inside & (((q < robot.lower) & (qd < 0.0)) | ((q > robot.upper) & (qd > 0.0))))
        if not bad.any():
            return ""
        i = int(np.argmax(bad))
        name = robot.joint_names[i]
        if abs(qd[i]) > robot.velocity_limit[i]:
            return f"internal error: {name} speed {qd[i]!r} over its limit"
        return f"internal error: {name} command {qd[i]!r} leaves its position limits"

    def _stop(self, clear, err_norm, dir_err, status, message, iterations) -> ControlOutput:
        return ControlOutput(np.zeros(7), status, (), np.zeros(len(GROUPS)), clear, err_norm,
                             dir_err, iterations, message)


def _saturate(v: np.ndarray, limit: float) -> np.ndarray:
    n = math.sqrt(float(v @ v))
    return v if n <= limit else v * (limit / n)


def _cross3(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    a0, a1, a2 = a.tolist()
    b0, b1, b2 = b.tolist()
    return np.array([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0])


def timed_step(controller: Controller, data: ControllerData, q, target) -> tuple[ControlOutput, float]:
    """:meth:`Controller.step` and its wall-clock time (s)."""
    t0 = time.perf_counter()
    out = controller.step(data, q, target)
    return out, time.perf_counter() - t0
