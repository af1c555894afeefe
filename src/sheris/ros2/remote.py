"""The hardware boundary over DDS: a robot that speaks CRTK at joint level.

- :class:`CrtkRobot`: the robot interface of :mod:`.robot` for a remote robot: its
  ``<ns>/measured_js`` in (positions and velocities of the 7 joints), ``<ns>/servo_jv`` out,
  ``<ns>/operating_state`` watched and ``<ns>/state_command`` used to enable it. A remote robot
  whose measured_js stays silent for more than 250 ms, or that leaves ENABLED, is a fault.
- :class:`DriverNode`: the other side, the bare simulation as such a robot (``sheris serve
  --driver``): no controller and no fixtures; it obeys ``servo_jv`` (each within the speed
  limits) while ENABLED, and stops when the stream is silent for more than 50 ms.
"""

from __future__ import annotations

import collections
import threading
import time

import numpy as np

from . import commands as cmd
from . import messages as m
from .dds import LATCHED, namespace

WATCHDOG = 0.05
#: A remote robot's measured_js silent this long (s) is a fault: 250 samples of a 1 kHz robot
#: (longer than the servo watchdog: a stall of a shared host must not fault the robot).
REMOTE_TIMEOUT = 0.25
PERIOD = 1e-3


def parse_remote(spec: str) -> str:
    """``crtk:/SHER_driver`` -> the remote robot's namespace ``/SHER_driver``."""
    if not isinstance(spec, str) or not spec.startswith("crtk:"):
        raise ValueError(f"--robot: expected crtk:/NAMESPACE (got {spec!r})")
    return namespace(spec[len("crtk:"):])


class RemoteState:
    """A remote robot's state (as SimState's fields the node reads; no tissue, no FBG)."""

    __slots__ = ("t", "q", "qd", "tip_pose", "rcm_error")

    def __init__(self, t, q, qd, tip_pose, rcm_error):
        self.t, self.q, self.qd, self.tip_pose, self.rcm_error = t, q, qd, tip_pose, rcm_error


class CrtkRobot:
    """A joint-level CRTK robot on DDS as the node's robot (mutable)."""

    kind = "crtk"
    has_fbg = False

    def __init__(self, robot, node, ns: str, *, timeout: float = 30.0):
        self.robot = robot
        self.joint_names = robot.joint_names
        self.ns = ns
        self._lock = threading.Lock()
        self._latest = None  # (arrival, q, qd)
        self._remote_state = None
        self._was_enabled = False  # (it starts DISABLED until our enable reaches it)
        self._t0 = time.perf_counter()
        self._fault = ""
        # taken in state(), on the control loop's thread (no listener waiting for its GIL)
        self._polls = (node.polled(f"{ns}/measured_js", m.JointState, self._on_js),
                       node.polled(f"{ns}/operating_state", m.OperatingState, self._on_state,
                                   LATCHED))
        self._servo = node.publisher(f"{ns}/servo_jv", m.JointState)
        self._command = node.publisher(f"{ns}/state_command", m.StringStamped, LATCHED)
        self._names = list(robot.joint_names)
        t_end = time.monotonic() + timeout
        while self._latest is None:
            self._poll()
            if time.monotonic() > t_end:
                raise ValueError(f"--robot crtk:{ns}: no {ns}/measured_js within {timeout:g} s")
            time.sleep(0.01)
        self._command.write(m.StringStamped(m.Header(m.stamp(time.time())), "enable"))

    def _on_js(self, msg):
        try:
            q = cmd.joint_values(f"{self.ns}/measured_js", "position", msg.position, msg.name,
                                 self.robot.joint_names)
            qd = cmd.joint_values(f"{self.ns}/measured_js", "velocity", msg.velocity, msg.name,
                                  self.robot.joint_names)
        except cmd.Refused as exc:
            self._fault = str(exc)
            return
        with self._lock:
            self._latest = (time.perf_counter(), q, qd)

    def _on_state(self, msg):
        self._remote_state = msg.state
        self._was_enabled = self._was_enabled or msg.state == "ENABLED"

    def _poll(self) -> None:
        for poll in self._polls:
            poll()

    def state(self) -> RemoteState:
        self._poll()
        with self._lock:
            arrival, q, qd = self._latest
        now = time.perf_counter()
        if now - arrival > REMOTE_TIMEOUT and not self._fault:
            self._fault = (f"remote robot {self.ns}: measured_js silent for "
                           f"{(now - arrival) * 1e3:.0f} ms")
        pose = self.robot.forward(q)
        e, _ = self.robot.rcm_error_vector(q)
        return RemoteState(now - self._t0, q, qd, pose, float(np.linalg.norm(e)))

    @property
    def fault(self) -> str:
        if not self._fault and self._was_enabled and self._remote_state != "ENABLED":
            return f"remote robot {self.ns}: {self._remote_state}"
        return self._fault

    def command(self, qd) -> None:
        # The actuation itself: written from the control thread (one JointState, ~50 µs).
        self._servo.write(m.JointState(m.Header(m.stamp(time.time())), self._names, [], 
                                       np.asarray(qd, dtype=float).tolist(), []))

    def advance(self) -> None:
        pass  # the remote robot runs on its own clock

    def close(self) -> None:
        try:
            self.command(np.zeros(7))
        except Exception:
            pass


