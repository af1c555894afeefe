"""Running a trajectory in the simulation under the constrained controller.

One :class:`~sheris.sim.Simulation` per trajectory, started at the trajectory's IK start
configuration; the :class:`~sheris.control.modes.ControlLoop` (trajectory mode) is the
simulation's controller at 1 kHz; after the reference ends the robot holds its last pose for
``settle`` s. The result is an :class:`~sheris.evaluation.runfile.EvaluationRun`: the same
object a saved run file loads into.
"""

from __future__ import annotations

import time

from ..control import Controller, ControllerConfig
from ..control.modes import ControlLoop, TrajectoryMode
from .runfile import ControlLog, EvaluationRun, RobotInfo, TrajectoryInfo


def run_trajectory(robot, trajectory, config: ControllerConfig | None = None, *,
                   sim_options=None, settle: float = 0.5, progress=None,
                   on_cycle=None) -> EvaluationRun:
    """Simulate ``trajectory`` under the controller (``settle`` s of hold after its end);
    ``progress(fraction)`` is called about every 0.1 s of simulated time, ``on_cycle(state,
    loop)`` after every control cycle (a live view)."""
    from ..sim import SimOptions, Simulation

    config = ControllerConfig() if config is None else config
    options = SimOptions(timestep=config.timestep, seed=0) if sim_options is None else sim_options
    sim = Simulation(robot, options)
    sim.reset(trajectory.q_start)
    loop = ControlLoop(Controller(robot, config), TrajectoryMode(trajectory, start_time=0.0))
    steps = int(round((trajectory.duration + settle) / options.timestep))
    chunk = max(1, int(round(0.1 / options.timestep)))
    wall0 = time.perf_counter()
    controller = loop
    if on_cycle is not None:
        def controller(state):
            qd = loop(state)
            on_cycle(state, loop)
            return qd
    sim.start_recording()
    done = 0
    while done < steps:
        n = min(chunk, steps - done)
        sim.run(n * options.timestep, controller=controller, record=False)
        done += n
        if progress is not None:
            progress(done / steps)
    recording = sim.stop_recording()
    wall = time.perf_counter() - wall0
    reference_position, reference_direction = trajectory.reference(recording.t)
    return EvaluationRun(TrajectoryInfo.of(trajectory), recording, reference_position,
                         reference_direction, ControlLog.from_loop(loop), config,
                         RobotInfo.of(robot.params), wall)
