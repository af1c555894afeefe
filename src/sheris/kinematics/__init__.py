"""Kinematics of SHER + I²RIS: forward kinematics, Jacobians, eye coordinates, inverse kinematics."""

from .ik import STATUS_NAMES, IKBatchResult, IKResult, PositionObjective
from .robot import EYE_COORDINATES, Robot

__all__ = ["Robot", "EYE_COORDINATES", "IKResult", "IKBatchResult", "PositionObjective",
           "STATUS_NAMES"]
