"""A tiny kinematic plant for the controller's tests: q += qd * dt, state from the kinematics
core (independent of sheris.sim)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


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


def aimed(robot, point_in_eye, dist_extra: float = 0.0) -> np.ndarray:
    """Joints with the shaft aimed from the trocar at a point of the eye, snake straight, the
    tip ``dist_extra`` short of the point (no IK needed)."""
    trocar = robot.eye.instrument_trocar_in_base
    v = robot.eye.to_base(np.asarray(point_in_eye, dtype=float)) - trocar
    u = v / np.linalg.norm(v)
    tilt = np.arcsin(u[1])
    roll = np.arctan2(-u[0], -u[2])
    dist = np.linalg.norm(v) - robot.params.snake.length - dist_extra
    return robot.from_eye(np.array([dist, roll, tilt, 0.0, 0.0]))


def tip_in_eye(robot, q) -> np.ndarray:
    return robot.forward(q)[:3, 3] - robot.eye.centre_in_base
