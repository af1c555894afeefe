"""Scripted scenes for demos, videos and benchmarks: the tip drawing a circle through the RCM
(:class:`CircleController`), and start configurations (:func:`start_configuration`, the tip
pressing the retina: :func:`retina_contact_configuration`).

Resolved-rate control in eye coordinates (``Robot.tip_jacobian_eye``: the shaft stays on the
trocar by construction), with position feedback on the tip and on the RCM error. Commands are
scaled down together, never clipped per joint, if they would exceed a speed limit.

:meth:`CircleController.check` refuses, before a run, a circle that leaves the reachable and
valid workspace (the tip outside the eye, an unreachable point, a joint limit, a keep-out) or
that needs joints faster than their limits: the same checks as the standard trajectories'
(``sheris.trajectories``), so a bad circle fails with its reason instead of being simulated
with a large tip error.
"""

from __future__ import annotations

import math

import numpy as np

from ..kinematics import checks
from ..kinematics.robot import Robot
from ..model.fields import check_number

#: Points per circle at which :meth:`CircleController.check` solves the inverse kinematics.
CHECK_POINTS = 180

#: Nominal start in eye coordinates: 8 mm of shaft inside the eye, shaft rolled and pitched
#: toward the posterior pole, the snake straight.
START_EYE = (0.008, 0.45, -0.25, 0.0, 0.0)


