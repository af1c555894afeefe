"""ROS 2 node speed: the 1 kHz loop with every topic on, the servo_jv -> measured_js latency on
loopback, and the cost of one published message beside a bare Cyclone DDS publisher.

1. Loop: ``sheris serve`` in a subprocess (default options: every topic on at its default
   rate, FBG read and estimate every cycle), ENABLED and holding, for ``--duration`` s (default
   60); its loop period median / p99 and the share of overrun cycles (a cycle that ends after
   its deadline), as it reports them on exit.
2. Latency: on the same server, this process streams ``servo_jv`` on ``snake_yaw``, flipping
   its sign every 100 ms; the latency is the time from each flip's publish to the first
   ``measured_js`` whose velocity has moved toward the new command (loopback, two processes).
3. Cost per message, in this process, interleaved: the node's publish path (a fixed-shape
   JointState packed by ``sheris.ros2.fastcdr`` and written) against a bare cyclonedds-python
   writer of the same type (``writer.write(JointState(...))``), with a reader matched in
   another participant; median and p99 of each and their ratio.

    .venv/bin/python benchmarks/ros2.py [--duration 60] [--latency-samples 200] [--json]
"""

from __future__ import annotations

import argparse
import json
import os
import random
import re
import subprocess
import sys
import threading
import time

import numpy as np

from sheris.ros2 import dds, fastcdr
from sheris.ros2 import messages as m

JOINTS = ["sher_x", "sher_y", "sher_z", "sher_roll", "sher_tilt", "snake_yaw", "snake_pitch"]


def _stats(a) -> dict:
    a = np.asarray(a)
    return {"median": float(np.median(a)), "p99": float(np.percentile(a, 99)), "n": len(a)}


def publish_cost(domain: int, n: int) -> dict:
    """µs per JointState: the node's path vs a bare cyclonedds writer (interleaved)."""
    pub, sub = dds.Node(domain), dds.Node(domain)
    got = [0]
    sub.subscribe("/bench/js", m.JointState, lambda s: got.__setitem__(0, got[0] + 1))
    w = pub.publisher("/bench/js", m.JointState)
    t_end = time.monotonic() + 10
    while w.get_publication_matched_status().current_count == 0 and time.monotonic() < t_end:
        time.sleep(0.01)
    packer = fastcdr.joint_state(JOINTS)
    rng = np.random.default_rng(0)
    ours, bare = [], []
    for i in range(n):
        q, qd = rng.normal(size=7), rng.normal(size=7)
        t0 = time.perf_counter()
        st = m.stamp(time.time())
        fastcdr.write(w, packer.pack((st.sec, st.nanosec, *q.tolist(), *qd.tolist())))
        t1 = time.perf_counter()
        w.write(m.JointState(m.Header(m.stamp(time.time())), JOINTS, q.tolist(), qd.tolist(),
                             []))
        t2 = time.perf_counter()
        ours.append(t1 - t0)
        bare.append(t2 - t1)
        if i % 50 == 0:
            time.sleep(0.001)  # let the reader drain
    time.sleep(0.5)
    pub.close()
    sub.close()
    o, b = _stats(ours), _stats(bare)
    return {"sheris_us": {k: v * 1e6 if k != "n" else v for k, v in o.items()},
            "bare_us": {k: v * 1e6 if k != "n" else v for k, v in b.items()},
            "ratio_median": o["median"] / b["median"], "received": got[0]}


def latency(domain: int, samples: int) -> dict:
    """servo_jv publish -> first measured_js reflecting it (s)."""
    node = dds.Node(domain)
    events: list = []  # (arrival, velocity of snake_yaw)
    lock = threading.Lock()

    def on_js(js):
        with lock:
            events.append((time.perf_counter(), js.velocity[5] if len(js.velocity) == 7 else 0))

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
    out, v = [], 0.1
    for _ in range(samples):
        v = -v
        with lock:
            before = events[-1][1] if events else 0.0
            start = len(events)
        t0 = time.perf_counter()
        deadline = t0 + 0.1
        found = None
        while time.perf_counter() < deadline:
            servo.write(m.JointState(velocity=[0.0] * 5 + [v, 0.0]))
            time.sleep(0.002)
            if found is None:
                with lock:
                    for t, vel in events[start:]:
                        if (vel - before) * np.sign(v) > 1e-4:
                            found = t - t0
                            break
        if found is not None:
            out.append(found)
    servo.write(m.JointState(velocity=[0.0] * 7))
    node.close()
    return {**{k: val * 1e3 if k != "n" else val for k, val in _stats(out).items()},
            "unit": "ms", "missed": samples - len(out)}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--duration", type=float, default=60.0, help="loop run (s), default 60")
    ap.add_argument("--latency-samples", type=int, default=200)
    ap.add_argument("--messages", type=int, default=3000)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    domain = random.SystemRandom().randint(1, 101)
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain))
    env.pop("CYCLONEDDS_URI", None)
    t_run = max(args.duration, 5.0)
    flags = ["-S"] if sys.flags.no_site else []
    server = subprocess.Popen([sys.executable, *flags, "-m", "sheris.cli.main", "serve",
                               "--duration", str(t_run)], stdout=subprocess.PIPE, text=True,
                              env=env)
    assert "ready" in server.stdout.readline()
    t_start = time.monotonic()
    lat = latency(domain, args.latency_samples)
    cost = publish_cost(domain + 1 if domain < 101 else domain - 1, args.messages)
    server.wait(t_run - (time.monotonic() - t_start) + 60)
    summary = server.stdout.read()
    mt = re.search(r"(\d+) cycles, period median ([\d.]+) ms, p99 ([\d.]+) ms, overruns "
                   r"([\d.]+)%", summary)
    loop = {"cycles": int(mt[1]), "period_median_ms": float(mt[2]), "period_p99_ms":
            float(mt[3]), "overrun_share": float(mt[4]) / 100} if mt else {"raw": summary}
    result = {"load_average": os.getloadavg(), "duration_s": t_run, "loop": loop,
              "latency_servo_jv_to_measured_js": lat, "publish_joint_state": cost}
    if args.json:
        print(json.dumps(result, indent=2))
    else:
        print(f"load average {result['load_average']}")
        print(f"loop ({t_run:g} s, every topic on): {loop}")
        print(f"servo_jv -> measured_js: median {lat['median']:.3f} ms, p99 {lat['p99']:.3f} ms"
              f" ({lat['n']} samples, {lat['missed']} missed)")
        print(f"publish JointState: sheris {cost['sheris_us']['median']:.1f} µs (p99 "
              f"{cost['sheris_us']['p99']:.1f}), bare cyclonedds {cost['bare_us']['median']:.1f}"
              f" µs (p99 {cost['bare_us']['p99']:.1f}), ratio {cost['ratio_median']:.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
