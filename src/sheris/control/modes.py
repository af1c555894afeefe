"""Control modes: what the tip should do each cycle, handed to the controller as a TipTarget.

- :class:`HoldMode`: keep the tip where it was when the mode started (zero feed-forward; the
  controller still enforces every constraint and drives the RCM error back).
- :class:`TrajectoryMode`: follow a time-parameterised tip trajectory with its feed-forward
  velocity; at its end, hold its last pose.
- :class:`TeleopMode`: follow a teleoperation mapping's target (pose increments from an input
  device); while the mapping has no valid target (clutch-free start, watchdog tripped), hold.

A mode is called as ``mode.target(t, tip_pose_in_base)`` (s, 4x4) and returns a
:class:`~sheris.control.target.TipTarget`. :class:`ControlLoop` runs a mode and the controller
as one ``state -> qd`` callable, the form ``sheris.sim.Simulation.run`` takes.

No input stops the loop: an exception in a cycle (the mode's target, the controller's step)
makes that cycle a ``safe_stop`` (zero velocity, which every joint box and limit admits) whose
message names the exception; the next cycle tries again. Only the controller latches a fault
(where it already does: a command beyond the robot's limits).
"""

from __future__ import annotations

import math
import time

import numpy as np

from .constraints import GROUPS, Clearances
from .controller import Controller, ControlOutput
from .target import TipTarget

_NO_CLEARANCES = Clearances(*[float("nan")] * len(Clearances._fields))
#: A measured joint may move this many times its speed limit times the elapsed time before the
#: measurement is taken for a glitch (the plant's speed never exceeds the limit; the margin
#: covers timing jitter).
JUMP_MARGIN = 1.5
#: A measurement off for longer than this (s) latches a fault.
JUMP_TIMEOUT = 0.02
#: While a measurement is not believed the loop commands zero, so the robot only coasts: its
#: velocity loops stop it within this time (s; the simulation's actuator lag is 5 ms). The
#: reach then stops growing with the time (an offset that lasts would otherwise come within
#: reach after a few cycles and be believed): one cycle at the speed limit, plus the coast
#: from the last believed speed, JUMP_MARGIN times it over this time.
STOPPING_TIME = 0.01
#: After a measurement was not believed, this many cycles in a row back within reach before it
#: is believed again (a debounce): a glitch that stays within the coast bound (a small offset
#: while the robot moved fast) would otherwise be believed on its second or third cycle, and the
#: controller's "correction" of it move the real tool off the RCM. 10 ms outlasts the encoder
#: glitches of the fault campaign (1-7 cycles); a glitch that lasts longer latches a fault.
RESUME_CYCLES = 10


class HoldMode:
    """Hold the tip pose found at the first call (or ``pose_in_base``, a 4x4, if given)."""

    name = "hold"

    def __init__(self, eye, pose_in_base=None, *, direction: bool = True):
        self._centre = np.array(eye.centre_in_base)
        self._direction = direction
        self._target = None if pose_in_base is None else self._capture(pose_in_base)

    def _capture(self, pose) -> TipTarget:
        pose = np.asarray(pose, dtype=float)
        return TipTarget.make(pose[:3, 3] - self._centre,
                              pose[:3, 2] if self._direction else None)

    def target(self, t: float, tip_pose_in_base) -> TipTarget:
        if self._target is None:
            self._target = self._capture(tip_pose_in_base)
        return self._target


class TrajectoryMode:
    """Follow ``trajectory`` (a :class:`~sheris.trajectories.Trajectory`) from the time of the
    first call (or ``start_time``); position only if ``direction`` is False."""

    name = "trajectory"

    def __init__(self, trajectory, start_time: float | None = None, *, direction: bool = True):
        self.trajectory = trajectory
        self._t0 = start_time
        self._direction = direction

    def target(self, t: float, tip_pose_in_base) -> TipTarget:
        if self._t0 is None:
            self._t0 = t
        return self.trajectory.target(t - self._t0, direction=self._direction)

    def finished(self, t: float) -> bool:
        return self._t0 is not None and t - self._t0 >= self.trajectory.duration


class TeleopMode:
    """Follow a :class:`~sheris.teleop.mapping.TeleopMapping`; hold whenever it has no target
    (watchdog tripped, no input yet). ``holding`` tells which. If the mapping raises, the mode
    disengages it (the next target re-anchors at the tip's pose, nothing jumps), counts as
    holding and lets the exception reach the :class:`ControlLoop` (a safe stop)."""

    name = "teleop"

    def __init__(self, mapping, eye):
        self.mapping = mapping
        self._eye = eye
        self._hold: HoldMode | None = None
        self.holding = True

    def target(self, t: float, tip_pose_in_base) -> TipTarget:
        try:
            target = self.mapping.target(t, tip_pose_in_base)
        except Exception:
            self.mapping.disengage()
            self._hold = None
            self.holding = True
            raise
        if target is None:
            if self._hold is None:  # capture the pose once, when the hold starts
                self._hold = HoldMode(self._eye, tip_pose_in_base)
            self.holding = True
            return self._hold.target(t, tip_pose_in_base)
        self._hold = None
        self.holding = False
        return target

    def observe(self, t: float) -> None:
        """A cycle without a target (the measurement not believed: the robot is stopped)
        still runs the mapping's watchdog, so the hold starts within a cycle of the timeout;
        its pose is captured at the next believed measurement."""
        if self.mapping.watchdog(t):
            self.holding = True


