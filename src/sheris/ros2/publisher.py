"""The streamed topics, written off the control loop (ros2_control's realtime publisher).

The control thread only puts each cycle's row into a :class:`~sheris.ros2.ring.StateRing` and
rings a doorbell (one byte on a pipe, never waiting: a full pipe is skipped). A
:class:`TopicWriter` wakes on the doorbell, reads the new rows, packs each topic due at that
cycle into its CDR bytes (:mod:`.fastcdr`) and writes them. It runs either

- in a separate process (``publisher="process"``, the default): its own DDS participant, its own
  interpreter and so its own GIL; on 2 cores the loop and the publisher get one each. The
  doorbell pipe is also its lifeline: when the server closes it (stop) or dies (even by
  SIGKILL, the kernel closes it), the child reads EOF, writes what is left and exits; or
- in a thread of the server (``publisher="thread"``): the arrangement before, kept as the
  baseline of ``benchmarks/ros2.py`` (the writes share the loop's GIL).

A topic is due at cycle c when c - offset is a multiple of its ``every`` (cycles per message);
the offsets (0 but for the topics the loop computes for: :func:`offsets`) spread that work
over the cycles.
"""

from __future__ import annotations

import json
import math
import os
import select
import signal
import subprocess
import sys
import threading
import time

from . import fastcdr
from . import messages as m
from .ring import FIELDS, StateRing

MODES = ("process", "thread")
PERIOD = 1e-3
EYE_FRAME = "eye"
#: The streamed topics (ROS 2 name relative to the namespace unless absolute) and their types.
TYPES = {"measured_js": m.JointState, "setpoint_js": m.JointState,
         "measured_cp": m.PoseStamped, "measured_cv": m.TwistStamped,
         "measured_cf": m.WrenchStamped, "sclera/measured_cf": m.WrenchStamped,
         "fbg/measured": m.Float64MultiArray, "/joint_states": m.JointState,
         "/tool/wrench": m.WrenchStamped, "handle/measured_cf": m.WrenchStamped}
_START_TIMEOUT = 60.0
_STOP_TIMEOUT = 5.0


#: Topics whose values the loop computes only on their due cycles (the twist, the tool wrench,
#: the handle sensor's reading): each a different cycle, so no cycle does all three.
DERIVED = ("measured_cv", "/tool/wrench", "handle/measured_cf")


def offsets(every: dict) -> dict:
    """topic -> the cycle offset of its messages: the derived topics of equal rates spread
    over their period (0, 1/3, 2/3 of it), the rest 0."""
    out = {name: 0 for name in every}
    for k, name in enumerate(n for n in DERIVED if n in every):
        out[name] = (k * every[name]) // len(DERIVED)
    return out


def check_mode(mode) -> str:
    if mode not in MODES:
        raise ValueError(f"publisher: expected one of {', '.join(MODES)} (got {mode!r})")
    return mode


def check_priority(priority) -> int:
    """A SCHED_FIFO priority: 0 (normal scheduling) or 1..99."""
    if isinstance(priority, bool) or not isinstance(priority, int) or not 0 <= priority <= 99:
        raise ValueError(f"priority: expected 0 (normal scheduling) to 99 (got {priority!r})")
    return priority


def claim_realtime(priority: int) -> str:
    """Put the calling thread under SCHED_FIFO at ``priority`` (what ros2_control does for its
    loop: it then runs when it wakes, whatever the host's load; the kernel keeps 5 % of each
    second for the rest). "" when done or not asked (0), else why not (no privilege, not
    Linux): the thread then stays at normal priority."""
    if not priority:
        return ""
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))  # this thread
    except (AttributeError, OSError) as exc:
        return getattr(exc, "strerror", None) or str(exc)
    return ""


def quaternion_xyzw(R) -> tuple[float, float, float, float]:
    """(x, y, z, w) of a rotation matrix given as 9 floats row by row (ROS order, w >= 0):
    the largest of the four candidates is computed first (Shepperd), so no division is small."""
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = R
    trace = r00 + r11 + r22
    if trace > 0.0:
        s = 2.0 * math.sqrt(trace + 1.0)
        w, x, y, z = 0.25 * s, (r21 - r12) / s, (r02 - r20) / s, (r10 - r01) / s
    elif r00 > r11 and r00 > r22:
        s = 2.0 * math.sqrt(1.0 + r00 - r11 - r22)
        w, x, y, z = (r21 - r12) / s, 0.25 * s, (r01 + r10) / s, (r02 + r20) / s
    elif r11 > r22:
        s = 2.0 * math.sqrt(1.0 + r11 - r00 - r22)
        w, x, y, z = (r02 - r20) / s, (r01 + r10) / s, 0.25 * s, (r12 + r21) / s
    else:
        s = 2.0 * math.sqrt(1.0 + r22 - r00 - r11)
        w, x, y, z = (r10 - r01) / s, (r02 + r20) / s, (r12 + r21) / s, 0.25 * s
    if w < 0.0:
        x, y, z, w = -x, -y, -z, -w
    n = math.sqrt(x * x + y * y + z * z + w * w)
    return x / n, y / n, z / n, w / n


