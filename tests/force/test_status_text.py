"""``ForceEstimate.status_text``: one sample's flags by index, or every sample's."""

import numpy as np

from sheris import Robot
from sheris.force import ForceEstimator


def test_status_text_of_every_sample():
    robot = Robot.reference()
    q = robot.from_eye([0.008, 0.45, -0.25, 0.2, 0.1])
    shifts = np.zeros((3, 9))
    shifts[1, 4] = np.nan  # a bad grating: flagged
    e = ForceEstimator.from_robot(robot).estimate(shifts, q)
    texts = e.status_text()
    assert texts == [e.status_text(i) for i in range(3)] and len(texts) == 3
    assert texts[1] != "OK"
    assert ForceEstimator.from_robot.__doc__
