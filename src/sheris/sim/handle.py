"""The handle's force/torque sensor: the wrench the surgeon's hand applies to the tool holder.

In cooperative (hands-on) control the surgeon holds the tool's handle; a 6-axis force/torque
transducer between the handle and the robot's tool holder measures the hand's wrench, and the
robot moves by admittance (``sheris.control.cooperative``). SHER's stages are lead-screw driven
and velocity controlled, so the hand's wrench flows into the robot's structure and moves the
tool only through the controller: the simulation therefore needs no physical coupling, only
the sensor, which turns the hand's true wrench into a reading with a bias and white noise.

Frame and point: the sensor frame H has the tool frame S0's orientation (z along the shaft,
toward the tip) and its origin at ``position_in_tool`` in S0 (the transducer's centre); the
reading is the force (N) and the torque about that origin (N·m), both in H. The parameters come
from the ``[handle_sensor]`` table of the robot parameter file (sources in docs/control.md).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np

from ..control.bodies import TOOL_FRAME
from ..model.fields import ParameterError, Table

SECTION = "handle_sensor"


@dataclass(frozen=True)
class HandleSensorParams:
    """The handle sensor's numbers (SI): per-axis white-noise std of the force (N) and the
    torque (N·m) per sample, the reading's bias (N, N·m, in H), the sensor origin in the tool
    frame S0 (m) and the range (N, N·m per axis) beyond which a reading is saturated."""

    force_noise_std: float = 3e-3
    torque_noise_std: float = 1.6e-5
    force_bias: tuple[float, float, float] = (0.0, 0.0, 0.0)
    torque_bias: tuple[float, float, float] = (0.0, 0.0, 0.0)
    position_in_tool: tuple[float, float, float] = (0.0, 0.0, 0.0)
    force_range: float = 12.0
    torque_range: float = 0.12

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], path: str = SECTION) -> HandleSensorParams:
        """The parameters from a parsed ``[handle_sensor]`` table; ``ParameterError`` naming
        ``handle_sensor.<field>`` and the value for a missing, unknown or bad field."""
        t = Table(dict(data), path)
        params = cls(
            force_noise_std=t.number("force_noise_std", nonnegative=True),
            torque_noise_std=t.number("torque_noise_std", nonnegative=True),
            force_bias=t.vector("force_bias", 3),
            torque_bias=t.vector("torque_bias", 3),
            position_in_tool=t.vector("position_in_tool", 3),
            force_range=t.number("force_range", positive=True),
            torque_range=t.number("torque_range", positive=True))
        t.finish()
        return params

    @classmethod
    def from_robot(cls, robot) -> HandleSensorParams:
        """The robot parameter file's ``[handle_sensor]`` table (the defaults without one)."""
        return from_robot_params(robot.params)


@dataclass(frozen=True)
class HandleReading:
    """One reading of the handle sensor: ``force_in_handle`` (N) and ``torque_in_handle`` (N·m,
    about the sensor origin) in the sensor frame H, at time ``t`` (s); ``saturated`` when an
    axis is at or beyond the sensor's range (the reading is then not to be used)."""

    t: float
    force_in_handle: np.ndarray
    torque_in_handle: np.ndarray
    saturated: bool = False

    def __post_init__(self):
        # float64 (3,) arrays, so that the cooperative mode's core reads them in place; a
        # reading whose numbers are not finite is kept as it is (the mode refuses it and holds)
        for name in ("force_in_handle", "torque_in_handle"):
            try:
                a = np.asarray(getattr(self, name), dtype=float)
            except (TypeError, ValueError):
                a = None
            if a is None or a.shape != (3,):
                raise ValueError(f"{name}: expected 3 numbers (got {getattr(self, name)!r})")
            object.__setattr__(self, name, a)

    @property
    def wrench(self) -> np.ndarray:
        """(6,) force then torque, in H."""
        return np.concatenate((self.force_in_handle, self.torque_in_handle))


class HandleSensor:
    """The handle transducer of a robot (mutable: its noise generator).

    ``read(t, q, force_in_base, torque_in_base)`` turns the hand's true wrench (force in N, its
    torque in N·m about the sensor origin, both in the base frame) at joints q into a
    :class:`HandleReading`: rotated into H, plus the bias and white noise."""

    def __init__(self, robot, params: HandleSensorParams | None = None,
                 rng: np.random.Generator | None = None):
        self.robot = robot
        self.params = HandleSensorParams.from_robot(robot) if params is None else params
        self.rng = np.random.default_rng(0) if rng is None else rng
        self._force_bias = np.array(self.params.force_bias)
        self._torque_bias = np.array(self.params.torque_bias)
        self._origin = np.array(self.params.position_in_tool)

    def pose(self, q) -> np.ndarray:
        """The sensor frame H in the base frame (4x4) at joints q."""
        tool = self.robot.link_frames(q)[TOOL_FRAME]
        pose = tool.copy()
        pose[:3, 3] = tool[:3, 3] + tool[:3, :3] @ self._origin
        return pose

    def read(self, t: float, q, force_in_base, torque_in_base) -> HandleReading:
        f = np.asarray(force_in_base, dtype=float)
        tau = np.asarray(torque_in_base, dtype=float)
        if f.shape != (3,) or tau.shape != (3,) or not (np.all(np.isfinite(f))
                                                        and np.all(np.isfinite(tau))):
            raise ValueError(f"hand wrench: expected a finite force (3,) N and torque (3,) N·m "
                             f"(got {f!r}, {tau!r})")
        R = self.pose(q)[:3, :3]
        p = self.params
        force = R.T @ f + self._force_bias + p.force_noise_std * self.rng.standard_normal(3)
        torque = R.T @ tau + self._torque_bias + p.torque_noise_std * self.rng.standard_normal(3)
        saturated = bool(np.any(np.abs(force) >= p.force_range)
                         or np.any(np.abs(torque) >= p.torque_range))
        return HandleReading(float(t), force, torque, saturated)


def from_robot_params(robot_params) -> HandleSensorParams:
    """The ``[handle_sensor]`` table of robot parameters, validated (``ParameterError`` naming
    ``handle_sensor.<field>`` and the value)."""
    section = robot_params.sections.get(SECTION)
    if section is None:
        return HandleSensorParams()
    if not isinstance(section, Mapping):
        raise ParameterError(SECTION, "expected a table", section)
    return HandleSensorParams.from_dict(section)
