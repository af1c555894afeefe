"""A teleoperation session: device input -> mapping -> constrained controller -> simulation ->
FBG force estimate -> force feedback, one control cycle at a time.

The same session serves a recorded or scripted stream (:class:`~sheris.teleop.device.StreamPlayer`,
:meth:`TeleopSession.play`) and the keyboard (:class:`~sheris.teleop.keyboard.KeyboardDevice`);
the terminal UI only reads keys, calls :meth:`TeleopSession.advance` and draws
:meth:`TeleopSession.status`.

No input stream stops a session: bad samples are rejected (counted), a cycle that raises is a
safe stop with its message in the status (:class:`~sheris.control.modes.ControlLoop`), and a
force estimate that cannot be made or is flagged silences the feedback with the reason.
"""

from __future__ import annotations

import math

import numpy as np

from ..control import Clearances, Controller, ControllerConfig
from ..control.modes import ControlLoop, HoldMode, TeleopMode
from ..force.status import format_status
from .haptics import HapticFeedback
from .mapping import ForceFeedback, TeleopConfig, TeleopMapping

#: Control cycles between two force estimates (the device's force loop runs slower than 1 kHz
#: here; the estimate is cheap but not free).
FORCE_EVERY = 10


def start_configuration(robot, position_in_eye=(0.0, 0.0, -0.009),
                        direction_in_eye=(0.0, 0.0, -1.0)) -> np.ndarray:
    """Joints with the tip at a point above the posterior pole, pointing at it (IK)."""
    from ..trajectories.standard import _seed

    p = np.asarray(position_in_eye, dtype=float)
    r = robot.solve_ik(p, np.asarray(direction_in_eye, dtype=float), seed=_seed(robot, p))
    if not r.converged:
        raise ValueError(f"start: the teleoperation start pose is not reachable ({r.status})")
    return r.q


