"""``LiveRecorder``: ``sheris serve``'s topics into an MCAP log while it runs (``--mcap``).

It rides on the robot node's publisher thread (never the control loop): each new snapshot
of the loop is written on the topics the node publishes, at the node's rates, with the bytes
of the node's own packers (header stamps: the wall clock, as on the wire); the ``status``,
``error``, ``warning`` and ``operating_state`` lines as the node writes them. Beside them, at
:data:`~sheris.logs.topics.TF_RATE`: ``/tf`` (the link frames), the controller's
``clearances`` and, on the simulation, the true forces (``sim/...``). Log time: the loop's time,
1 ms per cycle since the start (the simulated time, on the simulation), in ns.
"""

from __future__ import annotations

import threading

import numpy as np

from . import encode
from .topics import (BASE_FRAME, CLEARANCE_COLUMNS, EYE_FRAME, EYEBALL_FRAME, LATCHED, SERVE_ONLY,
                     TF_RATE, TOPICS, link_names, packers, quaternions, topic_name)
from .writer import McapLog

_LINES = ("status", "error", "warning", "operating_state")


class _Tee:
    """A DDS writer that also records what it writes (everything else passes through)."""

    def __init__(self, writer, record):
        self._tee_writer, self._tee_record = writer, record

    def write(self, msg):
        self._tee_writer.write(msg)
        self._tee_record(msg)

    def __getattr__(self, name):
        return getattr(self._tee_writer, name)


