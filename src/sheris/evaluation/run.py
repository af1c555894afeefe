"""Running a trajectory in the simulation under the constrained controller.

One :class:`~sheris.sim.Simulation` per trajectory, started at the trajectory's IK start
configuration; the :class:`~sheris.control.modes.ControlLoop` (trajectory mode) is the
simulation's controller at 1 kHz; after the reference ends the robot holds its last pose for
``settle`` s. The result keeps the simulation's recording and the controller's per-cycle log.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..control import Controller, ControllerConfig
from ..control.modes import ControlLoop, TrajectoryMode


@dataclass(frozen=True)
class ControlLog:
    """The controller's cycles: time (N,) s, command (N, 7), status (N,) str, controller time
    (N,) s, QP iterations (N,), and the reference it was given: position (N, 3) m and direction
    (N, 3) in the eye frame."""

    t: np.ndarray
    qd: np.ndarray
    status: np.ndarray
    seconds: np.ndarray
    iterations: np.ndarray
    target_position: np.ndarray
    target_direction: np.ndarray

    @classmethod
    def from_loop(cls, loop: ControlLoop) -> ControlLog:
        log = loop.log
        dirs = [tg.direction_in_eye if tg.direction_in_eye is not None else np.full(3, np.nan)
                for _, _, _, tg in log]
        return cls(t=np.array([t for t, _, _, _ in log]),
                   qd=np.array([o.qd for _, o, _, _ in log]),
                   status=np.array([o.status for _, o, _, _ in log]),
                   seconds=np.array([s for _, _, s, _ in log]),
                   iterations=np.array([o.iterations for _, o, _, _ in log]),
                   target_position=np.array([tg.position_in_eye for _, _, _, tg in log]),
                   target_direction=np.array(dirs))


@dataclass(frozen=True)
class RunResult:
    """A trajectory run: the trajectory, the simulation's recording, the controller's log, the
    controller configuration and the wall-clock time of the run (s)."""

    trajectory: object
    recording: object
    control: ControlLog
    config: ControllerConfig
    wall_seconds: float


def run_trajectory(robot, trajectory, config: ControllerConfig | None = None, *,
                   sim_options=None, settle: float = 0.5, progress=None) -> RunResult:
    """Simulate ``trajectory`` under the controller; ``progress(fraction)`` is called about
    every 0.1 s of simulated time."""
    import time

    from ..sim import SimOptions, Simulation

    config = ControllerConfig() if config is None else config
    options = SimOptions(timestep=config.timestep, seed=0) if sim_options is None else sim_options
    sim = Simulation(robot, options)
    sim.reset(trajectory.q_start)
    loop = ControlLoop(Controller(robot, config), TrajectoryMode(trajectory, start_time=0.0))
    total = trajectory.duration + settle
    steps = int(round(total / options.timestep))
    chunk = max(1, int(round(0.1 / options.timestep)))
    wall0 = time.perf_counter()
    sim.start_recording()
    done = 0
    while done < steps:
        n = min(chunk, steps - done)
        sim.run(n * options.timestep, controller=loop, record=False)
        done += n
        if progress is not None:
            progress(done / steps)
    recording = sim.stop_recording()
    return RunResult(trajectory, recording, ControlLog.from_loop(loop), config,
                     time.perf_counter() - wall0)
