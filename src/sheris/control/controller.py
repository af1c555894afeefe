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

The QP is built in the C++ core, one call per cycle (``_core.control_qp``: the kinematic chain,
the constraint rows of :mod:`.constraints`, the objective and the box, into a preallocated
workspace); ProxQP solves it (:mod:`.qp`); the core checks the command
(``_core.control_command``).

The joint box (speeds and position limits) is never relaxed; the slacks make the QP always
feasible. A slack above the solver's noise means no command met every constraint: the cycle
is ``relaxed`` (the robot recovers as fast as the box allows), and the output names the groups.
If the solver fails the command is a safe stop (zero velocity). Whatever the solver returns is
checked against the robot's real limits before it leaves: a violation is an internal error that
latches a ``fault`` (zero velocity until :meth:`ControllerData.reset`), never a silent clamp.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from .. import _core
from .config import ControllerConfig
from .constraints import GROUPS, ROWS, Clearances, ConstraintModel
from .qp import DenseQP
from .target import TipTarget

#: The relaxed groups for each bit mask of the core's command check (bit k: GROUPS[k]).
_RELAXED = tuple(tuple(name for k, name in enumerate(GROUPS) if mask >> k & 1)
                 for mask in range(1 << len(GROUPS)))
_RELAXED_MESSAGE = tuple("relaxed: " + ", ".join(names) for names in _RELAXED)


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
    """The mutable part of a controller (Model/Data split): the core's QP workspace, the ProxQP
    workspace with its warm start and the latched fault."""

    def __init__(self, controller: Controller):
        c = controller.config
        self.workspace = _core.ControlWorkspace(controller.constraints.core)
        ws = self.workspace
        #: Read-only views of the workspace's H, g, C, u, lower, upper, rewritten every cycle.
        self.problem = (ws.H, ws.g, ws.C, ws.u, ws.lower, ws.upper)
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
        self._model = self.constraints.core
        self.speed = np.array(self._model.speed)  # the box's speeds
        self.speed.setflags(write=False)

    def new_data(self) -> ControllerData:
        """A fresh workspace for this controller."""
        return ControllerData(self)

    def velocity_bounds(self, q) -> tuple[np.ndarray, np.ndarray]:
        """The joint speed box at q (m/s, rad/s): the speed limits, tightened near the position
        limits by a vector-field inequality (joint_eta) that keeps ``joint_margin`` clear; where
        q is already past a margin it demands a recovery. Never empty."""
        return _core.control_velocity_bounds(self._model, np.asarray(q, dtype=float))

    # ---- one cycle ------------------------------------------------------------------------
    def build(self, data: ControllerData, q, target: TipTarget) -> tuple:
        """Build the cycle's QP in ``data.workspace`` (``data.problem`` then holds H, g, C, u,
        lower, upper; ``data.workspace.A`` and ``.b`` the rows ``A qd <= b``). Returns
        ``(status, clearances, position_error, direction_error)``, status 0 when the QP may be
        solved, 3 when a number of it is not finite. ``ValueError`` if q is not 7 finite
        numbers or target not a TipTarget."""
        return self._build(data, np.asarray(q, dtype=float), target)

    def _build(self, data, q, target):
        if not isinstance(target, TipTarget):
            raise ValueError(f"target: expected a TipTarget (got {target!r})")
        try:
            status, c0, c1, c2, c3, err_p, err_d = _core.control_qp(
                self._model, data.workspace, q, target.position_in_eye, target.direction_in_eye,
                target.velocity_in_eye, target.angular_velocity_in_eye)
        except TypeError:
            if q.ndim == 1:
                raise
            status = 1  # not a vector
        if status == 1:
            raise ValueError(f"q: expected 7 finite numbers (got {q!r})")
        if status == 2:
            raise ValueError(f"target: not finite (got {target!r})")
        return status, Clearances(c0, c1, c2, c3), err_p, err_d

    def step(self, data: ControllerData, q, target: TipTarget) -> ControlOutput:
        """One control cycle: the joint velocity command (7,) for joints q (7,) toward
        ``target``. ``ValueError`` if q is not 7 finite numbers or target not a TipTarget."""
        q = np.asarray(q, dtype=float)
        status, clear, err_p, err_d = self._build(data, q, target)
        if data.fault:
            return _stop(clear, err_p, err_d, "fault", data.fault, 0)
        if status:
            data.qp.reset()
            return _stop(clear, err_p, err_d, "safe_stop", "QP data not finite", 0)
        x, solved, iterations = data.qp.solve(*data.problem)
        if solved:
            code, qd, slack, mask, joint = _core.control_command(self._model, q, x)
            if code == 0:
                return ControlOutput(qd, "ok", (), slack, clear, err_p, err_d, iterations, "")
            if code == 1:
                return ControlOutput(qd, "relaxed", _RELAXED[mask], slack, clear, err_p, err_d,
                                     iterations, _RELAXED_MESSAGE[mask])
            if code >= 3:  # beyond the robot's real limits: the box lies strictly inside them
                name = self.robot.joint_names[joint]
                data.fault = (f"internal error: {name} speed {float(qd[joint])!r} over its limit"
                              if code == 3 else f"internal error: {name} command "
                              f"{float(qd[joint])!r} leaves its position limits")
                return _stop(clear, err_p, err_d, "fault", data.fault, iterations)
        data.qp.reset()  # not solved, or a solution that is not finite
        return _stop(clear, err_p, err_d, "safe_stop",
                     f"QP not solved in {iterations} iterations", iterations)


def _stop(clear, err_p, err_d, status, message, iterations) -> ControlOutput:
    return ControlOutput(np.zeros(7), status, (), np.zeros(len(GROUPS)), clear, err_p, err_d, iterations,
                         message)

