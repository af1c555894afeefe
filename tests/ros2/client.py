"""A ROS 2 client of ``sheris serve`` for the tests: a participant in the test process (the
server runs in a subprocess), the server's topics and helpers that wait with a deadline."""

from __future__ import annotations

import os
import random
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np

from sheris.ros2 import dds
from sheris.ros2 import messages as m

NS = "/SHER"


def random_domain() -> int:
    # 1..101: on Linux the ports of domains 102..214 fall in the ephemeral range
    return random.SystemRandom().randint(1, 101)


def start_server(domain: int, *args: str, ready_timeout: float = 120.0) -> subprocess.Popen:
    """``sheris serve`` in a subprocess on ``domain`` (loopback only); returns once it printed
    its ready line (its stdout is then read by a thread into ``proc.lines``)."""
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain))
    env.pop("CYCLONEDDS_URI", None)
    flags = ["-S"] if sys.flags.no_site else []  # the same interpreter set-up as this one
    proc = subprocess.Popen([sys.executable, *flags, "-m", "sheris.cli.main", "serve", *args],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env,
                            cwd=Path(__file__).parent)
    proc.lines = []
    ready = threading.Event()

    def read():
        for line in proc.stdout:
            proc.lines.append(line.rstrip("\n"))
            if "ready" in line:
                ready.set()
        ready.set()

    threading.Thread(target=read, daemon=True).start()
    if not ready.wait(ready_timeout) or proc.poll() is not None:
        proc.kill()
        raise RuntimeError("server did not start:\n" + "\n".join(proc.lines))
    return proc


def stop_server(proc: subprocess.Popen, timeout: float = 20.0) -> int:
    if proc.poll() is None:
        proc.terminate()
        try:
            return proc.wait(timeout)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
            return -9
    return proc.returncode


class Recorder:
    """Every sample of a topic, with its arrival time (perf_counter)."""

    def __init__(self):
        self.samples: list = []
        self.lock = threading.Lock()

    def __call__(self, sample):
        with self.lock:
            self.samples.append((time.perf_counter(), sample))

    def latest(self):
        with self.lock:
            return self.samples[-1][1] if self.samples else None

    def since(self, t0: float) -> list:
        with self.lock:
            return [s for t, s in self.samples if t >= t0]


class Client:
    """The test's side of the wire."""

    def __init__(self, domain: int, ns: str = NS):
        self.node = dds.Node(domain)
        self.ns = ns
        self.recorders: dict[str, Recorder] = {}
        self.writers: dict[str, object] = {}
        for name, cls, qos in (("measured_js", m.JointState, dds.DEFAULT),
                               ("measured_cp", m.PoseStamped, dds.DEFAULT),
                               ("operating_state", m.OperatingState, dds.LATCHED),
                               ("error", m.String, dds.DEFAULT),
                               ("status", m.String, dds.DEFAULT),
                               ("warning", m.String, dds.DEFAULT)):
            self.listen(name, cls, qos)

    def topic(self, name):
        return name if name.startswith("/") else f"{self.ns}/{name}"

    def listen(self, name, cls, qos=dds.DEFAULT) -> Recorder:
        rec = self.recorders[name] = Recorder()
        self.node.subscribe(self.topic(name), cls, rec, qos)
        return rec

    def writer(self, name, cls, qos=dds.DEFAULT):
        key = (name, cls)
        if key not in self.writers:
            w = self.writers[key] = self.node.publisher(self.topic(name), cls, qos)
            # a sample written before discovery matched the reader is lost: wait for it
            self.wait(lambda: w.get_publication_matched_status().current_count > 0, 15.0)
        return self.writers[key]

    def send(self, name, sample, qos=dds.DEFAULT):
        self.writer(name, type(sample), qos).write(sample)

    def command(self, what: str):
        self.send("state_command", m.StringStamped(string=what), dds.LATCHED)

    def wait(self, predicate, timeout=10.0, poll=0.01):
        t_end = time.monotonic() + timeout
        while time.monotonic() < t_end:
            value = predicate()
            if value:
                return value
            time.sleep(poll)
        raise AssertionError("timed out waiting")

    def state(self):
        return self.recorders["operating_state"].latest()

    def wait_state(self, state, timeout=10.0, **flags):
        def ok():
            s = self.state()
            return s is not None and s.state == state and all(
                getattr(s, k) == v for k, v in flags.items())
        return self.wait(ok, timeout)

    def q(self) -> np.ndarray:
        js = self.wait(lambda: self.recorders["measured_js"].latest())
        return np.array(js.position)

    def settled(self, timeout=10.0, speed=1e-3) -> np.ndarray:
        """The joints once they have come to rest (the simulation may run slower than real
        time on a loaded machine: wait for it rather than for a fixed time)."""
        time.sleep(0.1)
        def still():
            js = self.recorders["measured_js"].latest()
            return js is not None and np.abs(js.velocity).max() < speed and \
                (np.array(js.position),)
        self.wait(still, timeout)
        time.sleep(0.05)
        return self.wait(still, timeout)[0]

    def lines(self, kind: str, t0: float) -> list[str]:
        return [s.data for s in self.recorders[kind].since(t0)]

    def wait_line(self, kind: str, t0: float, text: str, timeout=5.0) -> str:
        return self.wait(lambda: next((x for x in self.lines(kind, t0) if text in x), None),
                         timeout)

    def close(self):
        self.node.close()
