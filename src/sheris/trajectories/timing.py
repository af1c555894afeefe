"""Time-parameterisation of a path with Ruckig: jerk-limited, rest to rest per segment.

Each segment's generalised arc length s (m, see :mod:`.paths`) is driven by a one-DoF Ruckig
trajectory from rest to rest within ``speed``, ``acceleration`` and ``jerk`` limits on s, then
sampled at ``dt``. Tip velocity and the direction's angular velocity follow by the chain rule:
``v = dp/ds * s_dot``, ``w = d x (dd/ds) * s_dot``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from ruckig import InputParameter, Result, Ruckig, Trajectory as RuckigTrajectory

from ..model.fields import check_number
from .paths import Path


@dataclass(frozen=True)
class TimingLimits:
    """Limits on the generalised arc length s: speed (m/s), acceleration (m/s^2), jerk (m/s^3);
    ``direction_length`` (m) converts the direction's rotation into s; ``dwell`` (s) is a pause
    at rest after each segment."""

    speed: float = 1.0e-3
    acceleration: float = 4.0e-3
    jerk: float = 4.0e-2
    direction_length: float = 3.0e-3
    dwell: float = 0.2

    def __post_init__(self):
        for name in ("speed", "acceleration", "jerk", "direction_length"):
            check_number(name, getattr(self, name), positive=True)
        check_number("dwell", self.dwell, nonnegative=True)

    def scaled(self, factor: float) -> TimingLimits:
        """The same limits slowed down in time by ``factor`` (> 0; speeds times factor,
        accelerations factor^2, jerks factor^3)."""
        return TimingLimits(self.speed * factor, self.acceleration * factor ** 2,
                            self.jerk * factor ** 3, self.direction_length, self.dwell)


@dataclass(frozen=True)
class TimedSamples:
    """A path sampled in time (eye frame): t (N,) s, position (N, 3) m, direction (N, 3),
    velocity (N, 3) m/s, angular_velocity (N, 3) rad/s, segment index (N,)."""

    t: np.ndarray
    position: np.ndarray
    direction: np.ndarray
    velocity: np.ndarray
    angular_velocity: np.ndarray
    segment: np.ndarray


def _time_law(length: float, limits: TimingLimits):
    otg = Ruckig(1)
    inp = InputParameter(1)
    inp.current_position = [0.0]
    inp.target_position = [float(length)]
    inp.max_velocity = [limits.speed]
    inp.max_acceleration = [limits.acceleration]
    inp.max_jerk = [limits.jerk]
    traj = RuckigTrajectory(1)
    result = otg.calculate(inp, traj)
    if result not in (Result.Working, Result.Finished):
        raise ValueError(f"Ruckig could not time a segment of length {length!r} m ({result})")
    return traj


def time_parameterise(path: Path, limits: TimingLimits, dt: float = 1e-3) -> TimedSamples:
    """Sample ``path`` every ``dt`` s under ``limits``."""
    check_number("dt", dt, positive=True)
    out = {k: [] for k in ("t", "p", "d", "v", "w", "seg")}
    t0 = 0.0
    for k, seg in enumerate(path.segments):
        s_grid = seg.lengths(limits.direction_length)
        L = float(s_grid[-1])
        # path derivatives by s on the sample grid (central differences, one-sided at ends)
        if L > 0.0:
            dp = np.gradient(seg.positions, s_grid, axis=0, edge_order=1)
            dd = np.gradient(seg.directions, s_grid, axis=0, edge_order=1)
            traj = _time_law(L, limits)
            T = traj.duration
        else:
            dp = dd = np.zeros_like(seg.positions)
            traj, T = None, 0.0
        n = int(np.floor((T + limits.dwell) / dt + 1e-9)) + 1
        ts = np.arange(n) * dt
        s = np.empty(n)
        s_dot = np.zeros(n)
        for i, ti in enumerate(ts):
            if traj is not None and ti < T:
                pos, vel, _ = traj.at_time(float(ti))
                s[i], s_dot[i] = pos[0], vel[0]
            else:
                s[i] = L
        idx = lambda a: np.stack([np.interp(s, s_grid, a[:, j]) for j in range(3)], axis=1)
        p = idx(seg.positions)
        d = idx(seg.directions)
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        v = idx(dp) * s_dot[:, None]
        w = np.cross(d, idx(dd)) * s_dot[:, None]
        skip = 1 if k > 0 else 0  # the previous segment's last sample is this one's first
        out["t"].append(t0 + ts[skip:])
        out["p"].append(p[skip:])
        out["d"].append(d[skip:])
        out["v"].append(v[skip:])
        out["w"].append(w[skip:])
        out["seg"].append(np.full(n - skip, k))
        t0 += ts[-1]
    cat = {k: np.concatenate(v) for k, v in out.items()}
    return TimedSamples(cat["t"], cat["p"], cat["d"], cat["v"], cat["w"], cat["seg"])
