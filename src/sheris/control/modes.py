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

import time

import numpy as np

from .constraints import GROUPS, Clearances
from .controller import Controller, ControlOutput
from .target import TipTarget

_NO_CLEARANCES = Clearances(*[float("nan")] * len(Clearances._fields))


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
        self._last_target: TipTarget | None = None

    def set_mode(self, mode) -> None:
        self.mode = mode

    def __call__(self, state) -> np.ndarray:
        where = "mode " + getattr(self.mode, "name", type(self.mode).__name__)
        t0 = time.perf_counter()
        target = None
        try:
            target = self.mode.target(state.t, state.tip_pose)
            t0 = time.perf_counter()
            where = "controller"
            out = self.controller.step(self.data, state.q, target)
        except Exception as exc:  # any input, any bug: this cycle stops, the loop goes on
            out, target = self._safe_stop(state, target, f"{where}: {type(exc).__name__}: {exc}")
        seconds = time.perf_counter() - t0
        self.last = out
        self._last_target = target
        if self.keep_log and target is not None:
            self.log.append((state.t, out, seconds, target))
        return out.qd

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
