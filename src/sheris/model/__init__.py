"""Robot parameters: the parameter file, loaded and validated into immutable dataclasses."""

from .fields import ParameterError
from .params import RobotParams, load, loads, reference_path

__all__ = ["ParameterError", "RobotParams", "load", "loads", "reference_path"]
