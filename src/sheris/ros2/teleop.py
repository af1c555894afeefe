"""Teleoperation over ROS 2: a Phantom Omni / Geomagic Touch or a gamepad drives the robot
node through :class:`~sheris.teleop.TeleopMapping` (the same mapping as ``sheris teleop``:
1:10 scaling, clutch, tremor filter, slew limits, 50 ms watchdog into hold, force feedback).

- Omni (``--teleop omni``): ``omni_common``'s ``/<device>/pose`` (PoseStamped, m) and
  ``/<device>/button`` (OmniButtonEvent: the grey button is the clutch), feedback on
  ``/<device>/force_feedback`` (OmniFeedback, N, device frame); and the JHU CRTK device topics
  ``/<crtk>/measured_cp`` (PoseStamped), ``/<crtk>/button1`` (Joy: clutch), feedback on
  ``/<crtk>/servo_cf`` (WrenchStamped). Feedback is published every 2 ms (500 Hz).
- Gamepad (``--teleop joy``): ``joy_node``'s ``/joy``. The sticks move a virtual stylus (a
  velocity in the device frame), which the mapping follows; the deadman button must be held
  (released = clutch: the robot holds); the hold button holds until pressed again.

Device samples are stamped on arrival (the wall clock the control loop uses) and applied in the
control thread; while the node is not ENABLED they are dropped.
"""

from __future__ import annotations

import collections
import math
import time
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from ..control.modes import TeleopMode
from ..teleop import DeviceSample, TeleopConfig, TeleopMapping, force_feedback
from . import messages as m
from .commands import Refused

FEEDBACK_EVERY = 2  # control cycles: 500 Hz


class WallClockTeleopMode(TeleopMode):
    """TeleopMode on the wall clock (the device samples' time base)."""

    wall_clock = True


class _Teleop:
    """The part shared by the devices: mapping, mode, sample queue and feedback."""

    def __init__(self, node, config: TeleopConfig | None):
        self.node = node
        self.config = TeleopConfig() if config is None else config
        self.mapping = TeleopMapping(self.config, node.robot.eye)
        self.samples: collections.deque = collections.deque(maxlen=1000)
        self.feedback = np.zeros(3)
        self.position = np.zeros(3)
        self._trips = 0
        self._had_input = False
        node.default_mode = lambda: WallClockTeleopMode(self.mapping, node.robot.eye)
        node.cycle_hooks.append(self._cycle)

    def _cycle(self, node, state, wall, tip_force) -> None:
        if node.state != "ENABLED":
            self.samples.clear()
            self.feedback = np.zeros(3)
            self._had_input = False
            return
        trips = self.mapping.watchdog_trips
        if trips > self._trips and self._had_input:  # once per dropout of a live stream
            self.node.line("status", f"teleop: no device sample for "
                           f"{self.config.watchdog_timeout * 1e3:.0f} ms: holding; the next "
                           f"sample re-anchors")
        self._trips = trips
        self.poll(wall)
        while self.samples:
            self.mapping.update(self.samples.popleft())
            self._had_input = True
        if node.cycles % FEEDBACK_EVERY == 0:
            self.feedback = force_feedback(tip_force, self.config).force_in_device


class OmniTeleop(_Teleop):
    def __init__(self, node, config, device: str, crtk_device: str):
        super().__init__(node, config)
        self.clutch = False
        d, c = f"/{device.strip('/')}", f"/{crtk_device.strip('/')}"
        node.subscribe(f"{d}/pose", m.PoseStamped, self._on_pose)
        node.subscribe(f"{d}/button", m.OmniButtonEvent, self._on_button)
        node.subscribe(f"{c}/measured_cp", m.PoseStamped, self._on_pose)
        node.subscribe(f"{c}/button1", m.Joy, self._on_button1)
        omni = node.node.publisher(f"{d}/force_feedback", m.OmniFeedback)
        crtk = node.node.publisher(f"{c}/servo_cf", m.WrenchStamped)

        def publish(snapshot):
            f = m.Vector3(*self.feedback.tolist())
            omni.write(m.OmniFeedback(f, m.Vector3(*self.position.tolist())))
            crtk.write(m.WrenchStamped(m.Header(m.stamp(snapshot.wall)), m.Wrench(f)))
        node.extra_topics.append((FEEDBACK_EVERY, publish))

    def poll(self, wall):
        pass

    def _on_pose(self, msg):
        p, o = msg.pose.position, msg.pose.orientation
        self.position = np.array([p.x, p.y, p.z])
        # raw: the mapping rejects (and counts) non-finite or non-unit samples
        self.samples.append(DeviceSample(time.perf_counter(), self.position,
                                         np.array([o.w, o.x, o.y, o.z]), self.clutch))

    def _on_button(self, msg):
        self.clutch = bool(msg.grey_button)

    def _on_button1(self, msg):
        self.clutch = bool(msg.buttons[0]) if len(msg.buttons) else False


