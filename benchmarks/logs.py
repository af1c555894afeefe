"""Writing cost of the MCAP logs (``sheris.logs``): messages per second.

A simulated run (the scripted circle, 1 kHz) is written as a log, side by side in this process
and interleaved, repeat after repeat:

- ``sheris``: ``write_recording`` whole (the vectorised work: force estimates, keep-out
  distances, link frames; then every message packed and written);
- ``sheris streaming``: the same without the vectorised work (the messages packed and written,
  what grows with the run);
- baseline ``mcap (python)``: the ``mcap`` package's pure-Python writer, given the same messages
  already encoded (the container alone; lz4 chunks);
- baseline ``foxglove-sdk``: the SDK's writer sheris uses, given the encoded messages;
- baseline ``npz``: ``Recording.save`` of the same run (what ``--record`` costs), as messages/s
  of the log it stands beside.

CPU seconds (``time.process_time``: the machine is shared) per repeat; median and p99 (the
slow end: the 99th percentile of the times) as messages/s; the ratio against each baseline;
the load average.

    .venv/bin/python benchmarks/logs.py [--duration 2] [--repeats 7]
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

import numpy as np

from sheris import Robot
from sheris.logs import McapLog
from sheris.logs import topics as log_topics
from sheris.sim import SimOptions, Simulation
from sheris.sim.scripted import CircleController, start_configuration


class _Capture:
    """A stand-in for McapLog that keeps what is written (the encoded messages)."""

    def __init__(self):
        self.channels, self.messages = {}, []

    def channel(self, topic, ros_type, *, latched=False):
        return self.channels.setdefault(topic, (len(self.channels), ros_type))[0]

    def write(self, channel, log_time, data):
        self.messages.append((channel, log_time, data))

    def metadata(self, values):
        pass


def _recording(robot, duration):
    sim = Simulation(robot, SimOptions(seed=0))
    q0 = start_configuration(robot)
    sim.reset(q0)
    return sim.run(duration, CircleController(robot, robot.forward(q0)[:3, 3], radius=0.001,
                                              period=5.0), record=True)


def _cpu(fn):
    t0 = time.process_time()
    fn()
    return time.process_time() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--duration", type=float, default=2.0, help="simulated run, s (default 2)")
    ap.add_argument("--repeats", type=int, default=7)
    args = ap.parse_args()
    robot = Robot.reference()
    rec = _recording(robot, args.duration)
    capture = _Capture()
    log_topics.write_recording(capture, robot, rec)
    messages = capture.messages
    n = len(messages)
    types = {cid: (topic, t) for topic, (cid, t) in capture.channels.items()}
    print(f"load average {os.getloadavg()[0]:.2f} (1 min); {len(rec)} samples, {n} messages "
          f"on {len(types)} topics; CPU time, median / p99 of {args.repeats} repeats")

    # the vectorised inputs, precomputed once for the streaming measurement
    import sheris.logs.topics as t

    cached = {"estimated_forces": t.estimated_forces(robot, rec), "clearances":
              t.clearances(robot, rec)}
    originals = {name: getattr(t, name) for name in cached}

    tmp = Path(tempfile.mkdtemp())

    def sheris_whole():
        with McapLog(tmp / "whole.mcap") as log:
            t.write_recording(log, robot, rec)

    def sheris_streaming():
        for name, value in cached.items():
            setattr(t, name, lambda *a, value=value: value)
        try:
            with McapLog(tmp / "stream.mcap") as log:
                t.write_recording(log, robot, rec)
        finally:
            for name, fn in originals.items():
                setattr(t, name, fn)

    def mcap_python():
        from mcap.writer import CompressionType, Writer

        from sheris.logs.schemas import definition

        with open(tmp / "python.mcap", "wb") as fh:
            w = Writer(fh, compression=CompressionType.LZ4)
            w.start("ros2", "benchmark")
            ids = {}
            for cid, (topic, ros_type) in types.items():
                schema = w.register_schema(ros_type, "ros2msg", definition(ros_type).encode())
                ids[cid] = w.register_channel(topic, "cdr", schema)
            seq = dict.fromkeys(ids, 0)
            for cid, at, data in messages:
                w.add_message(ids[cid], at, data, at, seq[cid])
                seq[cid] += 1
            w.finish()

    def foxglove_raw():
        with McapLog(tmp / "raw.mcap") as log:
            chans = {cid: log.channel(topic, ros_type) for cid, (topic, ros_type) in types.items()}
            write = log.write
            for cid, at, data in messages:
                write(chans[cid], at, data)

    def npz():
        rec.save(tmp / "run.npz")

    cases = {"sheris": sheris_whole, "sheris streaming": sheris_streaming,
             "mcap (python)": mcap_python, "foxglove-sdk": foxglove_raw, "npz": npz}
    times = {name: [] for name in cases}
    for _ in range(args.repeats):  # interleaved
        for name, fn in cases.items():
            times[name].append(_cpu(fn))
    rates = {}
    for name, ts in times.items():
        med, slow = float(np.median(ts)), float(np.percentile(ts, 99))
        rates[name] = n / med
        print(f"{name:<18} median {n / med:>10,.0f} msgs/s ({med * 1e3:7.1f} ms)   "
              f"p99 {n / slow:>10,.0f} msgs/s ({slow * 1e3:7.1f} ms)")
    for base in ("mcap (python)", "foxglove-sdk", "npz"):
        print(f"ratio sheris / {base}: {rates['sheris'] / rates[base]:.2f} "
              f"(streaming {rates['sheris streaming'] / rates[base]:.2f})")
    print(f"log size {os.path.getsize(tmp / 'whole.mcap') / 1e6:.1f} MB "
          f"(npz {os.path.getsize(tmp / 'run.npz') / 1e6:.1f} MB); "
          f"load average now {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