class TeleopSession:
    """Simulation + controller + mapping for teleoperation (mutable)."""

    def __init__(self, robot, *, controller_config: ControllerConfig | None = None,
                 teleop_config: TeleopConfig | None = None, sim_options=None, q0=None,
                 force_every: int = FORCE_EVERY):
        """``force_every``: control cycles between two force estimates (1: every cycle, the
        FBG interrogator's rate; the streaming monitor then sees every sample)."""
        from ..force import ForceEstimator
        from ..sim import SimOptions, Simulation

        if isinstance(force_every, bool) or not isinstance(force_every, int) or force_every < 1:
            raise ValueError(f"force_every: expected an integer >= 1 (got {force_every!r})")
        self.robot = robot
        config = ControllerConfig() if controller_config is None else controller_config
        self.teleop_config = TeleopConfig() if teleop_config is None else teleop_config
        options = SimOptions(timestep=config.timestep) if sim_options is None else sim_options
        self.sim = Simulation(robot, options)
        self.force_every = force_every
        self._controller = Controller(robot, config)
        self._estimator = ForceEstimator.from_robot(robot)
        self.restart(start_configuration(robot) if q0 is None else q0)

    def restart(self, q0, *, seed: int | None = None) -> None:
        """Start afresh at joints ``q0`` (7,) on the same simulation (reset, noise seeded with
        ``seed``): a new mapping, controller data, force monitor and feedback, counters at 0.
        ``ValueError`` if q0 is not within the joint limits."""
        from ..force import ForceMonitor

        self.sim.reset(q0, seed)
        self.mapping = TeleopMapping(self.teleop_config, self.robot.eye)
        self.teleop_mode = TeleopMode(self.mapping, self.robot.eye)
        self.loop = ControlLoop(self._controller, self.teleop_mode, keep_log=False)
        self.monitor = ForceMonitor(self._estimator)
        self.haptics = HapticFeedback(self.teleop_config)
        self.feedback = ForceFeedback(np.zeros(3), False, True, "no estimate yet")
        self.force_status = "-"  # the latest estimate's status
        self.last_estimate = None  # the latest ForceEstimate (N = 1) of the monitor
        self.player = None  # the StreamPlayer of play(), for its counters
        self.hold_requested = False
        self.cycles = 0
        self.hold_cycles = 0
        self.statuses: dict[str, int] = {}
        self.max_rcm_error = 0.0
        self.min_clearances = None

    def request_hold(self, on: bool) -> None:
        """Hold the robot (a hold mode in place of teleoperation) or resume teleoperation."""
        if on and not self.hold_requested:
            self.loop.set_mode(HoldMode(self.robot.eye))
        elif not on and self.hold_requested:
            self.loop.set_mode(self.teleop_mode)
        self.hold_requested = on

    @property
    def holding(self) -> bool:
        return self.hold_requested or self.teleop_mode.holding

    def play(self, player, *, measured=None, fbg_fault=None) -> None:
        """One control cycle with the samples a StreamPlayer has due now (its counters then
        show in :meth:`status`); ``measured`` and ``fbg_fault`` as for :meth:`advance`."""
        self.player = player
        self.advance(player.due(self.sim.time), measured=measured, fbg_fault=fbg_fault)

    def advance(self, samples=(), *, measured=None, fbg_fault=None) -> None:
        """Feed device samples (already due), then run one control cycle.

        For fault injection: ``measured`` is the state the controller is given in place of
        the simulation's (a glitched joint measurement: the robot stays where it is), and
        ``fbg_fault(t, shifts) -> shifts`` turns the simulated FBG reading (9,) (m) into what
        a faulty interrogator reports at time t (s)."""
        for s in samples:
            self.mapping.update(s)  # never raises: a bad sample is rejected and counted
        sim = self.sim
        state = sim.state()
        qd = self.loop(state if measured is None else measured)
        sim.command_velocity(qd)
        sim.step(1)
        out = self.loop.last
        self.cycles += 1
        self.hold_cycles += int(self.holding)
        self.statuses[out.status] = self.statuses.get(out.status, 0) + 1
        c, m = out.clearances, self.min_clearances
        self.max_rcm_error = max(self.max_rcm_error, state.rcm_error)
        if all(map(math.isfinite, c)):  # a failed cycle may not know them
            if m is None:
                self.min_clearances = c
            elif (c.rcm_error > m.rcm_error or c.retina < m.retina or c.lens < m.lens
                  or c.light_pipe < m.light_pipe):  # (else the same numbers: no new tuple)
                self.min_clearances = Clearances(
                    max(m.rcm_error, c.rcm_error), min(m.retina, c.retina), min(m.lens, c.lens),
                    min(m.light_pipe, c.light_pipe))
        if self.cycles % self.force_every == 0:
            self._estimate_force(state, fbg_fault)
        self.feedback = self.haptics.step(state.t)

    def _estimate_force(self, state, fbg_fault=None) -> None:
        shifts = state.fbg_shifts if fbg_fault is None else fbg_fault(state.t, state.fbg_shifts)
        try:
            est = self.monitor.step(shifts, state.q)
        except ValueError as exc:  # joints or shifts not usable: no estimate, no feedback
            self.last_estimate = None
            self.force_status = f"no estimate: {exc}"
            self.haptics.reject(self.force_status)
            return
        self.last_estimate = est
        self.force_status = format_status(int(est.status[0]))
        self.haptics.estimate(state.t, est, state.tip_pose)

    def status(self) -> dict:
        """Values for display (SI units)."""
        s = self.sim.state()
        out = self.loop.last
        return {"t": s.t, "tip_in_eye": s.tip_pose[:3, 3] - self.robot.eye.centre_in_base,
                "direction": s.tip_pose[:3, 2], "rcm_error": s.rcm_error,
                "status": out.status if out else "-", "message": out.message if out else "",
                "exceptions": self.loop.exceptions, "holding": self.holding,
                "clutch": self.mapping.clutch, "clearances": out.clearances if out else None,
                "force_feedback": self.feedback.force_in_device,
                "feedback_saturated": self.feedback.saturated,
                "feedback_reason": self.feedback.reason, "force_status": self.force_status,
                "accepted": self.mapping.accepted, "rejected": self.mapping.rejected,
                "rejections": dict(self.mapping.rejections),
                "stream": self.player.counters() if self.player is not None else None,
                "watchdog_trips": self.mapping.watchdog_trips}
