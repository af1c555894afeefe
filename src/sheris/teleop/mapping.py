"""Teleoperation mapping for a Phantom Omni: stylus pose increments -> tip target in the eye.

Each accepted device sample is tremor-filtered (1€ filter, position and orientation), then
mapped relative to an anchor taken when the stylus engages (first sample, clutch release,
recovery from the watchdog), so nothing jumps:

    p_tip = p_anchor + scale * R_ED (p_stylus - p_stylus_anchor)
    d_tip = R_ED (R_stylus R_stylus_anchor^T) R_ED^T d_anchor

R_ED turns device-frame vectors into the eye frame (``device_rpy``). The target then moves
toward that mapped pose at most at ``max_target_speed`` / ``max_target_angular_speed`` (a jump
of the input is slewed, never passed on), with that motion as its feed-forward velocity.

Safety: a sample that is not finite, has a non-unit quaternion or goes back in time is
rejected (counted); if no sample has been accepted for ``watchdog_timeout`` (50 ms) the mapping
has no target and the mode holds the robot. While the clutch is held the target stays put.

Force feedback: the estimated tip force, turned into the device frame, scaled by
``force_scale``, with a dead band against sensor noise and saturated at ``force_limit`` (the
Omni renders about 0.88 N continuously), as a 3-vector a device driver can send.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np
from scipy.spatial.transform import Rotation

from ..control.target import TipTarget
from ..geometry import rotation_rpy
from ..model.fields import ParameterError, Table, check_number, check_vector
from .device import DeviceSample
from .filters import OneEuroFilter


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
        force_deadband: tip forces below this (N) are not rendered.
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
    force_limit: float = 0.8

    def __post_init__(self):
        for name in ("scale", "filter_min_cutoff", "filter_d_cutoff", "watchdog_timeout",
                     "max_target_speed", "max_target_angular_speed", "force_scale",
                     "force_limit"):
            check_number(name, getattr(self, name), positive=True)
        for name in ("filter_beta", "force_deadband"):
            check_number(name, getattr(self, name), nonnegative=True)
        check_vector("device_rpy", list(self.device_rpy), 3)
        if not isinstance(self.orientation, bool):
            raise ParameterError("orientation", "expected true or false", self.orientation)

    @property
    def R_eye_device(self) -> np.ndarray:
        return rotation_rpy(self.device_rpy)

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
    ``saturated`` if it was limited; ``valid`` False when the estimate was not finite (then
    the force is zero)."""

    force_in_device: np.ndarray
    saturated: bool
    valid: bool


def force_feedback(tip_force_in_eye, config: TeleopConfig) -> ForceFeedback:
    """The device force for an estimated force on the tool tip (N, eye or base frame: they
    share their orientation): the user feels the tissue's push, scaled, dead-banded and
    saturated."""
    f = np.asarray(tip_force_in_eye, dtype=float)
    if f.shape != (3,) or not np.all(np.isfinite(f)):
        return ForceFeedback(np.zeros(3), False, False)
    n = float(np.linalg.norm(f))
    if n <= config.force_deadband:
        return ForceFeedback(np.zeros(3), False, True)
    # remove the dead band smoothly (no step at its edge)
    f = f * ((n - config.force_deadband) / n) * config.force_scale
    out = config.R_eye_device.T @ f
    m = float(np.linalg.norm(out))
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
        self.watchdog_trips = 0
        self._last_t: float | None = None
        self._engaged = False
        self._tripped = True
        self._anchor_dev = None  # (position, rotation) of the stylus at engagement
        self._anchor_tip = None  # (position, direction) of the target at engagement
        self._desired = None
        self._out = None  # (t, position, direction): the slewed target
        self._clutch = False

    # ---- input ---------------------------------------------------------------------------------
    def update(self, sample: DeviceSample) -> bool:
        """Take one device sample; False (and counted in :attr:`rejected`) if it is not usable."""
        p = np.asarray(sample.position_in_device, dtype=float)
        quat = np.asarray(sample.quaternion_in_device, dtype=float)
        t = sample.t
        ok = (isinstance(t, (int, float)) and math.isfinite(t) and p.shape == (3,)
              and quat.shape == (4,) and np.all(np.isfinite(p)) and np.all(np.isfinite(quat))
              and abs(float(np.linalg.norm(quat)) - 1.0) < 0.05
              and (self._last_t is None or t >= self._last_t))
        if not ok:
            self.rejected += 1
            return False
        self.accepted += 1
        self._last_t = float(t)
        quat = quat / np.linalg.norm(quat)
        prev = self._rot_filter.value
        if prev is not None and float(prev @ quat) < 0.0:
            quat = -quat  # keep the quaternion on one hemisphere for the filter
        p_f = self._pos_filter(t, p)
        q_f = self._rot_filter(t, quat)
        R_f = Rotation.from_quat(q_f, scalar_first=True).as_matrix()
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

    # ---- output --------------------------------------------------------------------------------
    def target(self, t: float, tip_pose_in_base) -> TipTarget | None:
        """The tip target at time t (s), or None when the robot must hold (no input within
        the watchdog timeout, or none yet)."""
        c = self.config
        if self._last_t is None or t - self._last_t > c.watchdog_timeout:
            if not self._tripped:
                self.watchdog_trips += 1
            self._tripped = True
            self._engaged = False
            self._out = None
            return None
        pose = np.asarray(tip_pose_in_base, dtype=float)
        if self._out is None:
            self._out = (t, pose[:3, 3] - self._centre, pose[:3, 2])
        t_prev, p_out, d_out = self._out
        if self._engaged and self._anchor_tip is None:
            self._anchor_tip = (p_out, d_out)
        p_goal, d_goal = p_out, d_out
        if self._engaged and not self._clutch and self._desired is not None:
            (p0, R0), (pa, da) = self._anchor_dev, self._anchor_tip
            p_dev, R_dev = self._desired
            p_goal = pa + c.scale * (self._R @ (p_dev - p0))
            if c.orientation:
                d_goal = self._R @ (R_dev @ R0.T) @ (self._R.T @ da)
        dt = max(t - t_prev, 0.0)
        p_new = _slew(p_out, p_goal, c.max_target_speed * dt)
        d_new = _slew_direction(d_out, d_goal, c.max_target_angular_speed * dt)
        velocity = (p_new - p_out) / dt if dt > 0.0 else np.zeros(3)
        self._out = (t, p_new, d_new)
        return TipTarget.make(p_new, d_new if c.orientation else None, velocity)

    @property
    def holding(self) -> bool:
        """True while the watchdog holds the robot (no recent input)."""
        return self._tripped

    @property
    def clutch(self) -> bool:
        """True while the latest sample had the clutch held."""
        return self._clutch


def _slew(current: np.ndarray, goal: np.ndarray, step: float) -> np.ndarray:
    delta = goal - current
    n = float(np.linalg.norm(delta))
    return goal if n <= step else current + delta * (step / n)


def _slew_direction(current: np.ndarray, goal: np.ndarray, step: float) -> np.ndarray:
    """Turn the unit vector current toward goal by at most ``step`` rad (about their common
    normal)."""
    goal = goal / np.linalg.norm(goal)
    axis = np.cross(current, goal)
    s = float(np.linalg.norm(axis))
    angle = math.atan2(s, float(current @ goal))
    if angle <= step or s < 1e-12:
        return goal if angle <= step else current
    return Rotation.from_rotvec(axis / s * step).apply(current)
