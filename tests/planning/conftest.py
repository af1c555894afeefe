"""Shared fixtures of the planning tests: the reference robot, its checks, small roadmaps."""

import numpy as np
import pytest

from sheris import Robot
from sheris.planning import MotionChecker, Planner, PlanningOptions, Roadmap, ValidityChecker

# Two valid configurations (eye coordinates: dist m, roll, tilt, pitch_snake, yaw_snake rad):
# the tip in front of the lens' rim (z = 8.3 mm in E, beside the lens) and behind the lens
# (z = 2.0 mm); the straight line between them carries the snake through the lens.
LENS_FRONT = np.array([0.0005, 0.8911, -0.7726, -0.4954, -0.6748])
LENS_BEHIND = np.array([0.0079, 0.8224, -0.0752, -0.526, -0.5826])


@pytest.fixture(scope="session")
def robot():
    return Robot.reference()


@pytest.fixture(scope="session")
def checker(robot):
    return ValidityChecker(robot)


@pytest.fixture(scope="session")
def motion(checker):
    return MotionChecker(checker)


@pytest.fixture(scope="session")
def roadmap(motion):
    """A small PRM roadmap, shared (queries do not change an eager roadmap)."""
    return Roadmap.build(motion, 250, planner="PRM", seed=1)


@pytest.fixture(scope="session")
def planner(robot, roadmap):
    p = Planner(robot, PlanningOptions())
    p.use_roadmap(roadmap)
    return p


def eye_samples(robot, motion, n, seed):
    """n uniform samples of the planner's eye-coordinate box."""
    from sheris.planning.ompl_space import eye_bounds

    low, high = eye_bounds(motion)
    return np.random.default_rng(seed).uniform(low, high, (n, 5))
