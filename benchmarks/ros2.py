"""ROS 2 node speed: one cycle's stages, the 1 kHz loop with every topic on, the servo_jv ->
measured_js latency on loopback, and the cost of one message beside bare cyclonedds-python;
the topic publisher in a thread of the server (``--publisher thread``, the old way: the
baseline) and in its own process (the default) side by side in the same run.

1. Stages (in this process, no DDS peer but a reader): median and p99 of each stage of a
   server cycle, ENABLED and holding: the command queue, the robot read, FBG read and
   estimate, the controller (target and QP), command and simulation step, the ring row; then
   each streamed topic's pack + write, and the receive side (decoding a servo_jv sample, the
   command check).
2. Loop: ``sheris serve`` in a subprocess for each configuration (publisher thread or process,
   the loop thread's SCHED_FIFO priority or 0 for none; otherwise the default options: every
   topic on at its default rate, FBG read and estimate every cycle), ENABLED, for
   ``--duration`` s (default 60) each; the loop period median / p99, the compute time and
   the share of overrun cycles (a cycle that ends after its deadline on the fixed 1 ms
   schedule), as it reports them on exit.
3. Latency, on the same servers: this process streams ``servo_jv`` on ``snake_yaw``, flipping
   its sign every 100 ms; the latency is the time from each flip's first publish to the
   arrival of the first ``measured_js`` whose velocity has moved toward the new command, split
   at that message's stamp (the end of the server cycle that produced it) into "to the cycle"
   (receive, queue, loop) and "to the client" (publisher, DDS, this process's reader). The
   client writes pre-serialized samples, and its thread and Cyclone threads run under
   SCHED_FIFO (``--client-priority``, default 40) so that it measures the server, not how
   long the host's load keeps a Python client waiting.
4. Cost per message, in this process, interleaved: the publisher's path (a fixed-shape
   JointState packed by ``sheris.ros2.fastcdr`` and written) against a bare cyclonedds-python
   writer of the same type (``writer.write(JointState(...))``), with a reader matched in
   another participant; and decoding a received JointState, ``fastcdr.decoder`` against
   ``JointState.deserialize``.

    .venv/bin/python benchmarks/ros2.py [--duration 60] [--latency-samples 200] [--json]
"""

from __future__ import annotations

import argparse
import json
import os
import random
import subprocess
import sys
import threading
import time

import numpy as np

from sheris.ros2 import dds, fastcdr
from sheris.ros2 import messages as m

JOINTS = ["sher_x", "sher_y", "sher_z", "sher_roll", "sher_tilt", "snake_yaw", "snake_pitch"]
#: (publisher, SCHED_FIFO priority of the loop): the old way first (the baseline), then the
#: publisher process alone, then with the loop under SCHED_FIFO (the default of sheris serve)
CONFIGS = "thread:0,process:0,process:50"


def _stats(a, scale=1.0) -> dict:
    a = np.asarray(a, dtype=float) * scale
    if not len(a):
        return {"median": float("nan"), "p99": float("nan"), "n": 0}
    return {"median": float(np.median(a)), "p99": float(np.percentile(a, 99)), "n": len(a)}


def _domain() -> int:
    return random.SystemRandom().randint(1, 101)


