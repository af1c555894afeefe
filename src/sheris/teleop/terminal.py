"""Keyboard teleoperation in a terminal (curses; works over SSH), the simulation in real time.

Every frame (20 ms of simulated and wall time) the pending keys go to the
:class:`~sheris.teleop.keyboard.KeyboardDevice`, its stylus sample to the session, which runs
the 20 control cycles of the frame; then the screen shows the tip's position and direction,
the errors, the clearances, the mode and the force feedback the device would render. Positions
and directions are in the eye frame E, and the key legend names the E axis each key moves the
tip along or turns its direction about (from the mapping's device-to-eye rotation), so legend
and display agree.
"""

from __future__ import annotations

import curses
import math
import time

import numpy as np

from .keyboard import MOVES, TURNS, KeyboardDevice
from .mapping import TeleopConfig
from .session import TeleopSession

FRAME = 0.02  # s


def _axis_name(v: np.ndarray) -> str:
    """``+x``, ``-z``, ... for a vector along an axis of the eye frame, else its components."""
    k = int(np.argmax(np.abs(v)))
    if abs(v[k]) > 0.99 * np.linalg.norm(v):
        return ("+" if v[k] > 0 else "-") + "xyz"[k]
    return "(" + " ".join(f"{c:+.2f}" for c in v) + ")"


def key_effects(config: TeleopConfig) -> dict[str, str]:
    """What each motion key does in the eye frame E, the frame the screen shows: ``"+y"`` for
    a key that moves the tip along +y_E, ``"about +z"`` for one that turns its direction
    about +z_E (from the device frame through ``config.device_rpy``)."""
    R = config.R_eye_device
    out = {k: _axis_name(R[:, axis] * sign) for k, (axis, sign) in MOVES.items()}
    out.update({k: "about " + _axis_name(R[:, axis] * sign) for k, (axis, sign) in TURNS.items()})
    return out


def legend(config: TeleopConfig) -> list[str]:
    """The key legend (two lines) in the eye frame's axes, those the screen shows."""
    e = key_effects(config)
    moves = "  ".join(f"{a}/{b} {e[a]}/{e[b]}" for a, b in (("a", "d"), ("w", "s"), ("r", "f")))
    turns = "  ".join(f"{a}/{b} {e[a]}/{e[b][6:]}" for a, b in (("j", "l"), ("i", "k")))
    return [f"keys, eye frame: move the tip {moves}   turn its direction {turns}",
            "space clutch  h hold  +/- step  x quit"]


def direction_angles(direction_in_eye) -> tuple[float, float]:
    """The tip direction's tilt from the eye's -z (the view axis, toward the posterior pole)
    and its azimuth about z from +x (rad); the azimuth is 0 when the tilt is."""
    d = np.asarray(direction_in_eye, dtype=float)
    d = d / np.linalg.norm(d)
    tilt = math.acos(max(-1.0, min(1.0, -float(d[2]))))
    azimuth = math.atan2(float(d[1]), float(d[0])) if math.hypot(d[0], d[1]) > 1e-9 else 0.0
    return tilt, azimuth


def status_lines(session: TeleopSession, device: KeyboardDevice) -> list[str]:
    """The screen's text (mm, mrad, deg, mN for reading), every vector in the eye frame E (x,
    y, z as in the legend), but the force feedback, in the device frame it is rendered in."""
    s = session.status()
    c = s["clearances"]
    p = s["tip_in_eye"] * 1e3
    d = np.asarray(s["direction"], dtype=float)
    tilt, azimuth = direction_angles(d)
    ff = s["force_feedback"]
    mode = "HOLD" if s["holding"] else "teleop"
    lines = [
        f"sheris teleop   t = {s['t']:7.2f} s   mode: {mode}   clutch: "
        f"{'ON' if s['clutch'] else 'off'}   controller: {s['status']}",
        f"tip in eye [mm]: x {p[0]:+7.3f}  y {p[1]:+7.3f}  z {p[2]:+7.3f}   RCM error: "
        f"{s['rcm_error'] * 1e6:6.2f} um   step: {device.step * 1e3:.2f} mm (stylus)",
        f"tip direction in eye: x {d[0]:+.3f}  y {d[1]:+.3f}  z {d[2]:+.3f}   tilt from -z "
        f"{math.degrees(tilt):5.1f} deg  azimuth {math.degrees(azimuth):+6.1f} deg",
    ]
    if s["message"]:
        lines.append(f"controller message: {s['message']}")
    if c is not None:
        lines.append(f"clearance [mm]: retina {c.retina * 1e3:6.3f}  lens {c.lens * 1e3:6.3f}  "
                     f"light pipe {c.light_pipe * 1e3:6.3f}")
    lines.append(f"force feedback [N, device]: {ff[0]:+.3f} {ff[1]:+.3f} {ff[2]:+.3f}"
                 f"{'  (saturated)' if s['feedback_saturated'] else ''}"
                 f"{'  ' + s['feedback_reason'] if s['feedback_reason'] else ''}")
    lines.append(f"samples accepted {s['accepted']}, rejected {s['rejected']}, "
                 f"watchdog trips {s['watchdog_trips']}, cycle exceptions {s['exceptions']}")
    lines += legend(session.teleop_config)
    return lines


def run_frame(session: TeleopSession, device: KeyboardDevice, keys) -> None:
    """One frame: apply the keys, then the frame's control cycles with the stylus sample."""
    for k in keys:
        device.handle(k)
    session.request_hold(device.hold)
    steps = max(1, int(round(FRAME / session.sim.options.timestep)))
    for _ in range(steps):
        session.advance((device.sample(session.sim.time),))


def _keys(screen) -> list[str]:
    out = []
    arrows = {curses.KEY_LEFT: "a", curses.KEY_RIGHT: "d", curses.KEY_UP: "w",
              curses.KEY_DOWN: "s", curses.KEY_PPAGE: "r", curses.KEY_NPAGE: "f"}
    while True:
        ch = screen.getch()
        if ch == -1:
            return out
        if ch in arrows:
            out.append(arrows[ch])
        elif 0 <= ch < 256:
            out.append(chr(ch))


def run_terminal(session: TeleopSession, duration: float | None = None) -> None:
    """Run the curses UI until the user quits (or ``duration`` s of simulated time)."""
    device = KeyboardDevice()

    def main(screen):
        curses.curs_set(0)
        screen.nodelay(True)
        wall0, t0 = time.perf_counter(), session.sim.time
        while not device.quit and (duration is None or session.sim.time - t0 < duration):
            run_frame(session, device, _keys(screen))
            screen.erase()
            for i, line in enumerate(status_lines(session, device)):
                screen.addnstr(i, 0, line, max(1, screen.getmaxyx()[1] - 1))
            screen.refresh()
            ahead = (session.sim.time - t0) - (time.perf_counter() - wall0)
            if ahead > 0:
                time.sleep(ahead)

    curses.wrapper(main)