class DriverNode:
    """The bare simulation as a joint-level CRTK robot (mutable; ``start()``, ``stop()``)."""

    def __init__(self, robot, backend, node, *, namespace: str = "/SHER_driver"):
        self.robot, self.backend, self.node, self.ns = robot, backend, node, namespace
        self.state = "DISABLED"
        self._qd = np.zeros(7)
        self._last = 0.0
        self._lines: collections.deque = collections.deque()
        self._stop = threading.Event()
        self._tick = threading.Event()
        self._snapshot = None
        self._threads: list[threading.Thread] = []
        self.cycles = 0
        self.overruns = 0
        self._periods: collections.deque = collections.deque(maxlen=600_000)
        self._js = node.publisher(f"{namespace}/measured_js", m.JointState)
        self._state = node.publisher(f"{namespace}/operating_state", m.OperatingState, LATCHED)
        self._error = node.publisher(f"{namespace}/error", m.String)
        # taken by the loop at the start of each cycle: a 1 kHz servo stream in a listener
        # that waits for the GIL falls behind on a loaded host and obeys old commands
        self._polls = (node.polled(f"{namespace}/servo_jv", m.JointState, self._on_servo),
                       node.polled(f"{namespace}/state_command", m.StringStamped,
                                   self._on_command, LATCHED))

    def _on_servo(self, msg):
        topic = f"{self.ns}/servo_jv"
        try:
            qd = cmd.joint_velocity(topic, msg.velocity, msg.name, self.robot)
        except cmd.Refused as exc:
            return self._lines.append(str(exc))
        if self.state != "ENABLED":
            return self._lines.append(f"{topic}: refused while {self.state}")
        self._qd, self._last = qd, time.perf_counter()

    def _on_command(self, msg):
        try:
            what = cmd.state_command(f"{self.ns}/state_command", msg)
        except cmd.Refused as exc:
            return self._lines.append(str(exc))
        if what in ("enable", "resume"):
            self.state = "ENABLED"
        elif what in ("disable", "pause"):
            self.state = "DISABLED" if what == "disable" else "PAUSED"
            self._qd = np.zeros(7)
        self._write_state()

    def _write_state(self):
        self._state.write(m.OperatingState(m.Header(m.stamp(time.time())), self.state, True,
                                           False))

    def start(self) -> None:
        self._write_state()
        for target in (self._loop, self._publish):
            th = threading.Thread(target=target, daemon=True)
            th.start()
            self._threads.append(th)

    def stop(self) -> None:
        self._stop.set()
        self._tick.set()
        for th in self._threads:
            th.join(timeout=5.0)
        self.state = "DISABLED"
        self._write_state()

    @property
    def running(self) -> bool:
        return any(th.is_alive() for th in self._threads)

    def _loop(self) -> None:
        next_t = last = time.perf_counter()
        while not self._stop.is_set():
            start = time.perf_counter()
            self._periods.append(start - last)
            last = start
            for poll in self._polls:
                poll()
            fresh = self.state == "ENABLED" and start - self._last <= WATCHDOG
            self.backend.command(self._qd if fresh else np.zeros(7))
            self.backend.advance()
            s = self.backend.state()
            self._snapshot = (time.time(), np.array(s.q), np.array(s.qd))
            self.cycles += 1
            self._tick.set()
            next_t += PERIOD
            end = time.perf_counter()
            if end > next_t:
                self.overruns += 1
                if end - next_t > 0.02:
                    next_t = end
            if next_t > end:
                time.sleep(next_t - end)
        self.backend.command(np.zeros(7))

    def _publish(self) -> None:
        names = list(self.robot.joint_names)
        while not self._stop.is_set():
            self._tick.wait(0.1)
            self._tick.clear()
            while self._lines:
                self._error.write(m.String(self._lines.popleft()))
            if self._snapshot is not None:
                wall, q, qd = self._snapshot
                self._js.write(m.JointState(m.Header(m.stamp(wall)), names, q.tolist(),
                                            qd.tolist(), []))

    def loop_stats(self) -> dict:
        p = np.array(self._periods) if self._periods else np.zeros(1)
        return {"cycles": self.cycles, "period_median": float(np.median(p)),
                "period_p99": float(np.percentile(p, 99)),
                "overrun_share": self.overruns / max(self.cycles, 1)}
