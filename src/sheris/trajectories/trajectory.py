"""``Trajectory``: a timed tip reference in the eye frame, with its start configuration."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..control.target import TipTarget
from .timing import TimedSamples


@dataclass(frozen=True)
class Trajectory:
    """A tip trajectory in the eye frame E, sampled every ``dt`` s.

    Attributes:
        name, description: for reports.
        samples: the timed reference (positions m, directions, velocities m/s, angular
            velocities rad/s).
        q_start: joints (7,) at the first sample, from the inverse kinematics.
        q_reference: joints along the reference (M, 7) at ``q_reference_t`` (IK, for checks and
            plots).
        segment_labels: one label per path segment.
        dt: sample period (s).
    """

    name: str
    description: str
    samples: TimedSamples
    q_start: np.ndarray
    q_reference: np.ndarray
    q_reference_t: np.ndarray
    segment_labels: tuple[str, ...]
    dt: float

    @property
    def duration(self) -> float:
        return float(self.samples.t[-1])

    def _index(self, t: float) -> tuple[int, float]:
        x = min(max(t, 0.0), self.duration) / self.dt
        i = min(int(x), len(self.samples.t) - 2)
        return i, x - i

    def target(self, t: float, *, direction: bool = True) -> TipTarget:
        """The reference at time t (s), as a controller target with feed-forward (held at the
        ends: before 0 the first sample, after the end the last one at rest)."""
        s = self.samples
        i, f = self._index(t)
        p = s.position[i] + f * (s.position[i + 1] - s.position[i])
        if t < 0.0 or t > self.duration:
            v = w = None
        else:
            v = s.velocity[i] + f * (s.velocity[i + 1] - s.velocity[i])
            w = s.angular_velocity[i] + f * (s.angular_velocity[i + 1] - s.angular_velocity[i])
        d = s.direction[i] + f * (s.direction[i + 1] - s.direction[i]) if direction else None
        return TipTarget.make(p, d, v, w if direction else None)

    def reference(self, t) -> tuple[np.ndarray, np.ndarray]:
        """Reference positions (N, 3) m and unit directions (N, 3) at times t (N,) s."""
        t = np.clip(np.asarray(t, dtype=float), 0.0, self.duration)
        s = self.samples
        p = np.stack([np.interp(t, s.t, s.position[:, j]) for j in range(3)], axis=1)
        d = np.stack([np.interp(t, s.t, s.direction[:, j]) for j in range(3)], axis=1)
        return p, d / np.linalg.norm(d, axis=1, keepdims=True)
