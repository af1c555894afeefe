"""Timing of a planned path within the joint speed and acceleration limits, with Ruckig.

A path is a polyline in eye coordinates; the robot follows each segment exactly, from rest to
rest, so the executed motion is the validated one (the corners need a stop: the polyline has no
tangent there). On a segment ``q_eye(s) = a + s (b - a)``, ``s`` in [0, 1], the joints are
``q(s) = from_eye(q_eye(s))``, so ``qd = q'(s) ṡ`` and ``qdd = q'(s) s̈ + q''(s) ṡ²``. With
``V_i >= max |q_i'|`` and ``A_i >= max |q_i''|`` over the segment (sampled densely, with a
safety factor), the limits hold if ``ṡ <= min_i v_i / V_i`` and ``V_i s̈max + A_i ṡmax² <= a_i``:
the speed bound takes at most half of each acceleration budget for the curvature term, the rest
goes to ``s̈``. Ruckig then gives the time-optimal jerk-limited profile of ``s`` within those
bounds; the trajectory is sampled at ``rate`` and the limits are verified on the samples.

Ruckig rather than TOPP-RA: the segments are straight in eye coordinates and must stop at their
corners anyway, so a 1-D profile per segment is all that is needed; Ruckig's is closed form,
jerk-limited and exact (TOPP-RA's limits hold at its grid points only).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import ruckig

from ..kinematics import checks as _checks

_H = 1e-4          # step in s of the finite differences (the path's parameter runs over [0, 1])
_SAMPLES = 200     # samples per segment for the derivative bounds
_SAFETY = 1.05     # margin on the sampled bounds


@dataclass(frozen=True)
class _Segment:
    start_time: float
    a: np.ndarray
    delta: np.ndarray
    profile: object  # ruckig.Trajectory of s


@dataclass(frozen=True)
class TimedTrajectory:
    """A timed joint trajectory ready for a controller.

    Attributes:
        t: (M,) sample times (s), uniform at ``rate`` and ending at ``duration``.
        q, qd, qdd: (M, 7) joint positions (m, rad), speeds (m/s, rad/s), accelerations.
        q_eye: (M, 5) eye coordinates of the samples (m, rad).
        rate: sampling rate (Hz).
        duration: total time (s).
        waypoints: (K, 5) the path's corners in eye coordinates.
    """

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    q_eye: np.ndarray
    rate: float
    duration: float
    waypoints: np.ndarray
    _robot: object
    _segments: tuple[_Segment, ...]

    def tip_trajectory(self, name: str = "planned"):
        """This trajectory as the constrained controller's tip reference
        (a :class:`sheris.trajectories.Trajectory`, eye frame, with its feed-forward twist), for
        ``sheris.control.TrajectoryMode``."""
        from ..trajectories import Trajectory

        t, q, qd, _, _ = self.uniform_samples()
        return Trajectory.from_joints(self._robot, name, t, q, qd,
                                      description="planned path, timed with Ruckig")

    def uniform_samples(self) -> tuple[np.ndarray, ...]:
        """``(t, q, qd, qdd, q_eye)`` on the uniform grid of ``rate`` up to the first step at or
        past ``duration`` (held at rest there), exactly on the profile: what a reference that
        wants uniform samples (a controller's, a file's) takes. ``t`` (M,) s, ``q``, ``qd``,
        ``qdd`` (M, 7), ``q_eye`` (M, 5), SI units."""
        t = np.arange(int(math.ceil(self.duration * self.rate - 1e-9)) + 1) / self.rate
        return (t, *_sample_segments(self._robot, self._segments, t, self.q[0], self.q_eye[0]))

    def sample(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(q, qd, qdd)`` (7,) at time t (s), exactly on the profile; t is clamped to
        [0, duration]."""
        t = _checks.vector("t", [t], 1)[0]
        t = min(max(t, 0.0), self.duration)
        if not self._segments:
            return self.q[0].copy(), np.zeros(7), np.zeros(7)
        starts = [s.start_time for s in self._segments]
        k = max(int(np.searchsorted(starts, t, side="right")) - 1, 0)
        q, qd, qdd, _ = _evaluate(self._robot, self._segments[k], np.array([t]))
        return q[0], qd[0], qdd[0]

    def limit_ratios(self) -> tuple[float, float]:
        """Largest ``|qd| / velocity_limit`` and ``|qdd| / acceleration_limit`` over the
        samples (<= 1 within the limits)."""
        r = self._robot
        return (float(np.max(np.abs(self.qd) / r.velocity_limit)),
                float(np.max(np.abs(self.qdd) / r.acceleration_limit)))


