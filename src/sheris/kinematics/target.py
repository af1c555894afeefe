"""A tip target in the eye frame E: the one target type of the API (planning and control).

It lives here, below planning and control, so that both use it without importing each other;
``sheris.control.TipTarget`` and ``sheris.planning.TipTarget`` are this class.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..geometry.arrays import norm
from . import checks

_ZERO3 = np.zeros(3)
_ZERO3.setflags(write=False)


def _fmt(a) -> str:
    return "None" if a is None else "[" + ", ".join(f"{x:.6g}" for x in a) + "]"


def _frozen(a, given):
    """The checked field ``a`` read-only: a copy if it is the caller's array ``given``."""
    if a is _ZERO3:
        return a
    if a is given:
        a = a.copy()
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class TipTarget:
    """A tip target in the eye frame E (B's orientation, origin at the eye centre).

    Attributes:
        position_in_eye: where the tip should be (m).
        direction_in_eye: unit vector the tip should point along (normalised on construction),
            or None for a position-only target (the controller then tracks the position only;
            the planner needs a direction).
        velocity_in_eye: feed-forward tip velocity (m/s), zero by default.
        angular_velocity_in_eye: feed-forward angular velocity of the tip direction (rad/s),
            zero by default.

    The constructor checks every field and normalises the direction: ``ValueError`` names the
    field and the value when one is not a finite 3-vector or the direction has zero length.
    The tip's roll about its axis is free. :meth:`make` is the same constructor.
    """

    position_in_eye: np.ndarray
    direction_in_eye: np.ndarray | None = None
    velocity_in_eye: np.ndarray | None = None
    angular_velocity_in_eye: np.ndarray | None = None

    def __post_init__(self):
        p = checks.vector("position_in_eye", self.position_in_eye, 3)
        d = self.direction_in_eye
        if d is not None:
            d = checks.vector("direction_in_eye", d, 3)
            n = norm(d)  # np.linalg.norm, the same bits, without its ~5 us
            if n < 1e-9:
                raise ValueError(f"direction_in_eye: must not be zero (got {d.tolist()!r})")
            d = d / n  # a new array
            d.setflags(write=False)
        v = _ZERO3 if self.velocity_in_eye is None else checks.vector(
            "velocity_in_eye", self.velocity_in_eye, 3)
        w = _ZERO3 if self.angular_velocity_in_eye is None else checks.vector(
            "angular_velocity_in_eye", self.angular_velocity_in_eye, 3)
        # every field frozen, never the caller's array (copied where the check passed it
        # through); set in the instance's dict at once (a 1 kHz loop makes one a cycle, and
        # the frozen class's object.__setattr__ costs ~0.3 us a field)
        self.__dict__.update(position_in_eye=_frozen(p, self.position_in_eye),
                             direction_in_eye=d,
                             velocity_in_eye=_frozen(v, self.velocity_in_eye),
                             angular_velocity_in_eye=_frozen(w, self.angular_velocity_in_eye))

    @classmethod
    def make(cls, position_in_eye, direction_in_eye=None, velocity_in_eye=None,
             angular_velocity_in_eye=None) -> TipTarget:
        """The same as the constructor (kept for the callers that use it)."""
        return cls(position_in_eye, direction_in_eye, velocity_in_eye, angular_velocity_in_eye)

    def __repr__(self) -> str:
        out = f"TipTarget(position_in_eye={_fmt(self.position_in_eye)}"
        out += f", direction_in_eye={_fmt(self.direction_in_eye)}"
        for name in ("velocity_in_eye", "angular_velocity_in_eye"):
            a = getattr(self, name)
            if np.any(a):
                out += f", {name}={_fmt(a)}"
        return out + ")"