def stages(cycles: int) -> dict:
    """µs per stage of a server cycle (see the module's docstring, 1)."""
    from sheris import Robot
    from sheris.ros2 import commands as cmd
    from sheris.ros2.node import RobotNode
    from sheris.ros2.publisher import TYPES, TopicWriter
    from sheris.ros2.robot import SimulatedRobot

    robot = Robot.reference()
    domain = _domain()
    node, peer = dds.Node(domain), dds.Node(domain)
    backend = SimulatedRobot(robot)
    rn = RobotNode(robot, backend, node)
    writer = TopicWriter(node, rn.ns, robot.joint_names, rn._every, rn._centre.tolist())
    for name in rn._every:  # a matched reader for each, as on a real graph; no listener:
        # a Python callback on Cyclone's threads would take this process's GIL in the middle
        # of the stages timed (the server's own subscriptions are polled by its loop)
        peer.reader(rn.topic(name), TYPES[name])
    time.sleep(1.0)
    rn._state_command("enable")
    servo = m.JointState(name=JOINTS, velocity=[0.0] * 7).serialize()
    decode = fastcdr.decoder(m.JointState)
    pc = time.perf_counter
    t: dict[str, list] = {k: [] for k in ("commands", "robot read", "FBG read + estimate",
                                          "controller", "command + sim step", "ring row",
                                          "decode servo_jv", "check servo_jv")}
    written = {name: [] for name in rn._every}
    for i in range(cycles):
        t0 = pc()
        sample = decode(servo)
        t1 = pc()
        cmd.joint_velocity("/SHER/servo_jv", sample.velocity, sample.name, robot)
        t2 = pc()
        while rn._inbox:
            rn._apply(*rn._inbox.popleft())
        t3 = pc()
        state = rn._state if rn._state is not None else backend.state()
        t4 = pc()
        forces = rn._forces(state)
        t5 = pc()
        if rn.mode is None:
            rn.mode = rn._idle_mode()
        out = rn.controller.step(rn.data, state.q, rn.mode.target(state.t, state.tip_pose))
        t6 = pc()
        backend.command(out.qd)
        backend.advance()
        rn.cycles += 1
        after = backend.state()
        rn._state = after
        t7 = pc()
        rn._put_row(rn.cycles, after, out.qd, *forces)
        t8 = pc()
        row = rn._ring.latest()
        v = row.tolist()
        stamp = (int(v[1]), 0)
        for name in rn._every:
            if (rn.cycles - writer.offsets[name]) % rn._every[name] == 0:
                a = pc()
                data = writer._pack(name, v, stamp)
                if data is not None:
                    fastcdr.write(writer._writers[name], data)
                    written[name].append(pc() - a)
        for k, dt in zip(t, (t3 - t2, t4 - t3, t5 - t4, t6 - t5, t7 - t6, t8 - t7, t1 - t0,
                             t2 - t1)):
            t[k].append(dt)
        if i % 100 == 0:
            time.sleep(0.001)
    peer.close()
    node.close()
    skip = min(200, cycles // 5)
    out = {k: _stats(v[skip:], 1e6) for k, v in t.items()}
    out.update({f"write {k}": _stats(v[skip // rn._every[k]:], 1e6) for k, v in written.items()})
    loop = ("commands", "robot read", "FBG read + estimate", "controller", "command + sim step",
            "ring row")
    out["loop (sum of medians)"] = {"median": sum(out[k]["median"] for k in loop)}
    out["writes per cycle (sum of median / every)"] = {"median": sum(
        out[f"write {k}"]["median"] / rn._every[k] for k in written)}
    return out


def publish_cost(domain: int, n: int) -> dict:
    """µs per JointState: the publisher's path vs a bare cyclonedds writer (interleaved); and
    decoding one, fastcdr vs cyclonedds."""
    pub, sub = dds.Node(domain), dds.Node(domain)
    got = [0]
    sub.subscribe("/bench/js", m.JointState, lambda s: got.__setitem__(0, got[0] + 1))
    w = pub.publisher("/bench/js", m.JointState)
    t_end = time.monotonic() + 10
    while w.get_publication_matched_status().current_count == 0 and time.monotonic() < t_end:
        time.sleep(0.01)
    packer = fastcdr.joint_state(JOINTS)
    decode = fastcdr.decoder(m.JointState)
    rng = np.random.default_rng(0)
    ours, bare, fast_in, bare_in = [], [], [], []
    for i in range(n):
        q, qd = rng.normal(size=7), rng.normal(size=7)
        t0 = time.perf_counter()
        st = m.stamp(time.time())
        data = packer.pack((st.sec, st.nanosec, *q.tolist(), *qd.tolist()))
        fastcdr.write(w, data)
        t1 = time.perf_counter()
        w.write(m.JointState(m.Header(m.stamp(time.time())), JOINTS, q.tolist(), qd.tolist(),
                             []))
        t2 = time.perf_counter()
        decode(data)
        t3 = time.perf_counter()
        m.JointState.deserialize(data)
        t4 = time.perf_counter()
        ours.append(t1 - t0)
        bare.append(t2 - t1)
        fast_in.append(t3 - t2)
        bare_in.append(t4 - t3)
        if i % 50 == 0:
            time.sleep(0.001)  # let the reader drain
    time.sleep(0.5)
    pub.close()
    sub.close()
    o, b, fi, bi = (_stats(x, 1e6) for x in (ours, bare, fast_in, bare_in))
    return {"sheris_us": o, "bare_us": b, "ratio_median": o["median"] / b["median"],
            "decode_sheris_us": fi, "decode_bare_us": bi,
            "decode_ratio_median": fi["median"] / bi["median"], "received": got[0]}


def latency(domain: int, samples: int, priority: int) -> dict:
    """servo_jv publish -> first measured_js reflecting it (ms), split at its stamp. The
    client's thread and its Cyclone threads at SCHED_FIFO ``priority`` (if allowed): it
    measures the server, not how long a loaded host keeps a Python client waiting."""
    from sheris.ros2.publisher import claim_realtime

    claim_realtime(priority)
    node = dds.Node(domain, priority=priority)
    events: list = []  # (arrival time.time(), velocity of snake_yaw, stamp)
    lock = threading.Lock()

    def on_js(js):
        now = time.time()
        with lock:
            events.append((now, js.velocity[5] if len(js.velocity) == 7 else 0.0,
                           js.header.stamp.sec + js.header.stamp.nanosec * 1e-9))

    node.subscribe("/SHER/measured_js", m.JointState, on_js)
    states = []
    node.subscribe("/SHER/operating_state", m.OperatingState, states.append, dds.LATCHED)
    servo = node.publisher("/SHER/servo_jv", m.JointState)
    command = node.publisher("/SHER/state_command", m.StringStamped, dds.LATCHED)
    t_end = time.monotonic() + 30
    while servo.get_publication_matched_status().current_count == 0 or \
            command.get_publication_matched_status().current_count == 0:
        if time.monotonic() > t_end:
            raise RuntimeError("the server's readers did not match")
        time.sleep(0.01)
    command.write(m.StringStamped(string="enable"))
    while not states or states[-1].state != "ENABLED":
        time.sleep(0.01)
    time.sleep(0.5)
    pad = lambda b: b.ljust((len(b) + 3) & ~3, b"\0")  # noqa: E731 (as the writer pads)
    flips = {v: pad(m.JointState(velocity=[0.0] * 5 + [v, 0.0]).serialize())
             for v in (0.1, -0.1)}  # written pre-serialized: no Python CDR in the client
    total, to_cycle, to_client, v = [], [], [], 0.1
    for _ in range(samples):
        v = -v
        with lock:
            before = events[-1][1] if events else 0.0
            start = len(events)
        t0 = time.time()
        deadline = t0 + 0.1
        found = None
        while time.time() < deadline:
            fastcdr.write(servo, flips[v])
            time.sleep(0.002)
            if found is None:
                with lock:
                    found = next((e for e in events[start:]
                                  if (e[1] - before) * np.sign(v) > 1e-4), None)
        if found is not None:
            total.append(found[0] - t0)
            to_cycle.append(found[2] - t0)
            to_client.append(found[0] - found[2])
    servo.write(m.JointState(velocity=[0.0] * 7))
    if priority:
        try:  # back to normal scheduling for the rest of the run
            os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
        except OSError:
            pass
    with lock:
        arrivals = np.array([e[0] for e in events])
    node.close()
    gaps = np.diff(arrivals) if len(arrivals) > 1 else np.zeros(1)
    return {**_stats(total, 1e3), "unit": "ms", "missed": samples - len(total),
            "to_cycle": _stats(to_cycle, 1e3), "to_client": _stats(to_client, 1e3),
            "measured_js_per_s": len(arrivals) / max(arrivals[-1] - arrivals[0], 1e-9)
            if len(arrivals) > 1 else 0.0, "measured_js_gap_p99_ms": float(
                np.percentile(gaps, 99) * 1e3)}


def serve(mode: str, priority: int, duration: float, samples: int,
          client_priority: int) -> dict:
    """One ``sheris serve --publisher MODE --priority N`` run: its latency and its loop."""
    domain = _domain()
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain))
    env.pop("CYCLONEDDS_URI", None)
    flags = ["-S"] if sys.flags.no_site else []
    server = subprocess.Popen([sys.executable, *flags, "-m", "sheris.cli.main", "serve",
                               "--duration", str(duration), "--publisher", mode,
                               "--priority", str(priority), "--json"],
                              stdout=subprocess.PIPE, text=True, env=env)
    assert "ready" in server.stdout.readline()
    t_start = time.monotonic()
    lat = latency(domain, samples, client_priority)
    server.wait(duration - (time.monotonic() - t_start) + 60)
    out = server.stdout.read()
    line = next((x for x in out.splitlines() if x.startswith("{")), None)
    loop = json.loads(line) if line else {"raw": out}
    return {"loop": loop, "latency_servo_jv_to_measured_js": lat,
            "load_average": os.getloadavg()}


def _claim_cpu(nice: int) -> bool:
    try:
        os.setpriority(os.PRIO_PROCESS, 0, nice)
        return True
    except OSError:
        return False


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--duration", type=float, default=60.0,
                    help="loop run per publisher (s), default 60")
    ap.add_argument("--latency-samples", type=int, default=200)
    ap.add_argument("--messages", type=int, default=3000)
    ap.add_argument("--cycles", type=int, default=3000, help="cycles of the stage profile")
    ap.add_argument("--configs", default=CONFIGS,
                    help=f"PUBLISHER:PRIORITY runs, in order (default {CONFIGS})")
    ap.add_argument("--nice", type=int, default=-10,
                    help="this process's niceness (default -10, the server's)")
    ap.add_argument("--client-priority", type=int, default=40,
                    help="SCHED_FIFO priority of the latency client (default 40; 0: none)")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    niced = _claim_cpu(args.nice)
    t_run = max(args.duration, 5.0)
    result = {"load_average_start": os.getloadavg(), "duration_s": t_run,
              "client_nice": args.nice if niced else 0}
    result["stages_us"] = stages(args.cycles)
    result["runs"] = {}
    for spec in args.configs.split(","):
        mode, _, priority = spec.partition(":")
        result["runs"][spec] = serve(mode, int(priority or 0), t_run, args.latency_samples,
                                     args.client_priority)
    result["publish_joint_state"] = publish_cost(_domain(), args.messages)
    result["load_average_end"] = os.getloadavg()
    if args.json:
        print(json.dumps(result, indent=2))
        return 0
    print(f"load average at start {result['load_average_start']}, client niceness "
          f"{result['client_nice']}")
    print("one cycle, µs (median, p99):")
    for k, s in result["stages_us"].items():
        p99 = f"{s['p99']:9.1f}" if "p99" in s else ""
        print(f"  {k:44s} {s['median']:8.1f} {p99}")
    print(f"{'':24s}" + "".join(f"{mode:>22s}" for mode in result["runs"]))
    rows = [("period median (ms)", lambda r: r["loop"]["period_median"] * 1e3),
            ("period p99 (ms)", lambda r: r["loop"]["period_p99"] * 1e3),
            ("overrun share", lambda r: r["loop"]["overrun_share"]),
            ("compute median (ms)", lambda r: r["loop"]["compute_median"] * 1e3),
            ("compute p99 (ms)", lambda r: r["loop"]["compute_p99"] * 1e3),
            ("cycles", lambda r: r["loop"]["cycles"]),
            ("latency median (ms)", lambda r: r["latency_servo_jv_to_measured_js"]["median"]),
            ("latency p99 (ms)", lambda r: r["latency_servo_jv_to_measured_js"]["p99"]),
            ("  to the cycle median", lambda r: r["latency_servo_jv_to_measured_js"]
             ["to_cycle"]["median"]),
            ("  to the cycle p99", lambda r: r["latency_servo_jv_to_measured_js"]
             ["to_cycle"]["p99"]),
            ("  to the client median", lambda r: r["latency_servo_jv_to_measured_js"]
             ["to_client"]["median"]),
            ("  to the client p99", lambda r: r["latency_servo_jv_to_measured_js"]
             ["to_client"]["p99"]),
            ("latency missed", lambda r: r["latency_servo_jv_to_measured_js"]["missed"]),
            ("measured_js per s", lambda r: r["latency_servo_jv_to_measured_js"]
             ["measured_js_per_s"]),
            ("load average (1 min)", lambda r: r["load_average"][0])]
    for label, f in rows:
        cells = []
        for r in result["runs"].values():
            try:
                cells.append(f"{f(r):22.4g}")
            except (KeyError, TypeError):
                cells.append(f"{'-':>22s}")
        print(f"{label:24s}" + "".join(cells))
    c = result["publish_joint_state"]
    print(f"publish JointState: sheris {c['sheris_us']['median']:.1f} µs (p99 "
          f"{c['sheris_us']['p99']:.1f}), bare cyclonedds {c['bare_us']['median']:.1f} µs (p99 "
          f"{c['bare_us']['p99']:.1f}), ratio {c['ratio_median']:.3f}")
    print(f"decode JointState: sheris {c['decode_sheris_us']['median']:.1f} µs, cyclonedds "
          f"{c['decode_bare_us']['median']:.1f} µs, ratio {c['decode_ratio_median']:.3f}")
    print(f"load average at end {result['load_average_end']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
