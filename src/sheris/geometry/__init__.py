"""Rigid transforms and small geometric helpers shared across sheris."""

from .transforms import origin_matrix, rotation_rpy

__all__ = ["origin_matrix", "rotation_rpy"]