def topic_name(namespace: str, name: str) -> str:
    return name if name.startswith("/") else f"{namespace}/{name}"


class TopicWriter:
    """Writes the streamed topics of the rows it is given on a :class:`~sheris.ros2.dds.Node`.

    ``every``: topic -> cycles per message (only the topics to publish); ``centre``: the eye
    centre in the base frame (m), the origin of ``measured_cp``; ``offsets``: topic -> the
    cycle offset of its messages (:func:`offsets`, the default)."""

    def __init__(self, node, namespace: str, joint_names, every: dict, centre, offsets_=None):
        self.every = dict(every)
        self.offsets = offsets(self.every) if offsets_ is None else dict(offsets_)
        self._centre = [float(c) for c in centre]
        self._writers = {name: node.publisher(topic_name(namespace, name), TYPES[name])
                         for name in self.every}
        names = list(joint_names)
        self._js = fastcdr.joint_state(names)
        self._pose = fastcdr.stamped_doubles(EYE_FRAME, 7)
        self._eye6 = fastcdr.stamped_doubles(EYE_FRAME, 6)
        self._tool = fastcdr.stamped_doubles("tool", 6)
        self._handle = fastcdr.stamped_doubles("handle", 6)
        self._fbg = fastcdr.float64_array([("gratings", 9, 9)], 9)
        self.messages = 0
        self.lost = 0
        self.last = 0

    def publish(self, row) -> None:
        """Every topic due at this row's cycle."""
        v = row.tolist()
        cycle = int(v[0])
        wall = v[1]
        sec = int(wall)
        stamp = (sec, min(int(round((wall - sec) * 1e9)), 999_999_999))
        offset = self.offsets
        for name, every in self.every.items():
            if (cycle - offset[name]) % every == 0:
                data = self._pack(name, v, stamp)
                if data is not None:
                    fastcdr.write(self._writers[name], data)
                    self.messages += 1

    def _pack(self, name, v, stamp):
        q, qd = v[2:9], v[9:16]
        if name in ("measured_js", "/joint_states"):
            return self._js.pack((*stamp, *q, *qd))
        if name == "setpoint_js":
            cmd = v[16:23]
            return self._js.pack((*stamp, *[a + b * PERIOD for a, b in zip(q, cmd)], *cmd))
        if name == "measured_cp":
            T = v[23:39]
            c = self._centre
            position = (T[3] - c[0], T[7] - c[1], T[11] - c[2])
            R = (*T[0:3], *T[4:7], *T[8:11])
            return self._pose.pack((*stamp, *position, *quaternion_xyzw(R)))
        if name in ("measured_cf", "sclera/measured_cf"):
            a = FIELDS["tip_force" if name == "measured_cf" else "sclera_force"][0]
            # CRTK: invalid data has a zero stamp
            return self._eye6.pack((*(stamp if v[45] else (0, 0)), *v[a:a + 3], 0.0, 0.0, 0.0))
        if name == "measured_cv":
            twist = v[55:61]
            return None if math.isnan(twist[0]) else self._eye6.pack((*stamp, *twist))
        if name == "fbg/measured":
            fbg = v[46:55]
            return None if math.isnan(fbg[0]) else self._fbg.pack(fbg)
        if name == "handle/measured_cf":
            a = FIELDS["handle_wrench"][0]
            wrench = v[a:a + 6]
            return None if math.isnan(wrench[0]) else self._handle.pack((*stamp, *wrench))
        wrench = v[61:67]  # /tool/wrench
        return None if math.isnan(wrench[0]) else self._tool.pack((*stamp, *wrench))

    def drain(self, ring: StateRing) -> None:
        """Publish the rows written since the last call."""
        rows, lost = ring.rows_since(self.last)
        self.lost += lost
        for row in rows:
            self.publish(row)
            self.last = int(row[0])


class Doorbell:
    """The control thread's side of the pipe: ``ring()`` never blocks; ``close()``."""

    def __init__(self):
        self.read_fd, self.write_fd = os.pipe()
        os.set_blocking(self.write_fd, False)
        self.broken = False

    def ring(self) -> None:
        try:
            os.write(self.write_fd, b"\x01")
        except BlockingIOError:  # the reader is behind: it reads the ring anyway
            pass
        except (BrokenPipeError, OSError):
            self.broken = True

    def close_write(self) -> None:
        if self.write_fd is not None:
            os.close(self.write_fd)
            self.write_fd = None

    def close_read(self) -> None:
        if self.read_fd is not None:
            os.close(self.read_fd)
            self.read_fd = None


