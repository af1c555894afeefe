"""``Trajectory``: a timed tip reference in the eye frame, with its start configuration."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..control.target import TipTarget
from ..kinematics import checks as _checks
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

    @classmethod
    def from_joints(cls, robot, name: str, t, q, qd, description: str = "",
                    config=None) -> Trajectory:
        """The tip reference of a timed joint trajectory (for instance a planned one,
        ``sheris.planning.TimedTrajectory``): times t (M,) s, uniform; joints q (M, 7) and their
        speeds qd (M, 7) in m, rad, m/s, rad/s. Positions and directions follow by forward
        kinematics, the feed-forward twist by the Jacobian, ``[v; w] = J(q) qd``. With a
        ``config`` (a :class:`~sheris.control.ControllerConfig`) the result is checked with
        :meth:`check_followable` (``ValueError`` if the controller cannot follow it)."""
        t = np.asarray(t, dtype=float)
        q = _checks.batch("q", q, 7)
        qd = _checks.batch("qd", qd, 7)
        if t.ndim != 1 or len(t) < 2 or len(t) != len(q) or len(qd) != len(q):
            raise ValueError(f"t: expected M >= 2 times matching q and qd (got {t.shape}, "
                             f"q {q.shape}, qd {qd.shape})")
        dt = np.diff(t)
        if not (np.all(np.isfinite(t)) and np.all(dt > 0.0) and np.ptp(dt) <= 1e-9 * dt[0]):
            raise ValueError(f"t: expected uniform increasing sample times (got steps "
                             f"{dt.min()!r} .. {dt.max()!r} s)")
        poses = robot.forward_batch(q)
        twist = np.einsum("nij,nj->ni", robot.jacobian_batch(q), qd)
        samples = TimedSamples(t=t - t[0], position=robot.eye.to_eye(poses[:, :3, 3]),
                               direction=poses[:, :3, 2].copy(), velocity=twist[:, :3],
                               angular_velocity=twist[:, 3:], segment=np.zeros(len(t), int))
        trajectory = cls(name, description, samples, q[0].copy(), q.copy(), samples.t.copy(),
                         (name,), float(dt[0]))
        if config is not None:
            trajectory.check_followable(robot, config, qd)
        return trajectory

    def check_followable(self, robot, config, qd_reference=None) -> None:
        """``ValueError`` naming the field, the value, when and the limit if this reference
        asks more than the controller under ``config`` (a
        :class:`~sheris.control.ControllerConfig`) can give while keeping room for its
        feedback: a tip speed (m/s) above ``reference_fraction * max_tip_speed``, an angular
        speed of the direction (rad/s) above ``reference_fraction * max_tip_angular_speed``,
        or a joint speed along :attr:`q_reference` above ``reference_fraction`` of the box's
        (``speed_fraction`` of the joint's limit). ``qd_reference`` (M, 7), if given, are
        the joint speeds at ``q_reference_t``; otherwise they are differentiated from
        :attr:`q_reference`. A reference at the controller's own limits saturates the joints
        and leaves a growing tracking error: refused here, before it runs."""
        f = config.reference_fraction
        s = self.samples
        if len(self.q_reference) >= 2:
            qd = (np.gradient(self.q_reference, self.q_reference_t, axis=0)
                  if qd_reference is None else np.asarray(qd_reference, dtype=float))
            box = config.speed_fraction * np.asarray(robot.velocity_limit, dtype=float)
            ratio = np.abs(qd) / box
            i, j = np.unravel_index(int(np.argmax(ratio)), ratio.shape)
            if ratio[i, j] > f:
                raise ValueError(
                    f"{self.name}: q_reference: joint {robot.joint_names[j]} speed "
                    f"{float(qd[i, j]):.6g} at t = {float(self.q_reference_t[i]):.3f} s exceeds "
                    f"reference_fraction ({f!r}) of the controller's box ({float(box[j]):.6g}, "
                    f"speed_fraction times its limit)")
        for field, values, limit, unit in (
                ("velocity", s.velocity, config.max_tip_speed, "m/s"),
                ("angular_velocity", s.angular_velocity, config.max_tip_angular_speed, "rad/s")):
            speed = np.linalg.norm(values, axis=1)
            k = int(np.argmax(speed))
            if speed[k] > f * limit:
                raise ValueError(
                    f"{self.name}: {field}: the reference's tip speed {float(speed[k]):.6g} "
                    f"{unit} at t = {float(s.t[k]):.3f} s exceeds reference_fraction ({f!r}) of "
                    f"the controller's {'max_tip_speed' if field == 'velocity' else 'max_tip_angular_speed'} "
                    f"({limit!r} {unit})")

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
