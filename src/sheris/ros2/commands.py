"""Incoming ROS 2 messages -> checked commands, or a one-line reason to refuse them.

Every parser returns the command's values in SI units or raises :class:`Refused` naming the
topic, the field and the value: unknown joint names, a wrong count, a value that is not finite,
beyond its limit, an unknown frame. Nothing here touches the robot; the node applies what
passes (and refuses, in its state machine, what the state does not allow).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.spatial.transform import Rotation

#: The frame of every Cartesian command and measurement: the eye frame E (the base frame's
#: orientation, origin at the eye centre).
EYE_FRAME = "eye"
#: CRTK operating state commands.
STATE_COMMANDS = ("enable", "disable", "pause", "resume", "home", "unhome")


class Refused(ValueError):
    """A message that is not applied; ``str()`` is the line published on ``error``."""


def _finite(topic: str, field: str, values, names=None) -> np.ndarray:
    a = np.asarray(values, dtype=float)
    bad = np.flatnonzero(~np.isfinite(a))
    if len(bad):
        i = int(bad[0])
        label = f"{field}[{i}]" + (f" ({names[i]})" if names is not None else "")
        raise Refused(f"{topic}: {label} is not finite (got {a[i]!r})")
    return a


def joint_values(topic: str, field: str, values, names, joint_names) -> np.ndarray:
    """``values`` (a JointState's ``field``, named by ``names``) as one value per joint in the
    robot's order. ``names`` empty means the robot's order; else it names each joint once."""
    values, names = list(values), list(names)
    n = len(joint_names)
    if len(values) != n:
        raise Refused(f"{topic}: expected {n} {field} values (got {len(values)})")
    if names:
        if len(names) != n:
            raise Refused(f"{topic}: expected {n} joint names or none (got {len(names)})")
        unknown = [x for x in names if x not in joint_names]
        if unknown:
            raise Refused(f"{topic}: unknown joint name {unknown[0]!r} (expected "
                          f"{', '.join(joint_names)})")
        if len(set(names)) != n:
            raise Refused(f"{topic}: a joint is named twice ({names!r})")
        values = [values[names.index(j)] for j in joint_names]
    return _finite(topic, field, values, joint_names)


class _Limits:
    """A robot's joint names and speed limits as Python values, for the checks of a 1 kHz
    stream (on floats ~2 µs, the general path's numpy ~40 µs)."""

    _of: dict = {}

    def __init__(self, robot):
        self.robot = robot  # (kept: the cache is keyed by its id)
        self.names = list(robot.joint_names)
        self.vmax = robot.velocity_limit.tolist()

    @classmethod
    def of(cls, robot) -> _Limits:
        limits = cls._of.get(id(robot))
        if limits is None or limits.robot is not robot:
            limits = cls._of[id(robot)] = cls(robot)
        return limits


def _fast_velocity(values, names, robot) -> np.ndarray | None:
    """The velocities when they are the common case: 7 finite floats within the limits, in
    the robot's order (no names, or the robot's names in its order); else None (the general
    checks then take them, and name what is wrong)."""
    limits = _Limits.of(robot)
    if names and list(names) != limits.names:
        return None
    try:
        v = [float(x) for x in values]
    except (TypeError, ValueError):
        return None
    if len(v) != len(limits.vmax) or not math.isfinite(sum(v)) \
            or not all(map(float.__le__, map(abs, v), limits.vmax)):
        return None
    return np.array(v)


def joint_velocity(topic: str, values, names, robot, field: str = "velocity") -> np.ndarray:
    """Joint velocities (m/s, rad/s), each within its speed limit."""
    qd = _fast_velocity(values, names, robot)
    if qd is not None:
        return qd
    qd = joint_values(topic, field, values, names, robot.joint_names)
    vmax = robot.velocity_limit
    over = np.flatnonzero(np.abs(qd) > vmax)
    if len(over):
        i = int(over[0])
        raise Refused(f"{topic}: {field}[{i}] ({robot.joint_names[i]}) beyond the speed limit "
                      f"±{vmax[i]:.6g} (got {qd[i]!r})")
    return qd


def joint_position(topic: str, msg, robot) -> np.ndarray:
    """Joint positions (m, rad), each within its limits."""
    q = joint_values(topic, "position", msg.position, msg.name, robot.joint_names)
    out = np.flatnonzero((q < robot.lower) | (q > robot.upper))
    if len(out):
        i = int(out[0])
        raise Refused(f"{topic}: position[{i}] ({robot.joint_names[i]}) outside the joint "
                      f"limits [{robot.lower[i]:.6g}, {robot.upper[i]:.6g}] (got {q[i]!r})")
    return q


def velocity_array(topic: str, msg, robot) -> np.ndarray:
    """A Float64MultiArray of joint velocities in the robot's order (JointGroupVelocityController)."""
    return joint_velocity(topic, msg.data, (), robot, "data")


def _frame(topic: str, msg) -> None:
    frame = msg.header.frame_id
    if frame != EYE_FRAME:
        raise Refused(f"{topic}: unknown frame {frame!r} (expected {EYE_FRAME!r})")


def tip_pose(topic: str, msg, eye) -> tuple[np.ndarray, np.ndarray]:
    """A PoseStamped in the eye frame: the tip position (m) and the tool-axis direction (the
    orientation's z axis), the position inside the eye sphere."""
    _frame(topic, msg)
    p, o = msg.pose.position, msg.pose.orientation
    position = _finite(topic, "pose.position", [p.x, p.y, p.z])
    quat = _finite(topic, "pose.orientation", [o.x, o.y, o.z, o.w])
    n = float(np.linalg.norm(quat))
    if abs(n - 1.0) > 1e-3:
        raise Refused(f"{topic}: pose.orientation is not a unit quaternion (norm {n:.6g})")
    r = float(np.linalg.norm(position))
    if r >= eye.radius:
        raise Refused(f"{topic}: pose.position {np.round(position, 6).tolist()} m lies outside "
                      f"the eye (radius {eye.radius:.6g} m)")
    direction = Rotation.from_quat(quat / n).as_matrix()[:, 2]
    return position, direction


def tip_twist(topic: str, msg, max_speed: float, max_angular_speed: float):
    """A TwistStamped in the eye frame: tip velocity (m/s) and angular velocity (rad/s),
    within the controller's tip speed limits."""
    _frame(topic, msg)
    lin, ang = msg.twist.linear, msg.twist.angular
    v = _finite(topic, "twist.linear", [lin.x, lin.y, lin.z])
    w = _finite(topic, "twist.angular", [ang.x, ang.y, ang.z])
    for field, a, limit, unit in (("twist.linear", v, max_speed, "m/s"),
                                  ("twist.angular", w, max_angular_speed, "rad/s")):
        if float(np.linalg.norm(a)) > limit:
            raise Refused(f"{topic}: {field} speed {float(np.linalg.norm(a)):.6g} {unit} beyond "
                          f"the limit {limit:.6g} {unit}")
    return v, w


def state_command(topic: str, msg) -> str:
    """A CRTK state command (StringStamped)."""
    cmd = msg.string
    if cmd not in STATE_COMMANDS:
        raise Refused(f"{topic}: unknown state command {cmd!r} (expected "
                      f"{', '.join(STATE_COMMANDS)})")
    return cmd


def pose_quaternion(R: np.ndarray) -> tuple[float, float, float, float]:
    """(x, y, z, w) of a rotation matrix (ROS order)."""
    x, y, z, w = Rotation.from_matrix(R).as_quat()
    return float(x), float(y), float(z), float(w)


def finite_or_zero(a) -> tuple[np.ndarray, bool]:
    """``a`` and True, or zeros and False when any value is not finite (invalid data)."""
    a = np.asarray(a, dtype=float)
    if np.all(np.isfinite(a)):
        return a, True
    return np.zeros_like(a), False


def check_rate(name: str, rate) -> float:
    """A publishing rate (Hz): a divisor of the 1 kHz loop, or 0 (off)."""
    if isinstance(rate, bool) or not isinstance(rate, (int, float)) or not math.isfinite(rate) \
            or rate < 0 or rate > 1000.0:
        raise ValueError(f"rate of {name}: expected 0 (off) to 1000 Hz (got {rate!r})")
    if rate and abs(1000.0 / rate - round(1000.0 / rate)) > 1e-9:
        raise ValueError(f"rate of {name}: 1000 Hz / rate must be a whole number of cycles "
                         f"(got {rate!r})")
    return float(rate)
