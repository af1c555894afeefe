"""Geometric tip paths in the eye frame: positions with pointing directions, by arc length.

A :class:`Path` is a chain of segments, each densely sampled (position (m) and unit direction)
along a parameter; its *length* is the generalised arc length ``ds = sqrt(|dp|^2 +
(L dtheta)^2)``, with L (``direction_length``, m) turning the direction's rotation into a
length, so a pure reorientation at a fixed point still takes time. Segments start and end at
rest when timed (:mod:`.timing`); within a segment the motion is continuous.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

#: Samples per segment (the path is interpolated linearly between them).
SAMPLES = 2001


def unit(v) -> np.ndarray:
    v = np.asarray(v, dtype=float)
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    if np.any(n < 1e-12):
        raise ValueError(f"direction: must not be zero (got {v.tolist()!r})")
    return v / n


@dataclass(frozen=True)
class Segment:
    """One densely sampled piece of a path: positions (N, 3) m and unit directions (N, 3) in
    the eye frame, and a label (for reports)."""

    positions: np.ndarray
    directions: np.ndarray
    label: str = ""

    def lengths(self, direction_length: float) -> np.ndarray:
        """Cumulative generalised arc length (N,) from the segment's start (m)."""
        dp = np.linalg.norm(np.diff(self.positions, axis=0), axis=1)
        cos = np.clip(np.sum(self.directions[1:] * self.directions[:-1], axis=1), -1.0, 1.0)
        da = np.arccos(cos)
        return np.concatenate(([0.0], np.cumsum(np.hypot(dp, direction_length * da))))


def _slerp_directions(d0, d1, sigma) -> np.ndarray:
    """Unit vectors turning from d0 to d1 about their common normal, at fractions sigma."""
    d0, d1 = unit(d0), unit(d1)
    axis = np.cross(d0, d1)
    s = np.linalg.norm(axis)
    angle = np.arctan2(s, d0 @ d1)
    if s < 1e-12:
        if angle > 1.0:
            raise ValueError("directions: cannot turn by 180 degrees (ambiguous axis)")
        return np.tile(d0, (len(sigma), 1))
    rot = Rotation.from_rotvec(np.outer(sigma * angle, axis / s))
    return rot.apply(d0)


def line(p0, p1, d0, d1=None, label: str = "") -> Segment:
    """The straight line p0 -> p1 (m) while the direction turns d0 -> d1 (default d0)."""
    sigma = np.linspace(0.0, 1.0, SAMPLES)
    p0, p1 = np.asarray(p0, dtype=float), np.asarray(p1, dtype=float)
    d = _slerp_directions(d0, d0 if d1 is None else d1, sigma)
    return Segment(p0 + sigma[:, None] * (p1 - p0), d, label)


def curve(position, direction, label: str = "") -> Segment:
    """A curve from functions of sigma in [0, 1]: ``position(sigma) -> (N, 3)`` (m) and
    ``direction(sigma) -> (N, 3)`` (normalised here)."""
    sigma = np.linspace(0.0, 1.0, SAMPLES)
    return Segment(np.asarray(position(sigma), dtype=float), unit(direction(sigma)), label)


@dataclass(frozen=True)
class Path:
    """Segments in order; each starts where the previous ended (checked, within 1 um and
    1 mrad)."""

    segments: tuple[Segment, ...]

    def __post_init__(self):
        if not self.segments:
            raise ValueError("segments: a path needs at least one segment")
        for i, (a, b) in enumerate(zip(self.segments[:-1], self.segments[1:])):
            gap = float(np.linalg.norm(a.positions[-1] - b.positions[0]))
            turn = float(np.arccos(np.clip(a.directions[-1] @ b.directions[0], -1.0, 1.0)))
            if gap > 1e-6 or turn > 1e-3:
                raise ValueError(f"segments[{i + 1}] ({b.label!r}): starts {gap:.3g} m and "
                                 f"{turn:.3g} rad away from where segment {i} ends")

    @property
    def start(self) -> tuple[np.ndarray, np.ndarray]:
        s = self.segments[0]
        return s.positions[0], s.directions[0]
