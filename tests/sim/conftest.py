"""Shared fixtures of the simulation tests: the nominal robot, one with joint offsets, a start."""

from __future__ import annotations

import re

import numpy as np
import pytest

from sheris import Robot
from sheris.model import params as model_params
from sheris.sim.scripted import start_configuration


@pytest.fixture(scope="session")
def robot() -> Robot:
    return Robot.reference()


@pytest.fixture(scope="session")
def offset_robot() -> Robot:
    """The nominal robot with offsets between SHER's axes, a tilted tool mount and another
    shaft length: the MJCF must follow the parameter file, not the nominal numbers."""
    text = model_params.reference_path().read_text()
    zero = r"origin = \{ xyz = \[0\.0, 0\.0, 0\.0\], rpy = \[0\.0, 0\.0, 0\.0\] \}"
    origins = list(re.finditer(zero, text))
    roll, tilt = origins[3], origins[4]
    text = (text[:roll.start()]
            + "origin = { xyz = [0.001, -0.002, 0.003], rpy = [0.01, -0.02, 0.03] }"
            + text[roll.end():tilt.start()]
            + "origin = { xyz = [-0.0015, 0.001, 0.002], rpy = [-0.02, 0.015, 0.0] }"
            + text[tilt.end():])
    text = text.replace("mount = { xyz = [0.0, 0.0, 0.0], rpy = [3.141592653589793, 0.0, 0.0] }",
                        "mount = { xyz = [0.0, 0.001, 0.0], rpy = [3.1, 0.02, 0.0] }")
    text = text.replace("shaft_length = 0.060", "shaft_length = 0.058")
    return Robot(model_params.loads(text, source="offset"))


@pytest.fixture(scope="session")
def q_start(robot) -> np.ndarray:
    """The scripted motion's start: 8 mm inside the eye, on the RCM, snake straight."""
    return start_configuration(robot)


def random_configurations(robot: Robot, n: int, seed: int = 1) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return robot.lower + rng.random((n, 7)) * (robot.upper - robot.lower)
