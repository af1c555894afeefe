"""Fixtures of the force tests: the nominal sensor and estimator, a noise-free estimator, and
random in-eye samples."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from sheris.force import FbgSensor, ForceEstimator
from sheris.force.campaign import random_configurations, random_loads
from sheris.force.params import from_robot_params

PM = 1e-12


@pytest.fixture(scope="session")
def sensor(robot) -> FbgSensor:
    return FbgSensor.from_robot(robot)


@pytest.fixture(scope="session")
def estimator(robot) -> ForceEstimator:
    return ForceEstimator.from_robot(robot)


@pytest.fixture(scope="session")
def noise_free_input_estimator(robot) -> ForceEstimator:
    """The nominal estimator (its noise model sets the std) for noise-free shifts, which can
    read an exact 0.0 (a symmetric load) that real data only shows for a dead grating."""
    return ForceEstimator.from_robot(robot, zero_is_dead=False)


@pytest.fixture(scope="session")
def exact_estimator(robot) -> ForceEstimator:
    """An estimator whose noise model is zero: every bent configuration is observable."""
    params = dataclasses.replace(from_robot_params(robot.params), noise_std=0.0)
    return ForceEstimator(robot, params)


def lateral_part(force_in_base, shaft_axis_in_base):
    """The part of a force perpendicular to the shaft (what the sensor can see)."""
    return force_in_base - np.sum(force_in_base * shaft_axis_in_base, axis=-1)[..., None] \
        * shaft_axis_in_base


@pytest.fixture(scope="session")
def samples(robot):
    """300 random in-eye configurations with random tip (<= 10 mN) and sclera (<= 100 mN)
    forces; fixed seed."""
    rng = np.random.default_rng(20260)
    q = random_configurations(robot, rng, 300)
    tip, sclera = random_loads(rng, 300)
    return q, tip, sclera
