"""Replay a :class:`~sheris.sim.Recording` in a :class:`~sheris.view.server.LiveView`: a time
slider, play / pause, the tip's path so far as the trail.

Any source that yields a Recording plugs in (an ``.npz`` run today; a log read back into a
Recording the same way): :class:`Replay` reads only its channels.
"""

from __future__ import annotations

import time

import numpy as np

from .frame import from_recording
from .scene import MM

#: Most points of the replayed trail (the path is thinned to at most this many).
TRAIL_POINTS = 2000


class Replay:
    """Drives ``view`` from ``recording`` (mutable): call :meth:`tick` periodically (the
    caller's thread); the slider (s) and the play checkbox are in the view's panel."""

    def __init__(self, view, recording, *, speed: float = 1.0, playing: bool = True):
        if len(recording) == 0:
            raise ValueError("recording: has no samples")
        if not speed > 0:
            raise ValueError(f"speed: expected a number > 0 (got {speed!r})")
        self.view, self.recording, self.speed = view, recording, float(speed)
        self._t = np.asarray(recording.t, dtype=float)
        self._tips_mm = (np.asarray(recording.tip_pose[:, :3, 3])
                         - view.robot.eye.centre_in_base) * MM
        gui = view.server.gui
        t0, t1 = float(self._t[0]), float(self._t[-1])
        with gui.add_folder("Replay"):
            self.slider = gui.add_slider("time [s]", t0, max(t1, t0 + 1e-3),
                                         step=max((t1 - t0) / 1000.0, 1e-3), initial_value=t0)
            self.play = gui.add_checkbox("play", playing)
        self._wall = time.perf_counter()
        self._shown = None
        self.show(t0)

    def index(self, t: float) -> int:
        """The last sample at or before ``t`` (s)."""
        return int(np.clip(np.searchsorted(self._t, t, side="right") - 1, 0, len(self._t) - 1))

    def show(self, t: float) -> int:
        """Publish the sample at time ``t`` (s) and the path up to it; returns its index."""
        i = self.index(t)
        if i != self._shown:
            stride = max(1, (i + 1) // TRAIL_POINTS)
            self.view.set_trail(self._tips_mm[:i + 1:stride])
            self.view.publish(from_recording(self.recording, i))
            self._shown = i
        return i

    def tick(self) -> int:
        """Advance the slider by the wall time since the last tick (times ``speed``) while
        playing, looping at the end; show the slider's time. Returns the index shown."""
        now = time.perf_counter()
        dt, self._wall = now - self._wall, now
        t = float(self.slider.value)
        if self.play.value:
            t += dt * self.speed
            if t > self._t[-1]:
                t = float(self._t[0])
            self.slider.value = t
        return self.show(t)