def serve_doorbell(fd: int, ring: StateRing, writer: TopicWriter, *, parent: int | None = None,
                   stop: threading.Event | None = None) -> None:
    """Wake on the doorbell ``fd`` and publish the new rows until EOF (or ``stop``); then the
    rows left. ``parent``: exit too when this process's parent is no longer that pid (a
    parent gone while another process still held the pipe)."""
    while stop is None or not stop.is_set():
        ready, _, _ = select.select([fd], [], [], 1.0)
        if ready:
            if not os.read(fd, 4096):
                break  # EOF: the loop stopped, or the server is gone
            writer.drain(ring)
        elif parent is not None and os.getppid() != parent:
            break
    writer.drain(ring)


# ---- the two ways to run it -------------------------------------------------------------------
class ThreadPublisher:
    """The topic writer in a thread of this process (the baseline)."""

    mode = "thread"

    def __init__(self, node, ring: StateRing, config: dict):
        self._writer = TopicWriter(node, config["namespace"], config["joint_names"],
                                   config["every"], config["centre"], config.get("offsets"))
        self._ring = ring
        self.doorbell = Doorbell()
        self._thread = None

    def start(self) -> None:
        self._thread = threading.Thread(
            target=serve_doorbell, args=(self.doorbell.read_fd, self._ring, self._writer),
            name="sheris-topics", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        self.doorbell.close_write()
        if self._thread is not None:
            self._thread.join(_STOP_TIMEOUT)
        self.doorbell.close_read()

    @property
    def alive(self) -> bool:
        return self._thread is not None and self._thread.is_alive()


class ProcessPublisher:
    """The topic writer in a child process (``python -m sheris.ros2.publisher``), which
    inherits the ring's memory and the doorbell's read end, and has its own DDS participant on
    the same domain (``network`` as the server's; ``CYCLONEDDS_URI`` through the environment).
    """

    mode = "process"

    def __init__(self, node, ring: StateRing, config: dict):
        self._ring = ring
        self._config = {**config, "domain": node.domain, "network": node.network,
                        "ring_fd": ring.fd, "slots": ring.slots}
        self.doorbell = Doorbell()
        self.proc: subprocess.Popen | None = None

    def start(self) -> None:
        """Start the child and wait until its writers exist (``RuntimeError`` with its output
        if it did not start)."""
        config = {**self._config, "doorbell_fd": self.doorbell.read_fd, "parent": os.getpid()}
        flags = ["-S"] if sys.flags.no_site else []
        self.proc = subprocess.Popen(
            [sys.executable, *flags, "-m", "sheris.ros2.publisher", json.dumps(config)],
            pass_fds=(self._ring.fd, self.doorbell.read_fd), stdin=subprocess.DEVNULL,
            stdout=subprocess.PIPE, text=True)
        self.doorbell.close_read()  # the child's now
        ready, _, _ = select.select([self.proc.stdout], [], [], _START_TIMEOUT)
        line = self.proc.stdout.readline() if ready else ""
        if line.strip() != "ready":
            self.proc.kill()
            self.proc.wait()
            raise RuntimeError(f"publisher process did not start (said {line!r})")

    def stop(self) -> None:
        """Close the doorbell (the child writes the rows left and exits); kill it if it has
        not within 5 s."""
        self.doorbell.close_write()
        if self.proc is None:
            return
        try:
            self.proc.wait(_STOP_TIMEOUT)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
        self.proc.stdout.close()

    @property
    def alive(self) -> bool:
        return self.proc is not None and self.proc.poll() is None


def start(mode: str, node, ring: StateRing, config: dict):
    """A started publisher of ``mode`` (:data:`MODES`)."""
    cls = ProcessPublisher if check_mode(mode) == "process" else ThreadPublisher
    pub = cls(node, ring, config)
    pub.start()
    return pub


def main(argv=None) -> int:
    """The child: ``python -m sheris.ros2.publisher CONFIG_JSON``."""
    from .dds import Node

    config = json.loads((sys.argv[1:] if argv is None else argv)[0])
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the server's to handle
    ring = StateRing(config["slots"], fd=config["ring_fd"])
    claim_realtime(config.get("priority", 0))  # (below the loop's; normal if not allowed)
    node = Node(config["domain"], network=config["network"],
                priority=config.get("priority", 0))
    try:
        writer = TopicWriter(node, config["namespace"], config["joint_names"],
                             config["every"], config["centre"], config.get("offsets"))
        writer.last = ring.head
        print("ready", flush=True)
        serve_doorbell(config["doorbell_fd"], ring, writer, parent=config["parent"])
        time.sleep(0.05)  # let the last samples leave before the writers go
    finally:
        node.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
