"""What the ROS 2 commands make the tip do: each mode turns a command into the controller's
:class:`~sheris.control.TipTarget` every cycle (so nothing bypasses the constrained
controller). ``mode.target(t, tip_pose_in_base)`` with t in s: the wall clock for the servo
modes (``wall_clock``: a streamed velocity is meant in real time), the robot's time otherwise.

- :class:`JointServo`: ``servo_jv`` / ``servo_jp`` / the Gazebo velocity commands. A joint
  reference integrates the commanded velocity (or jumps to the commanded position); the target
  is the reference's tip pose with its tip twist as feed-forward. On the RCM the tip pose fixes
  the 5 remaining degrees of freedom, so the joints follow the reference; a reference off the
  RCM is followed as far as the constraints allow.
- :class:`CartesianServo`: ``servo_cp`` (a fixed tip target) and ``servo_cv`` (a target that
  integrates the commanded tip twist, with it as feed-forward).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from ..control import TipTarget


class JointServo:
    """Servo on a joint reference (m, rad) moving at ``velocity`` (m/s, rad/s)."""

    name = "servo_j"
    servo = True
    wall_clock = True  # a streamed command is in real time, whatever the simulation's pace

    def __init__(self, robot, q):
        self.robot = robot
        self._centre = np.array(robot.eye.centre_in_base)
        self.q_ref = np.array(q, dtype=float)
        self.velocity = np.zeros(7)
        self._t = None
        self.at_limit = ""

    def set_velocity(self, qd) -> None:
        self.velocity = np.array(qd, dtype=float)

    def set_position(self, q) -> None:
        self.q_ref = np.array(q, dtype=float)
        self.velocity = np.zeros(7)

    def stop(self) -> None:
        self.velocity = np.zeros(7)

    @property
    def still(self) -> bool:
        """True when the setpoint does not move."""
        return not np.any(self.velocity)

    def target(self, t: float, tip_pose_in_base) -> TipTarget:
        r = self.robot
        if self._t is not None:
            q = self.q_ref + self.velocity * max(t - self._t, 0.0)
            clipped = np.clip(q, r.lower, r.upper)
            hit = np.flatnonzero(clipped != q)
            self.at_limit = r.joint_names[int(hit[0])] if len(hit) else ""
            if len(hit):
                self.velocity[hit] = 0.0
            self.q_ref = clipped
        self._t = t
        pose = r.forward(self.q_ref)
        J = r.jacobian(self.q_ref)
        return TipTarget.make(pose[:3, 3] - self._centre, pose[:3, 2], J[:3] @ self.velocity,
                              J[3:] @ self.velocity)


class CartesianServo:
    """Servo on a tip target in the eye frame: a pose (position, direction) that moves with the
    commanded twist (m/s, rad/s; zero for ``servo_cp``)."""

    name = "servo_c"
    servo = True
    wall_clock = True

    def __init__(self, position_in_eye, direction_in_eye):
        self.position = np.array(position_in_eye, dtype=float)
        self.direction = np.array(direction_in_eye, dtype=float)
        self.velocity = np.zeros(3)
        self.angular_velocity = np.zeros(3)
        self._t = None

    def set_pose(self, position, direction) -> None:
        self.position, self.direction = np.array(position), np.array(direction)
        self.velocity, self.angular_velocity = np.zeros(3), np.zeros(3)

    def set_twist(self, v, w) -> None:
        self.velocity, self.angular_velocity = np.array(v), np.array(w)

    def stop(self) -> None:
        self.velocity, self.angular_velocity = np.zeros(3), np.zeros(3)

    @property
    def still(self) -> bool:
        return not (np.any(self.velocity) or np.any(self.angular_velocity))

    def target(self, t: float, tip_pose_in_base) -> TipTarget:
        if self._t is not None:
            dt = max(t - self._t, 0.0)
            self.position = self.position + self.velocity * dt
            if np.any(self.angular_velocity):
                self.direction = Rotation.from_rotvec(self.angular_velocity * dt).apply(
                    self.direction)
        self._t = t
        return TipTarget.make(self.position, self.direction, self.velocity,
                              self.angular_velocity)
