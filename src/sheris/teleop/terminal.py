"""Keyboard teleoperation in a terminal (curses; works over SSH), the simulation in real time.

Every frame (20 ms of simulated and wall time) the pending keys go to the
:class:`~sheris.teleop.keyboard.KeyboardDevice`, its stylus sample to the session, which runs
the 20 control cycles of the frame; then the screen shows the tip, the errors, the clearances,
the mode and the force feedback the device would render.
"""

from __future__ import annotations

import curses
import time

from .keyboard import KeyboardDevice
from .session import TeleopSession

FRAME = 0.02  # s

HELP = ("a/d x  w/s z  r/f y  j/l yaw  i/k pitch  space clutch  h hold  +/- step  x quit")


def status_lines(session: TeleopSession, device: KeyboardDevice) -> list[str]:
    """The screen's text (mm, mrad, mN for reading)."""
    s = session.status()
    c = s["clearances"]
    p = s["tip_in_eye"] * 1e3
    ff = s["force_feedback"]
    mode = "HOLD" if s["holding"] else "teleop"
    lines = [
        f"sheris teleop   t = {s['t']:7.2f} s   mode: {mode}   clutch: "
        f"{'ON' if s['clutch'] else 'off'}   controller: {s['status']}",
        f"tip in eye [mm]: {p[0]:+7.3f} {p[1]:+7.3f} {p[2]:+7.3f}   RCM error: "
        f"{s['rcm_error'] * 1e6:6.2f} um   step: {device.step * 1e3:.2f} mm (stylus)",
    ]
    if c is not None:
        lines.append(f"clearance [mm]: retina {c.retina * 1e3:6.3f}  lens {c.lens * 1e3:6.3f}  "
                     f"light pipe {c.light_pipe * 1e3:6.3f}")
    lines.append(f"force feedback [N, device]: {ff[0]:+.3f} {ff[1]:+.3f} {ff[2]:+.3f}"
                 f"{'  (saturated)' if s['feedback_saturated'] else ''}")
    lines.append(f"samples accepted {s['accepted']}, rejected {s['rejected']}, "
                 f"watchdog trips {s['watchdog_trips']}")
    lines.append(HELP)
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
