"""Kinematics of SHER + I²RIS: forward kinematics, Jacobians, eye coordinates, inverse kinematics."""

from .robot import EYE_COORDINATES, Robot

__all__ = ["Robot", "EYE_COORDINATES"]
