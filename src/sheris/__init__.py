"""sheris: open software stack for the Steady-Hand Eye Robot (SHER) with the I²RIS snake tool.

Units everywhere: m, rad, N, s. Start with ``Robot.reference()``.
"""

from .kinematics.robot import Robot
from .model.fields import ParameterError
from .model.params import RobotParams

__all__ = ["Robot", "RobotParams", "ParameterError"]
__version__ = "0.1.0"
