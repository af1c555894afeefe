"""The hardware boundary: what the ROS 2 node's controller drives, one interface, two robots.

A robot interface has ``joint_names``; ``state()`` -> a state with ``t`` (s), ``q``, ``qd``
(7,), ``tip_pose`` (4x4, base frame), ``rcm_error`` (m), the forces and ``fbg_shifts`` (9,)
(m) where it has them (None otherwise); ``command(qd)`` (m/s, rad/s, within the speed limits);
``advance()`` one control period; ``stepped`` (optional, default False): the state changes
only in ``advance()`` (a simulation), so it is read once per cycle, after the step;
``fault`` ("" or why the robot cannot be driven); ``close()``.

- :class:`SimulatedRobot`: the in-process MuJoCo simulation (tissue, FBG sensors), stepped
  one millisecond per control cycle.
- :class:`~sheris.ros2.remote.CrtkRobot` (in :mod:`sheris.ros2.remote`): a robot that speaks
  CRTK at joint level over DDS (``measured_js`` in, ``servo_jv`` out, ``operating_state``), the
  way the real robot's low-level controller does.
"""

from __future__ import annotations

import numpy as np


def home_configuration(robot) -> np.ndarray:
    """The simulation's home: the tool through the trocar, the tip inside the eye
    (``sheris.sim.scripted.START_EYE``), joints in m and rad."""
    from ..sim.scripted import start_configuration

    return start_configuration(robot)


class SimulatedRobot:
    """The in-process simulation as the robot (mutable)."""

    kind = "simulation"
    stepped = True  # the state changes only in advance()

    def __init__(self, robot, *, q0=None, seed: int = 0, period: float = 1e-3, plant=None):
        from ..sim import SimOptions, Simulation

        self.robot = robot
        self.joint_names = robot.joint_names
        self.sim = Simulation(robot, SimOptions(timestep=period, seed=seed, plant=plant))
        self.sim.reset(home_configuration(robot) if q0 is None else q0)
        self.fault = ""
        self.has_fbg = True

    def state(self):
        return self.sim.state()

    def command(self, qd) -> None:
        self.sim.command_velocity(qd)

    def advance(self) -> None:
        self.sim.step(1)

    def close(self) -> None:
        pass
