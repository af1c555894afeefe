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
"""

from __future__ import annotations

import time

import numpy as np

from .controller import Controller, ControlOutput
from .target import TipTarget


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
    (watchdog tripped, no input yet). ``holding`` tells which."""

    name = "teleop"

    def __init__(self, mapping, eye):
        self.mapping = mapping
        self._eye = eye
        self._hold: HoldMode | None = None
        self.holding = True

    def target(self, t: float, tip_pose_in_base) -> TipTarget:
        target = self.mapping.target(t, tip_pose_in_base)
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
    :class:`sheris.sim.SimState` has them. Each cycle appends ``(t, output, seconds)`` to
    :attr:`log` when ``keep_log``; :attr:`last` is the latest :class:`ControlOutput`.
    """

    def __init__(self, controller: Controller, mode, *, keep_log: bool = True):
        self.controller = controller
        self.data = controller.new_data()
        self.mode = mode
        self.keep_log = keep_log
        self.log: list[tuple[float, ControlOutput, float, TipTarget]] = []
        self.last: ControlOutput | None = None

    def set_mode(self, mode) -> None:
        self.mode = mode

    def __call__(self, state) -> np.ndarray:
        target = self.mode.target(state.t, state.tip_pose)
        t0 = time.perf_counter()
        out = self.controller.step(self.data, state.q, target)
        seconds = time.perf_counter() - t0
        self.last = out
        if self.keep_log:
            self.log.append((state.t, out, seconds, target))
        return out.qd