@dataclass(frozen=True)
class JoyMap:
    """Which /joy axes and buttons do what (indices; ``invert`` lists the inverted axes).

    Axes: ``x``, ``y``, ``z`` move the virtual stylus in the device frame (right, up, toward
    the user), ``yaw``, ``pitch`` turn it (bend the tip direction); -1 for none. Buttons:
    ``deadman`` (held to move), ``hold`` (press: hold / resume).
    """

    x: int = 0
    y: int = 1
    z: int = 4
    yaw: int = 3
    pitch: int = -1
    deadman: int = 5
    hold: int = 0
    invert: tuple[str, ...] = ()
    #: the stylus speed at full stick (m/s in the device frame; the mapping scales it 1:10)
    speed: float = 0.02
    #: its turn rate at full stick (rad/s)
    turn_rate: float = 0.5
    #: no /joy message for this long (s) -> no input (joy_node repeats at 20 Hz while held)
    timeout: float = 0.25

    AXES = ("x", "y", "z", "yaw", "pitch")
    BUTTONS = ("deadman", "hold")

    @classmethod
    def parse(cls, spec: str | None) -> JoyMap:
        """``x=0,y=1,z=4,yaw=3,pitch=-1,deadman=5,hold=0,invert=y+z``."""
        if not spec:
            return cls()
        values: dict = {}
        for part in spec.split(","):
            key, sep, value = part.strip().partition("=")
            if not sep:
                raise ValueError(f"--joy-map: expected KEY=VALUE (got {part!r})")
            if key == "invert":
                names = tuple(v for v in value.split("+") if v)
                bad = [v for v in names if v not in cls.AXES]
                if bad:
                    raise ValueError(f"--joy-map invert: unknown axis {bad[0]!r} (expected "
                                     f"{', '.join(cls.AXES)})")
                values[key] = names
            elif key in cls.AXES + cls.BUTTONS:
                try:
                    values[key] = int(value)
                except ValueError:
                    raise ValueError(f"--joy-map {key}: expected an index (got {value!r})") \
                        from None
                if values[key] < -1:
                    raise ValueError(f"--joy-map {key}: expected an index >= 0 or -1 "
                                     f"(got {value!r})")
            elif key in ("speed", "turn_rate", "timeout"):
                v = float(value)
                if not (math.isfinite(v) and v > 0):
                    raise ValueError(f"--joy-map {key}: expected a positive number "
                                     f"(got {value!r})")
                values[key] = v
            else:
                raise ValueError(f"--joy-map: unknown key {key!r}")
        return cls(**values)

    def axis(self, axes, name: str) -> float:
        i = getattr(self, name)
        if i < 0 or i >= len(axes):
            return 0.0
        v = float(axes[i])
        if not math.isfinite(v):
            raise Refused(f"/joy: axes[{i}] ({name}) is not finite (got {v!r})")
        v = max(-1.0, min(1.0, v))
        return -v if name in self.invert else v

    def button(self, buttons, name: str) -> bool:
        i = getattr(self, name)
        return 0 <= i < len(buttons) and bool(buttons[i])


class JoyTeleop(_Teleop):
    """A gamepad moving a virtual stylus, integrated every control cycle while /joy is fresh
    and the deadman is held."""

    def __init__(self, node, config, joy_map: JoyMap):
        super().__init__(node, config)
        self.map = joy_map
        self._joy = None  # (arrival, axes, buttons)
        self._hold_button = False
        self._position = np.zeros(3)
        self._rotation = Rotation.identity()
        self._t = None
        node.subscribe("/joy", m.Joy, node._guard("/joy", self._on_joy))

    def _on_joy(self, topic, msg):
        axes = [self.map.axis(msg.axes, a) for a in JoyMap.AXES]
        self._joy = (time.perf_counter(), axes, list(msg.buttons))

    def poll(self, wall):
        joy, t_prev, self._t = self._joy, self._t, wall
        if joy is None or wall - joy[0] > self.map.timeout:
            return  # no input: the mapping's watchdog holds the robot
        _, axes, buttons = joy
        pressed = self.map.button(buttons, "hold")
        if pressed and not self._hold_button:
            self.node.line("status", "joy: hold" if not getattr(self, "held", False)
                           else "joy: resume")
            self.held = not getattr(self, "held", False)
        self._hold_button = pressed
        move = self.map.button(buttons, "deadman") and not getattr(self, "held", False)
        dt = 0.0 if t_prev is None else min(max(wall - t_prev, 0.0), 0.01)
        if move:
            self._position = self._position + self.map.speed * dt * np.array(axes[:3])
            turn = self.map.turn_rate * dt * np.array([axes[4], axes[3], 0.0])  # pitch about x, yaw about y
            self._rotation = Rotation.from_rotvec(turn) * self._rotation
        w, x, y, z = np.roll(self._rotation.as_quat(), 1)
        self.samples.append(DeviceSample(wall, self._position.copy(), np.array([w, x, y, z]),
                                         not move))


def attach(node, args, config: TeleopConfig | None):
    """Teleoperation for ``sheris serve --teleop``."""
    if args.teleop == "omni":
        return OmniTeleop(node, config, args.device, args.crtk_device)
    return JoyTeleop(node, config, JoyMap.parse(args.joy_map))
