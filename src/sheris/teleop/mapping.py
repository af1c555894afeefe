"""Teleoperation mapping for a Phantom Omni: stylus pose increments -> tip target in the eye.

Each accepted device sample is tremor-filtered (1€ filter, position and orientation), then
mapped relative to an anchor taken when the stylus engages (first sample, clutch release,
recovery from the watchdog, which also restarts the filters: the stylus may have moved or
turned while nobody listened), so nothing jumps:

    p_tip = p_anchor + scale * R_ED (p_stylus - p_stylus_anchor)
    d_tip = R_ED (R_stylus R_stylus_anchor^T) R_ED^T d_anchor

R_ED turns device-frame vectors into the eye frame (``device_rpy``). The target then moves
toward that mapped pose at most at ``max_target_speed`` / ``max_target_angular_speed`` (a jump
of the input is slewed, never passed on), with that motion as its feed-forward velocity.

Safety: a sample that is not finite, has a non-unit quaternion, lies outside any device's
reach (:data:`DEVICE_REACH`), goes back in time or comes from the future of the control clock
is rejected (counted by reason in :attr:`TeleopMapping.rejections`); if no sample has been
accepted for ``watchdog_timeout`` (50 ms) the mapping has no target and the mode holds the
robot. While the clutch is held the target stays put. The mapping owns every array it keeps
(it copies what it is given: a simulation's poses are read-only views).

Force feedback: the estimated tip force in the eye frame, scaled by ``force_scale``, with a
dead band against sensor noise, turned into the device frame and saturated at ``force_limit``
(the Omni renders about 0.88 N continuously), as a 3-vector a device driver can send
(:func:`force_feedback`); :class:`~sheris.teleop.haptics.HapticFeedback` filters the estimates,
sets the dead band from their propagated std and limits the rate.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np

from ..control.target import TipTarget
from ..geometry import rotation_rpy
from ..geometry.arrays import all_finite, norm
from ..model.fields import ParameterError, Table, check_number, check_vector
from .device import DeviceSample
from .filters import OneEuroFilter

#: A stylus position farther than this from the device's origin (m) is a glitch, not a pose:
#: haptic devices reach a few decimetres (a Phantom Omni about 0.16 m by 0.12 m by 0.07 m).
DEVICE_REACH = 1.0


@dataclass(frozen=True)
class TeleopConfig:
    """Settings of the mapping (SI units).

    Attributes:
        scale: tip motion per stylus motion (0.1: 1:10).
        device_rpy: fixed-axis roll, pitch, yaw (rad) of the device frame D in the eye frame E
            (``R_ED = Rz Ry Rx``). Default: D's x (right) -> E's x, y (up) -> E's z (toward the
            microscope), z (toward the user) -> E's -y.
        orientation: map the stylus orientation to the tip direction (else position only).
        filter_min_cutoff, filter_beta, filter_d_cutoff: the 1€ filter (Hz, s/m, Hz) on the
            stylus position (the orientation filter uses the same cut-offs, beta per rad/s).
        watchdog_timeout: no accepted sample for this long (s) -> hold.
        max_target_speed, max_target_angular_speed: slew limits of the target (m/s, rad/s).
        force_scale: device force per tip force (N/N).
        force_deadband: tip forces below this (N) are never rendered (the dead band's floor).
        force_deadband_sigmas: the dead band in standard deviations of the filtered estimate
            (its std propagated from the estimator's); the larger of the two applies.
        force_filter_cutoff: cut-off of the low-pass on the estimated tip force (Hz).
        force_rate_limit: the device force changes at most this fast (N/s).
        force_limit: the device force's saturation (N).
    """

    scale: float = 0.1
    device_rpy: tuple[float, float, float] = (math.pi / 2.0, 0.0, 0.0)
    orientation: bool = True
    filter_min_cutoff: float = 1.5
    filter_beta: float = 10.0
    filter_d_cutoff: float = 1.0
    watchdog_timeout: float = 0.05
    max_target_speed: float = 3e-3
    max_target_angular_speed: float = 0.5
    force_scale: float = 50.0
    force_deadband: float = 0.5e-3
    force_deadband_sigmas: float = 5.0
    force_filter_cutoff: float = 3.0
    force_rate_limit: float = 5.0
    force_limit: float = 0.8

    def __post_init__(self):
        for name in ("scale", "filter_min_cutoff", "filter_d_cutoff", "watchdog_timeout",
                     "max_target_speed", "max_target_angular_speed", "force_scale",
                     "force_filter_cutoff", "force_rate_limit", "force_limit"):
            check_number(name, getattr(self, name), positive=True)
        for name in ("filter_beta", "force_deadband", "force_deadband_sigmas"):
            check_number(name, getattr(self, name), nonnegative=True)
        check_vector("device_rpy", list(self.device_rpy), 3)
        if not isinstance(self.orientation, bool):
            raise ParameterError("orientation", "expected true or false", self.orientation)
        # made once (read-only): the feedback turns every estimate into the device frame
        R = rotation_rpy(self.device_rpy)
        R.setflags(write=False)
        object.__setattr__(self, "_R_eye_device", R)

    @property
    def R_eye_device(self) -> np.ndarray:
        """R_ED (3x3): device-frame vectors into the eye frame (a new array)."""
        return self._R_eye_device.copy()

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], path: str = "teleop") -> TeleopConfig:
        """A configuration from a parsed TOML table; unknown keys are errors."""
        t = Table(dict(data), path)
        values: dict[str, Any] = {}
        for f in dataclasses.fields(cls):
            if not t.has(f.name):
                continue
            if f.name == "device_rpy":
                values[f.name] = t.vector(f.name, 3)
            elif f.name == "orientation":
                v = t.raw(f.name)
                if not isinstance(v, bool):
                    raise ParameterError(f"{path}.orientation", "expected true or false", v)
                values[f.name] = v
            else:
                values[f.name] = t.number(f.name)
        t.finish()
        try:
            return cls(**values)
        except ParameterError as exc:
            raise ParameterError(f"{path}.{exc.field}", str(exc).split(": ", 1)[1]
                                 .rsplit(" (got ", 1)[0], exc.value) from None


@dataclass(frozen=True)
class ForceFeedback:
    """Force for the device to render: ``force_in_device`` (3,) N in the device frame;
    ``saturated`` if it was limited; ``valid`` False when the estimate could not be rendered
    (not finite, or flagged: then the force is zero, or decays to zero at the rate limit);
    ``reason`` says why the force is zero or held back (empty when it is rendered as is)."""

    force_in_device: np.ndarray
    saturated: bool
    valid: bool
    reason: str = ""


def force_feedback(tip_force_in_eye, config: TeleopConfig,
                   deadband: float | None = None) -> ForceFeedback:
    """The device force for an estimated force on the tool tip in the eye frame E (N; see
    :func:`~sheris.teleop.haptics.tip_force_in_eye` for an estimate in the tip frame): the user
    feels the tissue's push, dead-banded (``deadband`` N, default ``config.force_deadband``),
    scaled and saturated. Memoryless: :class:`~sheris.teleop.haptics.HapticFeedback` adds the
    filter, the dead band from the estimate's std and the rate limit."""
    f = np.asarray(tip_force_in_eye, dtype=float)
    if f.shape != (3,) or not all_finite(f):
        return ForceFeedback(np.zeros(3), False, False, "estimate not finite")
    band = config.force_deadband if deadband is None else float(deadband)
    n = norm(f)
    if n <= band:
        return ForceFeedback(np.zeros(3), False, True, "within the dead band")
    # remove the dead band smoothly (no step at its edge)
    f = f * ((n - band) / n) * config.force_scale
    out = config._R_eye_device.T @ f
    m = norm(out)
    if m > config.force_limit:
        return ForceFeedback(out * (config.force_limit / m), True, True)
    return ForceFeedback(out, False, True)


class TeleopMapping:
    """Device samples in, tip targets out (mutable). Feed samples with :meth:`update`; ask
    :meth:`target` every control cycle (same clock as the samples' ``t``)."""

    def __init__(self, config: TeleopConfig, eye):
        if not isinstance(config, TeleopConfig):
            raise ValueError(f"config: expected a TeleopConfig (got {config!r})")
        self.config = config
        self._R = config.R_eye_device
        self._centre = np.array(eye.centre_in_base)
        c = config
        self._pos_filter = OneEuroFilter(c.filter_min_cutoff, c.filter_beta, c.filter_d_cutoff)
        # orientation: beta per rad/s of quaternion-component rate (~half the angular speed)
        self._rot_filter = OneEuroFilter(c.filter_min_cutoff, c.filter_beta * 0.01,
                                         c.filter_d_cutoff)
        self.accepted = 0
        self.rejected = 0
        #: Rejected samples by reason: malformed, not_finite, out_of_reach, bad_quaternion,
        #: backwards, future.
        self.rejections: dict[str, int] = {}
        self.watchdog_trips = 0
        self._last_t: float | None = None
        self._clock: float | None = None  # the latest control time seen by target()
        self._engaged = False
        self._tripped = True
        self._anchor_dev = None  # (position, rotation) of the stylus at engagement
        self._anchor_tip = None  # (position, direction) of the target at engagement
        self._desired = None
        self._out = None  # (t, position, direction): the slewed target
        self._anchor_cache = None  # (anchor_dev, anchor_tip, their terms): _anchor_terms
        self._clutch = False

    # ---- input ---------------------------------------------------------------------------------
    def update(self, sample: DeviceSample) -> bool:
        """Take one device sample; False (and counted in :attr:`rejected` and, by reason, in
        :attr:`rejections`) if it is not usable. Never raises on a bad sample."""
        reason, p, quat, quat_norm = self._check(sample)
        if reason:
            self.rejected += 1
            self.rejections[reason] = self.rejections.get(reason, 0) + 1
            return False
        t = float(sample.t)
        p = np.array(p)  # the mapping's own copy
        self.accepted += 1
        self._last_t = t
        if self._tripped:  # back after the watchdog: what the filters remember is stale (the
            self._pos_filter.reset()  # stylus may have moved or turned meanwhile), and the
            self._rot_filter.reset()  # new anchor takes the stylus as it is now
        quat = quat / quat_norm  # a new array
        prev = self._rot_filter.value
        if prev is not None and float(prev.dot(quat)) < 0.0:
            quat = -quat  # keep the quaternion on one hemisphere for the filter
        p_f = self._pos_filter(t, p)
        q_f = self._rot_filter(t, quat)
        R_f = _quaternion_matrix(q_f)
        self._clutch = bool(sample.clutch)
        self._tripped = False  # fresh input: the watchdog (in target) restarts from here
        if self._clutch:
            self._engaged = False
            return True
        if not self._engaged:
            self._anchor_dev = (p_f, R_f)
            self._anchor_tip = None if self._out is None else (self._out[1], self._out[2])
            self._engaged = True
        self._desired = (p_f, R_f)
        return True

    def _check(self, sample) -> tuple[str, Any, Any, float]:
        """Why a sample is not usable (a key of :attr:`rejections`), or "" if it is; with its
        position (3,) and quaternion (4,) as float arrays (they may be the sample's own) and
        the quaternion's norm, when it gets that far."""
        try:
            t = sample.t
            p = np.asarray(sample.position_in_device, dtype=float)
            quat = np.asarray(sample.quaternion_in_device, dtype=float)
        except (AttributeError, TypeError, ValueError):
            return "malformed", None, None, 0.0
        if (not isinstance(t, (int, float)) or isinstance(t, bool) or p.shape != (3,)
                or quat.shape != (4,)):
            return "malformed", p, quat, 0.0
        # on Python floats: numpy's all/max/norm cost ~5 us each on 3 or 4 numbers, per sample
        p_list, q_list = p.tolist(), quat.tolist()
        if not (math.isfinite(t) and all(map(math.isfinite, p_list))
                and all(map(math.isfinite, q_list))):
            return "not_finite", p, quat, 0.0
        if max(map(abs, p_list)) > DEVICE_REACH or norm(p) > DEVICE_REACH:
            return "out_of_reach", p, quat, 0.0  # (the max first: a huge vector's norm overflows)
        if max(map(abs, q_list)) > 2.0:  # (before the norm, which would overflow)
            return "bad_quaternion", p, quat, 0.0
        n = norm(quat)
        if not abs(n - 1.0) < 0.05:
            return "bad_quaternion", p, quat, n
        if self._last_t is not None and t < self._last_t:
            return "backwards", p, quat, n
        if self._clock is not None and t > self._clock + self.config.watchdog_timeout:
            # a sample from the future would keep the watchdog fed while every real sample
            # after it is rejected as going back in time
            return "future", p, quat, n
        return "", p, quat, n

    # ---- output --------------------------------------------------------------------------------
    def target(self, t: float, tip_pose_in_base) -> TipTarget | None:
        """The tip target at time t (s), or None when the robot must hold (no input within
        the watchdog timeout, or none yet)."""
        c = self.config
        if self.watchdog(t):
            return None
        pose = np.asarray(tip_pose_in_base, dtype=float)
        if self._out is None:  # copies: the pose may be a read-only view that changes
            self._out = (t, pose[:3, 3] - self._centre, _unit(pose[:3, 2]))
        t_prev, p_out, d_out = self._out
        if self._engaged and self._anchor_tip is None:
            self._anchor_tip = (p_out, d_out)
        p_goal, d_goal = p_out, d_out
        if self._engaged and not self._clutch and self._desired is not None:
            (p0, _), (pa, _) = self._anchor_dev, self._anchor_tip
            p_dev, R_dev = self._desired
            p_goal = pa + c.scale * (self._R @ (p_dev - p0))
            if c.orientation:
                R0_T, da_in_device = self._anchor_terms()
                d_goal = self._R @ (R_dev @ R0_T) @ da_in_device
        dt = max(t - t_prev, 0.0)
        p_new = _slew(p_out, p_goal, c.max_target_speed * dt)
        d_new = _slew_direction(d_out, d_goal, c.max_target_angular_speed * dt)
        velocity = (p_new - p_out) / dt if dt > 0.0 else np.zeros(3)
        self._out = (t, p_new, d_new)
        return TipTarget.make(p_new, d_new if c.orientation else None, velocity)

    def _anchor_terms(self) -> tuple[np.ndarray, np.ndarray]:
        """R0^T and R_ED^T d_anchor of the orientation map: fixed while the anchors are (the
        same products, made once per engagement instead of every cycle)."""
        key = self._anchor_dev, self._anchor_tip
        if self._anchor_cache is None or self._anchor_cache[0] is not key[0] \
                or self._anchor_cache[1] is not key[1]:
            (_, R0), (_, da) = key
            self._anchor_cache = (*key, (R0.T, self._R.T @ da))
        return self._anchor_cache[2]

    def watchdog(self, t: float) -> bool:
        """Advance the clock to t (s) and check the watchdog: True (and disengaged, counted
        once per trip) when there is no input within the timeout. :meth:`target` starts with
        it; a cycle that computes no target (its measurement not believed) calls it alone, so
        that the hold starts on time whatever else the cycle does."""
        c = self.config
        self._clock = t if self._clock is None else max(self._clock, t)
        if self._last_t is not None and self._last_t > t + c.watchdog_timeout:
            self._last_t = None  # taken before the clock was known, from the future: no input
        if self._last_t is None or t - self._last_t > c.watchdog_timeout:
            if not self._tripped:
                self.watchdog_trips += 1
            self._tripped = True
            self.disengage()
            return True
        return False

    def disengage(self) -> None:
        """Forget the slewed target and the anchors: the next target starts again at the
        tip's pose, re-anchored (after the watchdog, or after a cycle that failed)."""
        self._engaged = False
        self._out = None
        self._anchor_tip = None

    @property
    def holding(self) -> bool:
        """True while the watchdog holds the robot (no recent input)."""
        return self._tripped

    @property
    def last_sample_time(self) -> float | None:
        """Time (s) of the latest accepted sample (the watchdog's reference), or None."""
        return self._last_t

    @property
    def clutch(self) -> bool:
        """True while the latest sample had the clutch held."""
        return self._clutch


def _slew(current: np.ndarray, goal: np.ndarray, step: float) -> np.ndarray:
    delta = goal - current
    n = norm(delta)
    return goal if n <= step else current + delta * (step / n)


def _unit(v) -> np.ndarray:
    """A new unit vector along v (ValueError if v is zero or not finite)."""
    v = np.asarray(v, dtype=float)  # (the division makes the new array)
    n = norm(v)
    if not (math.isfinite(n) and n > 1e-12):
        raise ValueError(f"direction: expected a finite non-zero vector (got {v.tolist()!r})")
    return v / n


def _slew_direction(current: np.ndarray, goal: np.ndarray, step: float) -> np.ndarray:
    """Turn the unit vector current toward goal by at most ``step`` rad (about their common
    normal); returns a new array."""
    goal = _unit(goal)
    axis = _cross(current, goal)
    # (a vector's .dot is numpy's inner product that ``@`` switches to, at half its cost)
    s = math.sqrt(float(axis.dot(axis)))
    angle = math.atan2(s, float(current.dot(goal)))
    if angle <= step:
        return goal
    if s < 1e-12:  # opposite: no common normal, stay (the goal is 180 deg away)
        return np.array(current, dtype=float)
    # rotation about the unit normal k = axis / s, which is perpendicular to current:
    # R current = cos(step) current + sin(step) (k x current), element by element on floats
    # (the same operations as on the arrays)
    k0, k1, k2 = (a / s for a in axis.tolist())
    c0, c1, c2 = np.asarray(current, dtype=float).tolist()
    cos, sin = math.cos(step), math.sin(step)
    return np.array([cos * c0 + sin * (k1 * c2 - k2 * c1), cos * c1 + sin * (k2 * c0 - k0 * c2),
                     cos * c2 + sin * (k0 * c1 - k1 * c0)])


def _cross(a, b) -> np.ndarray:
    """a x b of two 3-vectors (numpy's cross costs ~20x more for one pair)."""
    a0, a1, a2 = np.asarray(a, dtype=float).tolist()
    b0, b1, b2 = np.asarray(b, dtype=float).tolist()
    return np.array([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0])


def _quaternion_matrix(quat) -> np.ndarray:
    """The rotation matrix of a quaternion (w, x, y, z), normalised first."""
    w, x, y, z = np.asarray(quat, dtype=float).tolist()
    n = w * w + x * x + y * y + z * z
    s = 2.0 / n
    return np.array([
        [1.0 - s * (y * y + z * z), s * (x * y - w * z), s * (x * z + w * y)],
        [s * (x * y + w * z), 1.0 - s * (x * x + z * z), s * (y * z - w * x)],
        [s * (x * z - w * y), s * (y * z + w * x), 1.0 - s * (x * x + y * y)]])