class ControlLoop:
    """A mode and the controller as one ``loop(state) -> qd`` callable (mutable: it owns the
    controller's data and a log of each cycle).

    ``state`` needs ``t`` (s), ``q`` (7,) and ``tip_pose`` (4x4, base); a
    :class:`sheris.sim.SimState` has them. Each cycle appends ``(t, output, seconds, target)``
    to :attr:`log` when ``keep_log``; :attr:`last` is the latest :class:`ControlOutput`.

    A cycle whose mode or controller raises returns zero velocity with status ``safe_stop``
    and the message ``"exception in <where>: <type>: <text>"`` (counted in
    :attr:`exceptions`, the latest in :attr:`last_exception`); its logged target is the
    tip's pose (a hold), or the previous target if the pose is not usable.

    A joint measurement that moved farther since the last accepted one than the joint's speed
    limit allows (times :data:`JUMP_MARGIN`, over the time between them) is not believed: an
    encoder glitch would make the controller "correct" an error the robot does not have, and
    move the real tool off the RCM. Such a cycle is a ``safe_stop`` naming the joint and the
    jump (counted in :attr:`measurement_jumps`); when the measurement comes back within reach
    of the last accepted one (while it is not believed the reach no longer grows with the time:
    the robot was told to stop, see :data:`STOPPING_TIME`) and stays there for
    :data:`RESUME_CYCLES` cycles in a row (``safe_stop`` while it settles), the loop goes on;
    if it is not believed for longer than :data:`JUMP_TIMEOUT` the controller latches a fault
    (a jump that persists is a real one: re-home, then :meth:`reset`).
    """

    def __init__(self, controller: Controller, mode, *, keep_log: bool = True):
        self.controller = controller
        self.data = controller.new_data()
        self.mode = mode
        self.keep_log = keep_log
        self.log: list[tuple[float, ControlOutput, float, TipTarget]] = []
        self.last: ControlOutput | None = None
        self.exceptions = 0
        self.last_exception = ""
        #: thread CPU time (s) of the latest cycle's controller step
        self.last_cpu_seconds = 0.0
        self.measurement_jumps = 0
        self._last_target: TipTarget | None = None
        # (t, q, |qd|) last believed; the speed bounds the coast while one is not believed
        self._accepted: tuple[float, np.ndarray, np.ndarray] | None = None
        self._rejecting = False
        self._settled = 0  # cycles in a row back within reach (and steady) while rejecting
        self._seen: list | None = None  # the latest measurement checked
        self._reach = JUMP_MARGIN * np.asarray(controller.robot.velocity_limit, dtype=float)
        self._reach_list = self._reach.tolist()
        self._limit_list = (self._reach / JUMP_MARGIN).tolist()  # the speed limits (m/s, rad/s)

    def set_mode(self, mode) -> None:
        self.mode = mode

    def reset(self) -> None:
        """Clear a latched fault and the warm start, and believe the next measurement."""
        self.data.reset()
        self._accepted = None
        self._rejecting = False
        self._settled = 0

    def __call__(self, state) -> np.ndarray:
        where = "mode " + getattr(self.mode, "name", type(self.mode).__name__)
        t0 = time.perf_counter()
        target, c0 = None, time.thread_time()
        try:
            jump = self._jump(state)
            if jump:
                observe = getattr(self.mode, "observe", None)
                if observe is not None:  # the mode's clock (a teleop watchdog) goes on
                    observe(state.t)
                out = self._untrusted(state, jump)
                self.last_cpu_seconds = time.thread_time() - c0
                self.last = out
                return out.qd
            target = self.mode.target(state.t, state.tip_pose)
            t0, c0 = time.perf_counter(), time.thread_time()
            where = "controller"
            out = self.controller.step(self.data, state.q, target)
        except Exception as exc:  # any input, any bug: this cycle stops, the loop goes on
            out, target = self._safe_stop(state, target, f"{where}: {type(exc).__name__}: {exc}")
        seconds = time.perf_counter() - t0
        self.last_cpu_seconds = time.thread_time() - c0
        self.last = out
        self._last_target = target
        if self.keep_log and target is not None:
            self.log.append((state.t, out, seconds, target))
        return out.qd

    def _jump(self, state) -> str:
        """Why the measured joints are not believed ("" if they are)."""
        q = np.asarray(state.q, dtype=float)
        t = float(state.t)
        # on Python floats: numpy's all/abs/minimum cost ~3 us each on 7 numbers, every cycle
        q_list = q.tolist() if q.shape == (7,) else None
        usable = q_list is not None and all(map(math.isfinite, q_list))
        if self._accepted is None or not usable:
            if usable:
                self._accept(t, q, q_list, state)
            return ""  # the controller refuses a bad q itself (a safe stop with its message)
        t0, q0, speed0 = self._accepted
        step = self.controller.config.timestep
        dt = max(t - t0, step)
        if not self._rejecting:  # the common case: within reach of the last believed one
            self._seen = q_list
            for a, b, r in zip(q_list, q0, self._reach_list):
                if not abs(a - b) - r * dt <= 1e-12:
                    break
            else:
                self._accept(t, q, q_list, state)
                return ""
        # the same tests on arrays (element by element the same numbers), to name the joint
        q0 = np.array(q0)
        reach = self._reach * dt
        steady = True
        if self._rejecting:  # told to stop since: one cycle, then the coast
            reach = np.minimum(reach, self._reach * step + JUMP_MARGIN * np.array(speed0)
                               * STOPPING_TIME)
            # a step since the last measurement (a glitch starting or ending) restarts the count
            steady = bool(np.all(np.abs(q - np.array(self._seen))
                                 <= self._reach * step + 1e-12))
        self._seen = q_list
        off = np.abs(q - q0) - reach
        if np.all(off <= 1e-12):
            if self._rejecting:
                self._settled = self._settled + 1 if steady else 1
                if self._settled < RESUME_CYCLES:
                    return (f"measurement settling after a jump: back within reach and steady "
                            f"for {self._settled} of {RESUME_CYCLES} cycles")
            self._accept(t, q, q_list, state)
            return ""
        self._settled = 0
        j = int(np.argmax(off))
        name = self.controller.robot.joint_names[j]
        return (f"measurement jump: {name} moved {float(q[j] - q0[j])!r} in {dt:.3g} s, beyond "
                f"its reach {float(reach[j])!r}")

    def _accept(self, t: float, q: np.ndarray, q_list: list, state) -> None:
        """Believe q (its floats ``q_list``): the reference of the next cycles' jump test,
        with its speed (lists of floats: the test runs on them)."""
        qd = getattr(state, "qd", None)
        qd_list = None
        if qd is not None:
            qd = np.asarray(qd, dtype=float)
            qd_list = qd.tolist() if qd.shape == (7,) else None
        # an unknown or implausible speed: the limit's (the bound the reach had before)
        limit = self._limit_list
        if qd_list is not None and all(map(math.isfinite, qd_list)):
            speed = [min(abs(v), m) for v, m in zip(qd_list, limit)]
        else:
            speed = limit
        self._accepted = (t, q_list, speed)
        self._rejecting = False
        self._settled = 0

    def _untrusted(self, state, why: str) -> ControlOutput:
        """Zero velocity for a cycle whose measurement is not believed; a fault if it lasts."""
        self.measurement_jumps += 1
        self._rejecting = True
        data = self.data
        if not data.fault and state.t - self._accepted[0] > JUMP_TIMEOUT:
            data.fault = f"{why}; off for more than {JUMP_TIMEOUT} s"
        status = "fault" if data.fault else "safe_stop"
        return ControlOutput(qd=np.zeros(7), status=status, relaxed=(),
                             slack=np.zeros(len(GROUPS)), clearances=_NO_CLEARANCES,
                             position_error=float("nan"), direction_error=float("nan"),
                             iterations=0, message=data.fault or why)

    def _safe_stop(self, state, target, why: str) -> tuple[ControlOutput, TipTarget | None]:
        """Zero velocity for a cycle that raised, with what the state still allows to say:
        its clearances (from the controller, toward a hold at the tip's pose)."""
        self.exceptions += 1
        self.last_exception = why
        clearances, err_p, err_d = _NO_CLEARANCES, float("nan"), float("nan")
        try:
            pose = np.asarray(state.tip_pose, dtype=float)
            hold = TipTarget.make(pose[:3, 3] - self.controller.robot.eye.centre_in_base,
                                  pose[:3, 2])
            if target is None:
                target = hold
            _, clearances, err_p, err_d = self.controller.build(self.data, state.q, target)
        except Exception:  # the state itself is not usable: nothing more to say
            target = target if target is not None else self._last_target
        out = ControlOutput(qd=np.zeros(7), status="safe_stop", relaxed=(),
                            slack=np.zeros(len(GROUPS)), clearances=clearances,
                            position_error=float(err_p), direction_error=float(err_d),
                            iterations=0, message="exception in " + why)
        return out, target
