"""The keyboard as a teleoperation device: keys move a virtual stylus in the device frame.

The virtual stylus goes through the same mapping as a Phantom Omni (scaling, filter, clutch,
watchdog), so the keyboard exercises the real path. Key handling is pure logic here (testable
without a terminal); :mod:`.terminal` reads the keys.

Keys (device frame D: x right, y up, z toward the user)::

    a / d    stylus left / right (-x / +x)        w / s    away / toward you (-z / +z)
    r / f    up / down (+y / -y)                  j / l    turn the stylus about y (yaw)
    i / k    tilt the stylus about x (pitch)      space    clutch on / off
    h        hold on / off                        + / -    double / halve the step
    x or q   quit
"""

from __future__ import annotations

import math

import numpy as np
from scipy.spatial.transform import Rotation

from .device import DeviceSample

MOVES = {"a": (0, -1.0), "d": (0, 1.0), "r": (1, 1.0), "f": (1, -1.0), "w": (2, -1.0),
         "s": (2, 1.0)}
TURNS = {"j": (1, 1.0), "l": (1, -1.0), "i": (0, 1.0), "k": (0, -1.0)}
#: Step limits (m of stylus motion per key press).
STEP_MIN, STEP_MAX = 0.25e-3, 8e-3


class KeyboardDevice:
    """A virtual stylus driven by keys (mutable). ``step`` in m of stylus motion per key
    press (1 mm -> 0.1 mm at the tip with the default 1:10 scaling); ``turn`` in rad."""

    def __init__(self, step: float = 1e-3, turn: float = math.radians(2.0)):
        if not STEP_MIN <= step <= STEP_MAX:
            raise ValueError(f"step: expected {STEP_MIN} to {STEP_MAX} m (got {step!r})")
        if not 0.0 < turn <= math.radians(15.0):
            raise ValueError(f"turn: expected (0, 15 deg] in rad (got {turn!r})")
        self.step, self.turn = step, turn
        self.position = np.zeros(3)
        self.rotation = Rotation.identity()
        self._quaternion = None  # (rotation, its quaternion): made when the rotation changes
        self.clutch = False
        self.hold = False
        self.quit = False

    def handle(self, key: str) -> str:
        """Apply one key; returns what it did (``"move"``, ``"turn"``, ``"clutch"``, ``"hold"``,
        ``"step"``, ``"quit"`` or ``"ignored"``)."""
        if key in MOVES:
            axis, sign = MOVES[key]
            self.position[axis] += sign * self.step
            return "move"
        if key in TURNS:
            axis, sign = TURNS[key]
            rotvec = np.zeros(3)
            rotvec[axis] = sign * self.turn
            self.rotation = Rotation.from_rotvec(rotvec) * self.rotation
            return "turn"
        if key == " ":
            self.clutch = not self.clutch
            return "clutch"
        if key == "h":
            self.hold = not self.hold
            return "hold"
        if key in ("+", "="):
            self.step = min(STEP_MAX, self.step * 2.0)
            return "step"
        if key == "-":
            self.step = max(STEP_MIN, self.step / 2.0)
            return "step"
        if key in ("x", "q", "\x1b"):
            self.quit = True
            return "quit"
        return "ignored"

    def sample(self, t: float) -> DeviceSample:
        """The virtual stylus now, as a device sample."""
        # the loop asks every cycle and scipy's as_quat costs ~100 us: one per rotation (a
        # Rotation is immutable, so the same object has the same quaternion)
        if self._quaternion is None or self._quaternion[0] is not self.rotation:
            self._quaternion = (self.rotation, self.rotation.as_quat(scalar_first=True))
        return DeviceSample.at(t, self.position, self._quaternion[1], self.clutch)
