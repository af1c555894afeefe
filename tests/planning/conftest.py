"""Shared fixtures of the planning tests: the reference robot, its checks, small roadmaps."""

import numpy as np
import pytest

from sheris import Robot
from sheris.planning import (MotionChecker, Planner, PlanningOptions, Roadmap, TipTarget,
                             ValidityChecker)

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


def tip_pose(robot, q_eye):
    """Tip position in the eye frame (m) and pointing direction of eye coordinates q_eye."""
    T = robot.forward(robot.from_eye(q_eye))
    return T[:3, 3] - robot.eye.centre_in_base, T[:3, 2]


def tip_of(robot, q_eye) -> TipTarget:
    return TipTarget(*tip_pose(robot, q_eye))


def ellipsoid_distance(p, centre, axes):
    """Exact distance of points p (N, 3) to an axis-aligned ellipsoid (0 inside), and whether
    each is inside: bisection on the multiplier of the closest-point condition
    y_i = x_i s_i^2 / (s_i^2 + lam) (independent of the planner's Newton iteration)."""
    x = p - centre
    inside = np.sum((x / axes) ** 2, axis=1) <= 1.0
    s2 = axes**2
    lo, hi = np.zeros(len(x)), np.ones(len(x))  # m^2, far beyond any root here
    for _ in range(100):
        mid = 0.5 * (lo + hi)
        level = np.sum((axes * x / (s2 + mid[:, None])) ** 2, axis=1)
        lo, hi = np.where(level > 1.0, mid, lo), np.where(level > 1.0, hi, mid)
    d = np.linalg.norm(x - x * s2 / (s2 + lo[:, None]), axis=1)
    return np.where(inside, 0.0, d), inside