class LiveRecorder:
    """Records a :class:`~sheris.ros2.node.RobotNode` into ``log`` (attach before
    ``start()``, ``close()`` after ``stop()``)."""

    def __init__(self, log: McapLog, node):
        from ..ros2.node import PERIOD

        self.log, self.node = log, node
        robot = node.robot
        self.robot = robot
        self._period_ns = int(round(PERIOD * 1e9))
        self._centre = np.asarray(robot.eye.centre_in_base, dtype=float)
        self._trocar = np.asarray(robot.eye.instrument_trocar_in_base, dtype=float)
        self._tool = robot.frame_names.index("tool")
        names = list(robot.joint_names)
        self._pk = packers(names)
        self._handle = encode.stamped_doubles("handle", 6)  # serve's handle/measured_cf
        self._tf = encode.Transforms(BASE_FRAME, [*link_names(robot), EYEBALL_FRAME])
        self._last_ns = 0  # the latest snapshot's log time: the lines' time
        self._started = False
        self._lock = threading.Lock()
        t = lambda name: topic_name(node.ns, name)  # noqa: E731
        rates = {name: rate for name, rate in node.rates.items() if rate > 0}
        if getattr(node, "_estimator", None) is None:
            rates.pop("fbg/measured", None)
        every = {name: max(1, round(1.0 / (rate * PERIOD))) for name, rate in rates.items()}
        self._every = every
        types = {**TOPICS, **SERVE_ONLY}
        self._ch = {name: log.channel(t(name), types[name]) for name in every}
        self._tf_every = max(1, round(1.0 / (TF_RATE * PERIOD)))
        # the cycle each topic was last written at: a topic is due when a multiple of its
        # period passed since (the publisher thread may skip snapshots, as the node does)
        self._last = {name: -1 for name in (*every, "/tf")}
        for name in ("/tf", "clearances", "sim/measured_cf", "sim/sclera/measured_cf",
                     "/tf_static", "/robot_description"):
            self._ch[name] = log.channel(t(name), TOPICS[name], latched=name in LATCHED)
        for kind in _LINES:
            self._ch[kind] = log.channel(t(kind), TOPICS[kind], latched=kind in LATCHED)
        log.metadata({"namespace": node.ns, "joint_names": names, "source": "sheris serve"})
        self._names = names

    @classmethod
    def attach(cls, path, node, *, option: str = "--mcap") -> LiveRecorder:
        """A recorder of ``node`` into a new MCAP file at ``path``, hooked into the node."""
        recorder = cls(McapLog(path, option=option), node)
        node.extra_topics.append((1, recorder._on_snapshot))
        for kind in _LINES:
            node._writers[kind] = _Tee(node._writers[kind], recorder._line(kind))
        return recorder

    def _write_static(self, time_ns: int) -> None:
        from ..description.urdf import to_urdf

        self.log.write(self._ch["/robot_description"], time_ns,
                       encode.string(to_urdf(self.robot.params)))
        self.log.write(self._ch["/tf_static"], time_ns, self._tf_static())

    def _tf_static(self) -> bytes:
        return encode.Transforms(BASE_FRAME, [EYE_FRAME]).pack(
            (0, 0, *self._centre.tolist(), 0.0, 0.0, 0.0, 1.0))

    def _line(self, kind):
        def record(msg):
            data = encode.string(msg.data) if kind != "operating_state" else msg.serialize()
            with self._lock:
                if not self.log.closed:
                    self.log.write(self._ch[kind], self._last_ns, data)
        return record

    def _on_snapshot(self, s) -> None:
        """One loop snapshot (the publisher thread): each topic whose turn it is."""
        time_ns = s.cycle * self._period_ns
        with self._lock:
            if self.log.closed:
                return
            if not self._started:
                self._started = True
                self._write_static(time_ns)
            self._last_ns = time_ns
            sec = int(s.wall)  # as messages.stamp, without building a Time (~0.1 ms)
            stamp = (sec, min(int(round((s.wall - sec) * 1e9)), 999_999_999))
            pk, write, ch = self._pk, self.log.write, self._ch
            last = self._last
            for name, every in self._every.items():
                if s.cycle // every <= last[name] // every:
                    continue
                last[name] = s.cycle
                if name in ("measured_js", "/joint_states"):
                    data = pk["js"].pack((*stamp, *s.q.tolist(), *s.qd.tolist()))
                elif name == "setpoint_js":
                    data = pk["js"].pack((*stamp, *(s.q + s.qd_cmd * 1e-3).tolist(),
                                          *s.qd_cmd.tolist()))
                elif name == "measured_cp":
                    data = pk["pose"].pack((*stamp, *(s.tip_pose[:3, 3] - self._centre).tolist(),
                                            *quaternions(s.tip_pose[:3, :3]).tolist()))
                elif name == "measured_cv":
                    data = pk["eye6"].pack((*stamp, *(self.robot.jacobian(s.q) @ s.qd).tolist()))
                elif name in ("measured_cf", "sclera/measured_cf"):
                    f = s.tip_force if name == "measured_cf" else s.sclera_force
                    data = pk["eye6"].pack((*(stamp if s.force_valid else (0, 0)), *f.tolist(),
                                            0.0, 0.0, 0.0))
                elif name == "fbg/measured":
                    if s.fbg is None:
                        continue
                    data = pk["fbg"].pack(np.asarray(s.fbg).tolist())
                elif name == "handle/measured_cf":
                    if s.handle_wrench is None:  # not in this row (the node's own rate):
                        last[name] = -1  # due again until a row has it
                        continue
                    data = self._handle.pack((*stamp, *np.asarray(s.handle_wrench).tolist()))
                else:  # /tool/wrench
                    data = pk["tool"].pack((*stamp, *self.node._tool_wrench(s)))
                write(ch[name], time_ns, data)
            if s.cycle // self._tf_every > last["/tf"] // self._tf_every:
                last["/tf"] = s.cycle
                self._write_frames(s, stamp, time_ns)

    def _write_frames(self, s, stamp, time_ns) -> None:
        """``/tf``, the controller's clearances and the true forces (when the robot has them)."""
        frames = self.robot.link_frames(s.q)
        q = quaternions(frames[:, :3, :3])
        values = np.concatenate((frames[:, :3, 3], q), axis=1).ravel().tolist()
        values += [*self._centre.tolist(), 0.0, 0.0, 0.0, 1.0]
        self.log.write(self._ch["/tf"], time_ns, self._tf.pack((*stamp, *values)))
        o, u = frames[self._tool, :3, 3], frames[self._tool, :3, 2]
        foot = o + float(np.dot(self._trocar - o, u)) * u
        gaps = self.node.controller.constraints.clearances(frames, foot - self._trocar)
        self.log.write(self._ch["clearances"], time_ns, self._pk["gaps"].pack(
            [float(getattr(gaps, c)) for c in CLEARANCE_COLUMNS]))
        for name, f in (("sim/measured_cf", s.true_tip_force),
                        ("sim/sclera/measured_cf", s.true_sclera_force)):
            if f is not None:
                self.log.write(self._ch[name], time_ns,
                               self._pk["eye6"].pack((*stamp, *np.asarray(f).tolist(),
                                                      0.0, 0.0, 0.0)))

    def close(self):
        """Finish the file (after the node stopped: its last lines are in); returns its path."""
        with self._lock:
            return self.log.close()
