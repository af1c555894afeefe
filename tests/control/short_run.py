"""A short run for the evaluation's tests: a 1.1 mm move with a direction change, simulated
under the controller (0.7 s of simulated time plus 0.2 s of hold)."""

from __future__ import annotations

import numpy as np

from sheris.control import ControllerConfig
from sheris.evaluation import run_trajectory
from sheris.trajectories import Path, TimingLimits, Trajectory, line, time_parameterise

from .plant import aimed, tip_in_eye

SETTLE = 0.2


def short_trajectory(robot) -> Trajectory:
    q0 = aimed(robot, np.array([0.001, 0.0, -0.008]))
    p0, d0 = tip_in_eye(robot, q0), robot.forward(q0)[:3, 2]
    d1 = d0 + np.array([0.1, 0.0, 0.0])
    path = Path((line(p0, p0 + np.array([1e-3, 0.5e-3, 0.0]), d0, d1, "move"),))
    s = time_parameterise(path, TimingLimits(speed=1.5e-3), dt=1e-3)
    return Trajectory("short", "a 1.1 mm move", s, q0, q0[None], np.zeros(1), ("move",), 1e-3)


def short_run(robot):
    """(trajectory, run) of :func:`short_trajectory` under the default controller."""
    traj = short_trajectory(robot)
    return traj, run_trajectory(robot, traj, ControllerConfig(), settle=SETTLE)
