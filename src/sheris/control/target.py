"""What the controller tracks: a tip target in the eye frame E, with optional feed-forward.

The type is :class:`sheris.kinematics.target.TipTarget` (one target type for planning and
control); it is re-exported here as ``sheris.control.TipTarget``.
"""

from ..kinematics.target import TipTarget

__all__ = ["TipTarget"]
