"""A tiny kinematic plant for the controller's tests: q += qd * dt, state from the kinematics
core (independent of sheris.sim)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sheris.control.cases import aimed  # noqa: F401  (the tests import it from here)


@dataclass
class PlantState:
    t: float
    q: np.ndarray
    tip_pose: np.ndarray


class KinematicPlant:
    def __init__(self, robot, q0, dt: float = 1e-3):
        self.robot, self.q, self.dt, self.t = robot, np.array(q0, dtype=float), dt, 0.0

    def state(self) -> PlantState:
        return PlantState(self.t, self.q.copy(), self.robot.forward(self.q))

    def step(self, qd) -> None:
        qd = np.asarray(qd, dtype=float)
        assert qd.shape == (7,) and np.all(np.isfinite(qd)), qd
        self.q = self.q + qd * self.dt
        self.t += self.dt


def tip_in_eye(robot, q) -> np.ndarray:
    return robot.forward(q)[:3, 3] - robot.eye.centre_in_base
