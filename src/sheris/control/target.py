"""What the controller tracks: a tip target in the eye frame E, with optional feed-forward."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..kinematics import checks

_ZERO3 = np.zeros(3)
_ZERO3.setflags(write=False)


@dataclass(frozen=True)
class TipTarget:
    """A tip target in the eye frame E (B's orientation, origin at the eye centre).

    Attributes:
        position_in_eye: where the tip should be (m).
        direction_in_eye: unit vector the tip should point along, or None for a position-only
            target (then the controller tracks the position only, whatever its task).
        velocity_in_eye: feed-forward tip velocity (m/s).
        angular_velocity_in_eye: feed-forward angular velocity of the tip direction (rad/s).

    Build with :meth:`make`, which checks every field and normalises the direction.
    """

    position_in_eye: np.ndarray
    direction_in_eye: np.ndarray | None
    velocity_in_eye: np.ndarray
    angular_velocity_in_eye: np.ndarray

    @classmethod
    def make(cls, position_in_eye, direction_in_eye=None, velocity_in_eye=None,
             angular_velocity_in_eye=None) -> TipTarget:
        """A validated target; ``ValueError`` names the field and the value when one is not a
        finite 3-vector (or the direction has zero length)."""
        p = checks.vector("position_in_eye", position_in_eye, 3)
        d = None
        if direction_in_eye is not None:
            d = checks.vector("direction_in_eye", direction_in_eye, 3)
            n = float(np.linalg.norm(d))
            if n < 1e-9:
                raise ValueError(f"direction_in_eye: must not be zero (got {d.tolist()!r})")
            d = d / n
        v = _ZERO3 if velocity_in_eye is None else checks.vector(
            "velocity_in_eye", velocity_in_eye, 3)
        w = _ZERO3 if angular_velocity_in_eye is None else checks.vector(
            "angular_velocity_in_eye", angular_velocity_in_eye, 3)
        return cls(p, d, v, w)

    def __post_init__(self):
        for name in ("position_in_eye", "direction_in_eye", "velocity_in_eye",
                     "angular_velocity_in_eye"):
            a = getattr(self, name)
            if a is not None and (not isinstance(a, np.ndarray) or a.shape != (3,)
                                  or not np.all(np.isfinite(a))):
                raise ValueError(f"{name}: expected a finite 3-vector (got {a!r}); "
                                 "build targets with TipTarget.make")
