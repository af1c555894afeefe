"""Rigid transforms and small geometric helpers shared across sheris."""

from .arrays import frozen_array
from .transforms import origin_matrix, rotation_rpy

__all__ = ["frozen_array", "origin_matrix", "rotation_rpy"]