def time_path(robot, waypoints_eye, *, rate: float = 1000.0, ramp_time: float = 0.01,
              limit_fraction: float = 1.0) -> TimedTrajectory:
    """Time the polyline through eye-coordinate waypoints (K, 5) (m, rad): rest to rest at each
    corner, joint speeds and accelerations within ``limit_fraction`` (0, 1] of
    ``robot.velocity_limit`` and ``robot.acceleration_limit``, sampled at ``rate`` (Hz).
    ``ramp_time`` (s) is how long the path acceleration takes to build up (Ruckig's jerk limit;
    0 for none). A trajectory for the constrained controller wants ``limit_fraction`` below 1,
    so that the controller has speed left to correct tracking errors."""
    w = _checks.batch("waypoints", waypoints_eye, 5)
    if len(w) == 0:
        raise ValueError("waypoints: expected at least one configuration")
    rate = _checks.number("rate", rate, positive=True)
    ramp_time = _checks.number("ramp_time", ramp_time, positive=False)
    limit_fraction = _checks.number("limit_fraction", limit_fraction, positive=True)
    if limit_fraction > 1.0:
        raise ValueError(f"limit_fraction: must lie in (0, 1] (got {limit_fraction!r})")
    segments, start = [], 0.0
    for a, b in zip(w[:-1], w[1:]):
        if np.max(np.abs(b - a)) < 1e-15:
            continue
        profile = _profile(robot, a, b - a, ramp_time, limit_fraction)
        segments.append(_Segment(start, a, b - a, profile))
        start += profile.duration
    duration = start
    t = np.arange(int(math.floor(duration * rate + 1e-9)) + 1) / rate
    if t[-1] < duration - 1e-12:
        t = np.append(t, duration)
    if not segments:
        q = np.repeat(robot.from_eye(w[0])[None], len(t), axis=0)
        zero = np.zeros_like(q)
        return TimedTrajectory(t, q, zero, zero.copy(), np.repeat(w[:1], len(t), axis=0), rate,
                               duration, w, robot, ())
    return TimedTrajectory(t, *_sample_segments(robot, segments, t, None, None), rate, duration,
                           w, robot, tuple(segments))


def _sample_segments(robot, segments, t, q_rest, q_eye_rest):
    """q, qd, qdd (M, 7) and q_eye (M, 5) at times t (M,) on the segments (clamped to their
    span: at rest past the end); with no segment, ``q_rest``/``q_eye_rest`` held at rest."""
    if not segments:
        q = np.repeat(q_rest[None], len(t), axis=0)
        return q, np.zeros_like(q), np.zeros_like(q), np.repeat(q_eye_rest[None], len(t), axis=0)
    starts = np.array([s.start_time for s in segments])
    which = np.clip(np.searchsorted(starts, t, side="right") - 1, 0, len(segments) - 1)
    out = [np.zeros((len(t), n)) for n in (7, 7, 7, 5)]
    for k, seg in enumerate(segments):
        idx = np.flatnonzero(which == k)
        if len(idx):
            for arr, val in zip(out, _evaluate(robot, seg, t[idx])):
                arr[idx] = val
    return out


def _derivatives(robot, a, delta, s):
    """q, dq/ds, d2q/ds2 (len(s), 7) on the segment by central differences."""
    q = robot.from_eye_batch(a + s[:, None] * delta)
    qp = robot.from_eye_batch(a + (s + _H)[:, None] * delta)
    qm = robot.from_eye_batch(a + (s - _H)[:, None] * delta)
    return q, (qp - qm) / (2.0 * _H), (qp - 2.0 * q + qm) / (_H * _H)


def _profile(robot, a, delta, ramp_time, limit_fraction):
    _, d1, d2 = _derivatives(robot, a, delta, np.linspace(0.0, 1.0, _SAMPLES + 1))
    v_bound = np.max(np.abs(d1), axis=0) * _SAFETY + 1e-15
    a_bound = np.max(np.abs(d2), axis=0) * _SAFETY
    vel = limit_fraction * robot.velocity_limit
    acc = limit_fraction * robot.acceleration_limit
    sd = float(np.min(vel / v_bound))
    curv = a_bound > 0.0
    if np.any(curv):
        sd = min(sd, float(np.min(np.sqrt(0.5 * acc[curv] / a_bound[curv]))))
    sdd = float(np.min((acc - a_bound * sd * sd) / v_bound))
    inp = ruckig.InputParameter(1)
    inp.current_position, inp.current_velocity, inp.current_acceleration = [0.0], [0.0], [0.0]
    inp.target_position, inp.target_velocity, inp.target_acceleration = [1.0], [0.0], [0.0]
    inp.max_velocity = [sd]
    inp.max_acceleration = [sdd]
    inp.max_jerk = [sdd / ramp_time if ramp_time > 0.0 else math.inf]
    profile = ruckig.Trajectory(1)
    result = ruckig.Ruckig(1).calculate(inp, profile)
    if result not in (ruckig.Result.Working, ruckig.Result.Finished):
        raise ValueError(f"timing: Ruckig failed on a segment ({result})")
    return profile


def _evaluate(robot, seg: _Segment, t):
    """q, qd, qdd (7) and q_eye (5) at times t within one segment."""
    s, sd, sdd = np.zeros(len(t)), np.zeros(len(t)), np.zeros(len(t))
    for i, ti in enumerate(t):
        pos, vel, acc = seg.profile.at_time(min(max(float(ti - seg.start_time), 0.0),
                                                seg.profile.duration))
        s[i], sd[i], sdd[i] = pos[0], vel[0], acc[0]
    s = np.clip(s, 0.0, 1.0)
    q, d1, d2 = _derivatives(robot, seg.a, seg.delta, s)
    return q, d1 * sd[:, None], d1 * sdd[:, None] + d2 * (sd * sd)[:, None], \
        seg.a + s[:, None] * seg.delta
