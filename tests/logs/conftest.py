"""Fixtures of the log tests: a short simulated run and its MCAP log."""

from __future__ import annotations

import pytest

from sheris.sim import SimOptions, Simulation
from sheris.sim.scripted import CircleController, start_configuration


@pytest.fixture(scope="session")
def recording(robot):
    """0.3 s of the scripted circle (301 samples at 1 kHz), the eye free to turn."""
    sim = Simulation(robot, SimOptions(seed=3, eye_rotation=True))
    q0 = start_configuration(robot)
    sim.reset(q0)
    controller = CircleController(robot, robot.forward(q0)[:3, 3], radius=0.001, period=1.0)
    return sim.run(0.3, controller, record=True)


@pytest.fixture(scope="session")
def log_file(robot, recording, tmp_path_factory):
    from sheris.logs import write_recording

    return write_recording(tmp_path_factory.mktemp("logs") / "circle.mcap", robot, recording)
