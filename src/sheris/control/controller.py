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
workspace); DAQP (or ProxQP, quadprog: ``ControllerConfig.solver``) solves it with its work
capped (:mod:`.qp`; DAQP reads the workspace's buffers in place, nothing is copied per cycle);
the core checks the command (``_core.control_command``). With DAQP called from the core (the
default) the whole cycle is one core call (``_core.control_cycle``: the build, the solve with
its warm start and cold retry, the budget, the check, into arrays made for the output), and
Python only wraps its numbers in the :class:`ControlOutput`; :meth:`Controller.step_python` is
the same cycle called part by part (the other solvers' path, and the core cycle's oracle in the
tests).

The joint box (speeds and position limits) is never relaxed; the slacks make the QP always
feasible. A slack above the solver's noise means no command met every constraint: the cycle
is ``relaxed`` (the robot recovers as fast as the box allows), and the output names the groups.
If the solver fails the command is a safe stop (zero velocity). Whatever the solver returns is
checked against the robot's real limits before it leaves: a violation is an internal error that
latches a ``fault`` (zero velocity until :meth:`ControllerData.reset`), never a silent clamp.

The cycle is bounded: the solver's iterations are capped (``solver_max_iterations``), a warm
start that fails is retried once from a cold start (the slacks' bounds active, where almost
every solution has them), and the cycle has a budget
(``cycle_budget`` s on ``cycle_clock``). When the budget is spent before a solution is found,
the cycle returns at once with status ``deadline``: the last safe command scaled by
``deadline_scale`` and, if need be, further until it lies within the current box (widened to
include zero) and moves no constraint row further past its bound; zero after a stop.

A command with a joint at its box is reported (``saturated``, the joints' names): it is what
the box allows, not what the tracking asked for. When that lasts ``tracking_window`` cycles
while the tip position error grows, ``tracking_lag`` is set and the message says by how much.
"""

from __future__ import annotations

import time
from typing import NamedTuple

import numpy as np

from .. import _core
from ..kinematics import checks
from .config import ControllerConfig
from .constraints import GROUPS, ROWS, Clearances, ConstraintModel
from .qp import DaqpQP, make_solver
from .target import TipTarget

#: The relaxed groups for each bit mask of the core's command check (bit k: GROUPS[k]).
_RELAXED = tuple(tuple(name for k, name in enumerate(GROUPS) if mask >> k & 1)
                 for mask in range(1 << len(GROUPS)))
_RELAXED_MESSAGE = tuple("relaxed: " + ", ".join(names) for names in _RELAXED)
#: Statuses of a cycle.
STATUSES = ("ok", "relaxed", "safe_stop", "fault", "deadline")
_CLOCKS = {"thread": time.thread_time_ns, "wall": time.perf_counter_ns}
_NO_SLACK = np.zeros(len(GROUPS))
_NO_SLACK.setflags(write=False)
_tuple_new = tuple.__new__  # a NamedTuple without its Python-level __new__ (the hot path)
_empty = np.empty
_perf_counter_ns = time.perf_counter_ns
#: _core.control_cycle's outcomes (sheris::CycleOutcome)
_COMMAND, _BAD_INPUT, _DATA_NOT_FINITE, _DEADLINE_BEFORE, _DEADLINE_AFTER_WARM, _FAULT, \
    _NOT_SOLVED = range(7)


def _joints(q) -> np.ndarray:
    """q as a float array (its shape and finiteness are the core's to check); ValueError when
    it is not numbers (text and bools, which numpy would convert, included)."""
    return checks.array("q", q, "7 finite numbers")


class ControlOutput(NamedTuple):
    """One cycle's result.

    Attributes:
        qd: the joint velocity command (7,) in m/s and rad/s; always finite and within limits.
        status: ``ok``; ``relaxed`` (a constraint group could not be met, see ``relaxed``);
            ``safe_stop`` (the solver failed; qd is zero); ``fault`` (internal error; zero);
            ``deadline`` (the cycle's budget was spent before a solution: qd is the last safe
            command scaled down, or zero; see the message).
        relaxed: names of the relaxed constraint groups.
        slack: the slack of each group of :data:`~sheris.control.constraints.GROUPS` (m/s).
        clearances: the state's distances to every boundary (m).
        position_error: |p* - p| (m).
        direction_error: angle between the tip direction and the target's (rad; 0 without one).
        iterations: QP iterations (active-set changes for DAQP), over both attempts.
        message: why a cycle was not ``ok``, or what limits an ``ok`` one (saturation).
        saturated: names of the joints whose command is at their box (speed limit, or the
            approach bound of a position limit): the command is what the box allows.
        tracking_lag: a joint has been saturated for ``tracking_window`` cycles in a row while
            the tip position error grew each cycle: the reference is out of the joints' reach.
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
    saturated: tuple[str, ...] = ()
    tracking_lag: bool = False


class ControllerData:
    """The mutable part of a controller (Model/Data split): the core's QP workspace, the
    solver's workspace with its warm start, the last safe command, the tracking monitor and the
    latched fault."""

    def __init__(self, controller: Controller):
        c = controller.config
        self.workspace = _core.ControlWorkspace(controller.constraints.core)
        ws = self.workspace
        #: Read-only views of the workspace's H, g, C, u, lower, upper, rewritten every cycle.
        self.problem = (ws.H, ws.g, ws.C, ws.u, ws.lower, ws.upper)
        # On the wall clock DAQP also stops itself at the budget; on the thread clock its
        # iteration cap bounds its work.
        self.qp = make_solver(c.solver, 7 + len(GROUPS), ROWS, c.solver_tolerance,
                              c.solver_max_iterations,
                              c.cycle_budget if c.cycle_clock == "wall" else 0.0,
                              cold_lower=range(7, 7 + len(GROUPS)))  # the slacks, at 0
        if hasattr(self.qp, "bind"):  # DAQP reads the core's QP in place: no copies per cycle
            self.qp.bind(self.problem, ws.solver_buffers, ws)
        self.fault: str = ""
        #: The last command sent that came from a solution (zero after a stop), m/s and rad/s.
        self.last_qd = np.zeros(7)
        #: Cycles in a row with a saturated command and a growing position error.
        self.lag_cycles = 0
        self.last_position_error = float("inf")

    def reset(self) -> None:
        """Clear a latched fault, the warm start, the last command and the tracking monitor."""
        self.fault = ""
        self.qp.reset()
        self.last_qd = np.zeros(7)
        self.lag_cycles = 0
        self.last_position_error = float("inf")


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
        self._clock = _CLOCKS[config.cycle_clock]
        # Wall time bounds a thread's CPU time: while this cheap clock shows the budget unspent,
        # the thread clock is not read (a system call: 0.5-8 us on a loaded VM, per reading).
        self._wall = time.perf_counter_ns
        self._budget_ns = int(round(config.cycle_budget * 1e9))
        self._thread_clock = config.cycle_clock == "thread"
        self._core_clock = self._clock  # the clock the core reads (a test may replace _clock)
        names = tuple(robot.joint_names)
        #: The saturated joints for each bit mask of the core's command check (bit j: joint j).
        self._saturated = tuple(tuple(n for j, n in enumerate(names) if mask >> j & 1)
                                for mask in range(1 << len(names)))

    def new_data(self) -> ControllerData:
        """A fresh workspace for this controller."""
        return ControllerData(self)

    def velocity_bounds(self, q) -> tuple[np.ndarray, np.ndarray]:
        """The joint speed box at q (m/s, rad/s): the speed limits, tightened near the position
        limits by a vector-field inequality (joint_eta) that keeps ``joint_margin`` clear; where
        q is already past a margin it demands a recovery. Never empty. ``ValueError`` if q is
        not 7 finite numbers."""
        return _core.control_velocity_bounds(self._model, checks.vector("q", q, 7))

    # ---- one cycle ------------------------------------------------------------------------
    def build(self, data: ControllerData, q, target: TipTarget) -> tuple:
        """Build the cycle's QP in ``data.workspace`` (``data.problem`` then holds H, g, C, u,
        lower, upper; ``data.workspace.A`` and ``.b`` the rows ``A qd <= b``). Returns
        ``(status, clearances, position_error, direction_error)``, status 0 when the QP may be
        solved, 3 when a number of it is not finite. ``ValueError`` if q is not 7 finite
        numbers or target not a TipTarget."""
        return self._build(data, _joints(q), target)

    def _build(self, data, q, target):
        if not isinstance(data, ControllerData):
            raise ValueError(f"data: expected a ControllerData (got {data!r})")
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
        ``target``, within ``cycle_budget`` (see the module doc). ``ValueError`` if q is not 7
        finite numbers or target not a TipTarget.

        With DAQP called from the core (the default) the cycle is one call into the core
        (``_core.control_cycle``: the same steps as :meth:`step_python`, in C++); otherwise, or
        with a latched fault, it is :meth:`step_python`."""
        try:
            qp = data.qp
        except AttributeError:
            raise ValueError(f"data: expected a ControllerData (got {data!r})") from None
        direct = qp.core_solver if qp.__class__ is DaqpQP else None
        if (direct is None or data.fault or self._clock is not self._core_clock
                or self._wall is not _perf_counter_ns or target.__class__ is not TipTarget):
            return self.step_python(data, q, target)
        qd, slack = _empty(7), _empty(4)
        try:
            (outcome, qp_status, iterations, qp.warm, code, mask, joint, saturated, c0, c1, c2, c3,
             err_p, err_d) = _core.control_cycle(
                self._model, data.workspace, direct, q, target.position_in_eye,
                target.direction_in_eye, target.velocity_in_eye, target.angular_velocity_in_eye,
                qp.warm, self._budget_ns, self._thread_clock, qd, slack)
        except TypeError:  # q not a 1-D float array: the Python path converts or refuses it
            return self.step_python(data, q, target)
        clear = _tuple_new(Clearances, (c0, c1, c2, c3))
        if outcome == _COMMAND:
            data.last_qd = qd
            if not saturated:
                data.lag_cycles = 0
                data.last_position_error = err_p
                if not code:
                    return _tuple_new(ControlOutput, (qd, "ok", (), slack, clear, err_p, err_d,
                                                      iterations, "", (), False))
            return self._command(data, qd, code, slack, mask, saturated, clear, err_p, err_d,
                                 iterations)
        return self._cycle_outcome(data, q, target, outcome, qp_status, code, joint, qd,
                                   iterations, clear, err_p, err_d)

    def _cycle_outcome(self, data, q, target, outcome, qp_status, code, joint, qd, iterations,
                       clear, err_p, err_d) -> ControlOutput:
        """The output of a core cycle without a command, as :meth:`step_python` gives it."""
        if outcome == _BAD_INPUT:
            if qp_status == 1:
                q = _joints(q)
                raise ValueError(f"q: expected 7 finite numbers (got {q!r})")
            raise ValueError(f"target: not finite (got {target!r})")
        if outcome == _DATA_NOT_FINITE:
            return _stop(data, clear, err_p, err_d, "safe_stop", "QP data not finite", 0)
        if outcome in (_DEADLINE_BEFORE, _DEADLINE_AFTER_WARM):
            when = ("before the solve" if outcome == _DEADLINE_BEFORE
                    else f"after {iterations} warm-started iterations")
            return self._deadline(data, _joints(q), clear, err_p, err_d,
                                  iterations, when)
        if outcome == _FAULT:
            return self._fault(data, qd, code, joint, clear, err_p, err_d, iterations)
        return _stop(data, clear, err_p, err_d, "safe_stop",
                     f"QP not solved in {iterations} iterations", iterations)

    def step_python(self, data: ControllerData, q, target: TipTarget) -> ControlOutput:
        """:meth:`step` with each part called from Python (the build, the solver's
        :meth:`~sheris.control.qp.DaqpQP.solve`, the command check): the path of every solver
        but DAQP in the core, and that path's oracle in the tests."""
        start, wall = self._clock(), self._wall()
        q = _joints(q)
        status, clear, err_p, err_d = self._build(data, q, target)
        if data.fault:
            return _stop(data, clear, err_p, err_d, "fault", data.fault, 0)
        if status:
            data.qp.reset()
            return _stop(data, clear, err_p, err_d, "safe_stop", "QP data not finite", 0)
        qp = data.qp
        if self._spent(start, wall):
            return self._deadline(data, q, clear, err_p, err_d, 0, "before the solve")
        warm = qp.warm
        x, solved, iterations = qp.solve(*data.problem)
        if not solved and warm:
            # The previous cycle's solution misled the solver (the state jumped): once more
            # from a cold start, if the budget allows.
            qp.reset()
            if self._spent(start, wall):
                return self._deadline(data, q, clear, err_p, err_d, iterations,
                                      f"after {iterations} warm-started iterations")
            x, solved, cold = qp.solve(*data.problem)
            iterations += cold
        if solved:
            qd, slack = np.empty(7), np.empty(len(GROUPS))
            code, mask, joint, saturated = _core.control_command_into(self._model, q, x, qd,
                                                                      slack)
            if code <= 1:
                return self._command(data, qd, code, slack, mask, saturated, clear, err_p, err_d,
                                     iterations)
            if code >= 3:  # beyond the robot's real limits: the box lies strictly inside them
                return self._fault(data, qd, code, joint, clear, err_p, err_d, iterations)
        qp.reset()  # not solved, or a solution that is not finite
        return _stop(data, clear, err_p, err_d, "safe_stop",
                     f"QP not solved in {iterations} iterations", iterations)

    def _fault(self, data, qd, code, joint, clear, err_p, err_d, iterations) -> ControlOutput:
        """A solution beyond the robot's real limits (command check code 3: speed, 4: position):
        an internal error, latched."""
        name = self.robot.joint_names[joint]
        data.fault = (f"internal error: {name} speed {float(qd[joint])!r} over its limit"
                      if code == 3 else f"internal error: {name} command "
                      f"{float(qd[joint])!r} leaves its position limits")
        return _stop(data, clear, err_p, err_d, "fault", data.fault, iterations)

    def _spent(self, start: int, wall: int) -> bool:
        """Whether the cycle's budget is spent since ``start`` on its clock (``wall`` on the
        wall clock, which is read first: its time bounds the thread's, to within the few
        microseconds of the clock reads themselves)."""
        budget = self._budget_ns
        return self._wall() - wall > budget and self._clock() - start > budget

    def _command(self, data, qd, code, slack, mask, saturated, clear, err_p, err_d, iterations):
        """The output of a checked solution, with its saturation and the tracking monitor."""
        data.last_qd = qd
        status = "relaxed" if code else "ok"
        message = _RELAXED_MESSAGE[mask] if code else ""
        if not saturated:
            data.lag_cycles = 0
            data.last_position_error = err_p
            return ControlOutput(qd, status, _RELAXED[mask], slack, clear, err_p, err_d,
                                 iterations, message)
        names = self._saturated[saturated]
        data.lag_cycles = data.lag_cycles + 1 if err_p > data.last_position_error else 0
        data.last_position_error = err_p
        lag = data.lag_cycles >= self.config.tracking_window
        note = f"saturated: {', '.join(names)}"
        if lag:
            note = (f"tracking error growing ({err_p:.3g} m, {data.lag_cycles} cycles) with "
                    + note)
        return ControlOutput(qd, status, _RELAXED[mask], slack, clear, err_p, err_d, iterations,
                             f"{message}; {note}" if message else note, names, lag)

    def _deadline(self, data, q, clear, err_p, err_d, iterations, when) -> ControlOutput:
        """The budget is spent: the last safe command scaled down, kept within the box (widened
        to include zero) and moving no constraint row further past its bound; zero if that
        command fails the core's check."""
        qd = self.safe_fallback(data, q)
        data.last_qd = qd
        data.lag_cycles = 0
        return ControlOutput(qd, "deadline", (), _NO_SLACK, clear, err_p, err_d, iterations,
                             f"deadline: cycle budget of {self.config.cycle_budget:.3g} s "
                             f"({self.config.cycle_clock} clock) spent {when}; last command "
                             f"scaled to {_fraction(qd, self.speed):.3g} of the box speeds")

    def safe_fallback(self, data: ControllerData, q) -> np.ndarray:
        """The deadline's command at q (7,) from ``data``'s last safe command and the rows and
        box of the QP last built in ``data.workspace`` (at q): ``alpha * deadline_scale *
        last_qd`` with the largest alpha in [0, 1] that keeps it within ``[min(lo, 0), max(hi,
        0)]`` per joint and ``A qd <= max(b, 0)`` per row (a row already past its bound is made
        no worse); zero when the core's command check refuses it. ``ValueError`` if q is not 7
        finite numbers."""
        q = checks.vector("q", q, 7)
        d = data.last_qd * self.config.deadline_scale
        if not d.any():
            return np.zeros(7)
        ws = data.workspace
        speed = self.speed
        lo = np.minimum(ws.lower[:7] * speed, 0.0)
        hi = np.maximum(ws.upper[:7] * speed, 0.0)
        rates = np.concatenate((ws.A @ d, d, -d))
        room = np.concatenate((np.maximum(ws.b, 0.0), hi, -lo))
        moving = rates > 0.0
        alpha = min(1.0, float(np.min(room[moving] / rates[moving]))) if moving.any() else 1.0
        qd = max(alpha, 0.0) * d
        x = np.concatenate((qd / speed, _NO_SLACK))
        code, checked, _, _, _, _ = _core.control_command(self._model, q, x)
        return checked if code == 0 else np.zeros(7)


def _fraction(qd, speed) -> float:
    return float(np.max(np.abs(qd) / speed))


def _stop(data, clear, err_p, err_d, status, message, iterations) -> ControlOutput:
    data.last_qd = np.zeros(7)
    data.lag_cycles = 0
    return ControlOutput(np.zeros(7), status, (), np.zeros(len(GROUPS)), clear, err_p, err_d,
                         iterations, message)
