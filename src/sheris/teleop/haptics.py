"""Force feedback for the haptic device: silent without contact, smooth with it.

The FBG estimate of the tip force is noisy (about 1 mN per sample) and scaled up 50 times for
the hand, so a fixed dead band below the noise makes the device buzz. :class:`HapticFeedback`
renders the estimate in steps (N, s throughout):

1. Each estimate (:meth:`HapticFeedback.estimate`, one sample of a
   :class:`~sheris.force.ForceEstimate`): a flagged one (a fault bit, see
   :data:`CONDITIONS`) or one that is not finite is never rendered: the goal becomes zero and
   ``reason`` says why.
2. The tip force is turned from the tip frame T into the eye frame E
   (:func:`tip_force_in_eye`; E has the base frame's orientation, so the turn is the tip
   pose's rotation).
3. A first-order low-pass (cut-off ``force_filter_cutoff``) in E, with the variance of its
   output propagated from the estimate's own standard deviations:
   ``var <- (1 - a)^2 var + a^2 sigma^2``, ``sigma^2`` the sum of the per-component variances
   (the trace of the covariance: the same in every frame).
4. A dead band of ``max(force_deadband, force_deadband_sigmas * sqrt(var))``, removed smoothly
   (no step at its edge), the scale ``force_scale``, the turn into the device frame D and the
   saturation at ``force_limit``: :func:`~sheris.teleop.mapping.force_feedback`.
5. Every control cycle (:meth:`HapticFeedback.step`) the rendered force moves toward that goal
   by at most ``force_rate_limit`` per second: no step, no buzz, and a fault decays smoothly.
"""

from __future__ import annotations

import math

import numpy as np

from ..force.status import Status, format_status
from ..geometry.arrays import all_finite, norm
from .mapping import ForceFeedback, TeleopConfig, force_feedback

#: Status bits that are conditions, not faults: the outputs that remain are valid (the lateral
#: tip force without its axial part, an unknown insertion depth or sclera force). Every other
#: bit, including any added later, is a fault and silences the feedback.
CONDITIONS = (Status.AXIAL_UNOBSERVABLE | Status.DEPTH_UNKNOWN | Status.SCLERA_UNKNOWN
              | Status.SEGMENT_II_INSIDE_EYE)
_FAULTS = ~int(CONDITIONS)


def tip_force_in_eye(tip_force_in_tip, tip_pose_in_base) -> np.ndarray:
    """The force on the tip (N) from the tip frame T into the eye frame E: ``R_BT f``, the tip
    pose's rotation (E has B's orientation). ``tip_pose_in_base`` is the 4x4 tip pose."""
    R_base_tip = np.asarray(tip_pose_in_base, dtype=float)[:3, :3]
    return R_base_tip @ np.asarray(tip_force_in_tip, dtype=float)


class HapticFeedback:
    """The device force from a stream of tip-force estimates (mutable). Feed each estimate with
    :meth:`estimate`; ask :meth:`step` every control cycle for the force to render."""

    def __init__(self, config: TeleopConfig):
        if not isinstance(config, TeleopConfig):
            raise ValueError(f"config: expected a TeleopConfig (got {config!r})")
        self.config = config
        self._tau = 1.0 / (2.0 * math.pi * config.force_filter_cutoff)
        self._goal = ForceFeedback(np.zeros(3), False, True, "no estimate yet")
        self._out = np.zeros(3)
        self._t: float | None = None
        self.reset_filter()
        #: Estimates not rendered because they were flagged or not finite.
        self.rejected = 0

    def reset_filter(self) -> None:
        """Forget the filtered force (after a fault: the next estimate starts it again)."""
        self._filtered: np.ndarray | None = None
        self._variance = 0.0
        self._t_estimate: float | None = None

    @property
    def goal(self) -> ForceFeedback:
        """What the latest estimate asks the device to render (before the rate limit)."""
        return self._goal

    @property
    def deadband(self) -> float:
        """The current dead band on the filtered tip force (N)."""
        c = self.config
        return max(c.force_deadband, c.force_deadband_sigmas * math.sqrt(self._variance))

    def estimate(self, t: float, estimate, tip_pose_in_base, index: int = 0) -> ForceFeedback:
        """Take sample ``index`` of a ForceEstimate made at time t (s) with the tip at
        ``tip_pose_in_base`` (4x4); returns the new goal."""
        status = int(estimate.status[index])
        f_tip = np.asarray(estimate.tip_force_in_tip[index], dtype=float)
        std = np.asarray(estimate.tip_force_std_in_tip[index], dtype=float)
        if status & _FAULTS:
            return self.reject(f"estimate flagged: {format_status(status & _FAULTS)}")
        if not (all_finite(f_tip) and all_finite(std)):
            return self.reject("estimate not finite")
        f_eye = tip_force_in_eye(f_tip, tip_pose_in_base)
        if not all_finite(f_eye):
            return self.reject("tip pose not finite")
        var_in = float(std.dot(std))  # (numpy's inner product that @ switches to)
        if self._filtered is None or self._t_estimate is None or not t > self._t_estimate:
            if self._filtered is None:
                self._filtered, self._variance = f_eye, var_in
        else:
            dt = t - self._t_estimate
            a = dt / (dt + self._tau)
            # element by element on floats (the same operations as on the arrays)
            self._filtered = np.array([f + a * (e - f) for f, e in
                                       zip(self._filtered.tolist(), f_eye.tolist())])
            self._variance = (1.0 - a) ** 2 * self._variance + a * a * var_in
        self._t_estimate = t
        deadband = self.deadband
        goal = force_feedback(self._filtered, self.config, deadband=deadband)
        if not any(goal.force_in_device.tolist()):  # (np.any's ~3 us: on floats)
            goal = ForceFeedback(goal.force_in_device, False, True,
                                 f"no contact: {norm(self._filtered) * 1e3:.2f}"
                                 f" mN within the dead band {deadband * 1e3:.2f} mN")
        self._goal = goal
        return goal

    def reject(self, reason: str) -> ForceFeedback:
        """No usable estimate (``reason`` says why): the goal becomes zero."""
        self.rejected += 1
        self.reset_filter()
        self._goal = ForceFeedback(np.zeros(3), False, False, reason)
        return self._goal

    def step(self, t: float) -> ForceFeedback:
        """The force to render at time t (s): the goal, reached at ``force_rate_limit``."""
        dt = 0.0 if self._t is None or not t > self._t else t - self._t
        self._t = t if self._t is None else max(self._t, t)
        goal = self._goal
        delta = goal.force_in_device - self._out
        n = norm(delta)
        step = self.config.force_rate_limit * dt
        self._out = self._out + delta * (step / n) if n > step else goal.force_in_device.copy()
        return ForceFeedback(self._out.copy(), goal.saturated, goal.valid, goal.reason)

    def reset(self) -> None:
        """Zero force at once and no history (a new session)."""
        self.reset_filter()
        self._goal = ForceFeedback(np.zeros(3), False, True, "no estimate yet")
        self._out = np.zeros(3)
        self._t = None