class CircleController:
    """``controller(state) -> qd``: the tip follows a horizontal circle (base x-y plane) of
    ``radius`` (m) in ``period`` (s), starting and ending at ``start_tip`` (m, base frame).

    ``gain`` (1/s) pulls the tip back onto the circle; ``rcm_gain`` (1/s) the shaft back onto
    the trocar."""

    def __init__(self, robot: Robot, start_tip, radius: float = 0.001, period: float = 5.0,
                 gain: float = 5.0, rcm_gain: float = 20.0):
        for name, value in (("radius", radius), ("period", period), ("gain", gain),
                            ("rcm_gain", rcm_gain)):
            check_number(name, value, positive=True)
        self.robot = robot
        self.start_tip = checks.vector("start_tip", start_tip, 3)
        self.radius, self.period, self.gain, self.rcm_gain = radius, period, gain, rcm_gain
        # The circle's centre lies -radius along x of the start: the tip starts on it.
        self.centre = self.start_tip - np.array([radius, 0.0, 0.0])

    def reference(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """Tip position (m) and velocity (m/s) on the circle at time ``t`` (s)."""
        w = 2.0 * math.pi / self.period
        c, s = math.cos(w * t), math.sin(w * t)
        p = self.centre + self.radius * np.array([c, s, 0.0])
        v = self.radius * w * np.array([-s, c, 0.0])
        return p, v

    def positions(self, t) -> np.ndarray:
        """Tip positions (N, 3) on the circle at times ``t`` (N,) s (m, base frame)."""
        w_t = 2.0 * math.pi / self.period * np.asarray(t, dtype=float)
        return self.centre + self.radius * np.stack(
            [np.cos(w_t), np.sin(w_t), np.zeros_like(w_t)], axis=-1)

    def check(self, q_start, config=None, points: int = CHECK_POINTS) -> np.ndarray:
        """Joints (points + 1, 7) along one circle from ``q_start`` (7,), by position inverse
        kinematics seeded by the previous point; ``ValueError`` with the reason if the circle
        leaves the reachable, valid workspace: a point outside the eye (beyond the retina
        margin), not reachable, outside the joint limits or too close to the lens or the
        light pipe (``config``: a ``ControllerConfig`` for the clearances; default its
        defaults), or if following it needs a joint beyond its speed limit."""
        robot, eye = self.robot, self.robot.eye
        t = np.linspace(0.0, self.period, int(points) + 1)
        tips = self.positions(t)
        depth = eye.depth_inside(tips)
        worst = int(np.argmin(depth))
        if depth[worst] < eye.retina_margin:
            raise ValueError(
                f"radius: a circle of {self.radius!r} m leaves the eye: at t = {t[worst]:.3f} s "
                f"the tip would be {(eye.retina_margin - depth[worst]) * 1e3:.3g} mm beyond the "
                f"retina margin ({eye.radius * 1e3:.3g} mm eye, "
                f"{eye.retina_margin * 1e3:.3g} mm margin)")
        q = np.empty((len(t), 7))
        q[0] = checks.vector("q_start", q_start, 7)
        for i in range(1, len(t)):
            r = robot.solve_ik_position(eye.to_eye(tips[i]), seed=q[i - 1])
            if not r.converged:
                raise ValueError(f"radius: a circle of {self.radius!r} m is not reachable at "
                                 f"t = {t[i]:.3f} s ({r.status})")
            q[i] = r.q
        from ..control import ControllerConfig  # the layers above the simulation's core
        from ..trajectories.standard import check_clearances

        config = ControllerConfig() if config is None else config
        check_clearances(robot, config, f"radius: a circle of {self.radius!r} m", q, t)
        speed = np.abs(np.gradient(q, t, axis=0)) / robot.velocity_limit
        ratio = float(speed.max())
        if ratio > 1.0:
            j = int(np.argmax(speed.max(axis=0)))
            raise ValueError(f"period: a circle of {self.radius!r} m in {self.period!r} s needs "
                             f"{robot.joint_names[j]} at {ratio:.2f}x its speed limit: give a "
                             f"period of at least {self.period * ratio:.3g} s "
                             f"(got {self.period!r})")
        return q

    def __call__(self, state) -> np.ndarray:
        robot = self.robot
        q = np.asarray(state.q)
        p_ref, v_ref = self.reference(state.t)
        v = v_ref + self.gain * (p_ref - state.tip_pose[:3, 3])
        q_eye, _ = robot.to_eye(q)
        J = robot.tip_jacobian_eye(q_eye)[:3]
        qd = robot.from_eye_jacobian(q_eye) @ (np.linalg.pinv(J) @ v)
        e, J_e = robot.rcm_error_vector(q)
        qd -= self.rcm_gain * (np.linalg.pinv(J_e) @ e)
        scale = float(np.max(np.abs(qd) / robot.velocity_limit))
        return qd / scale if scale > 1.0 else qd


def start_configuration(robot: Robot) -> np.ndarray:
    """Joints of :data:`START_EYE` (within the limits of the nominal robot)."""
    q0 = robot.from_eye(START_EYE)
    if not robot.within_limits(q0):
        raise ValueError(f"START_EYE: outside this robot's joint limits (got q = {q0.tolist()!r})")
    return q0


def retina_contact_configuration(robot: Robot, depth: float, bend=(0.0, 0.0)) -> np.ndarray:
    """Joints on the RCM with the snake bent by ``bend`` = (pitch, yaw) (rad) from the roll and
    pitch of :data:`START_EYE`, inserted until the tip lies ``depth`` (m) beyond the retina
    sphere (negative: that far inside it), by bisection on the insertion (0 to 30 mm).
    ``ValueError`` if that depth is not reached there or the joints leave their limits."""
    check_number("depth", depth)
    q_eye = np.array(START_EYE, dtype=float)
    q_eye[3:5] = checks.vector("bend", bend, 2)
    eye = robot.eye

    def beyond(insertion: float) -> float:
        q_eye[0] = insertion
        tip = robot.forward(robot.from_eye(q_eye))[:3, 3]
        return float(np.linalg.norm(tip - eye.centre_in_base)) - eye.radius

    lo, hi = 0.0, 0.03
    for _ in range(100):
        mid = 0.5 * (lo + hi)
        if beyond(mid) < depth:
            lo = mid
        else:
            hi = mid
    q = robot.from_eye(q_eye)
    if abs(beyond(q_eye[0]) - depth) > 1e-9 or not robot.within_limits(q):
        raise ValueError(f"depth: the tip cannot reach {depth!r} m beyond the retina with the "
                         f"snake bent by {tuple(bend)!r} within the joint limits")
    return q
