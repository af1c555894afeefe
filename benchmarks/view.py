"""Live view cost: the 1 kHz teleoperation loop with and without a browser watching.

The loop runs in its own thread, paced to 1 ms like ``sheris serve``'s (sleep to the next
deadline): a :class:`~sheris.teleop.TeleopSession` driven by the target gizmo, which a
stand-in browser (viser's websocket protocol on 127.0.0.1, ``tests/view/view_client.py``)
drags on a 1 mm circle at 30 Hz while it receives every scene update, in its own process as a
real browser is (in a thread of this one, its websocket reading took this process's GIL for
every message: a cost of the benchmark, not of the view). Two cases, interleaved
``--repeats`` times in the same process:

- ``bare``: the same loop and gizmo motion fed directly, no view;
- ``view``: :class:`~sheris.view.server.LiveView` at 30 Hz, the session watched (a frame
  built whenever the view wants one), one client connected; its blocks of 500 cycles
  alternate drawing and paused (the client connected, nothing drawn or sent), a baseline side
  by side in the same run that a shared machine's load drift cannot separate.

Reported: the loop period, the cycle's compute time and the loop thread's CPU time per cycle
(median, p99, over all cycles of each case), the ratios view / bare of the medians (per repeat,
then their median), the drawing / paused block ratios (the goal: period within 5 %), the
view's frames drawn per second while drawing (the goal: >= 30), overruns, and the load
average.

Then ``sheris serve``'s loop (``--serve`` s, default 10; the robot node, its publisher process,
SCHED_FIFO) with the view reading its snapshots and a browser connected, its 500 ms blocks
alternately drawing and paused: the period medians and p99 of both and their ratio.

    .venv/bin/python benchmarks/view.py [--repeats 3] [--duration 4] [--serve 10] [--json]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from sheris import Robot
from sheris.teleop import TeleopSession
from sheris.view import GizmoDevice
from sheris.view.loops import watch_session
from sheris.view.server import COMMANDS, LiveView

CLIENT = Path(__file__).resolve().parents[1] / "tests" / "view" / "view_client.py"
sys.path.insert(0, str(CLIENT.parent))
from view_client import wait_for  # noqa: E402

PERIOD = 1e-3
#: Cycles per block of the within-run comparison (drawing on, then paused, alternately).
BLOCK = 500


def loop(session, gizmo, duration: float, on_block=None):
    """The paced loop (its own thread): periods, compute times (wall), the loop thread's CPU
    time per cycle (s), overruns; ``on_block(k)`` before each block of BLOCK cycles."""
    out = {}

    def run():
        n = int(round(duration / PERIOD))
        periods, compute, cpu = np.empty(n), np.empty(n), np.empty(n)
        overruns, next_t, last = 0, time.perf_counter(), None
        for i in range(n):
            if on_block is not None and i % BLOCK == 0:
                on_block(i // BLOCK)
            start, c0 = time.perf_counter(), time.thread_time()
            periods[i] = start - last if last is not None else PERIOD
            last = start
            sample = gizmo.sample(session.sim.time)
            session.advance(() if sample is None else (sample,))
            end = time.perf_counter()
            compute[i], cpu[i] = end - start, time.thread_time() - c0
            next_t += PERIOD
            if end > next_t:
                overruns += 1
                if end - next_t > 0.02:
                    next_t = end
            delay = next_t - time.perf_counter()
            if delay > 0:
                time.sleep(delay)
        out["result"] = periods[1:], compute[1:], cpu[1:], overruns

    th = threading.Thread(target=run, name="bench-loop")
    th.start()
    th.join()
    return out["result"]


def dragger(move, centre_in_eye, R, stop: threading.Event) -> threading.Thread:
    """Drag the gizmo on a 1 mm circle at 30 Hz (a hand on the mouse)."""
    def run():
        t0 = time.perf_counter()
        while not stop.wait(1.0 / 30.0):
            a = 2.0 * math.pi * 0.25 * (time.perf_counter() - t0)
            p = centre_in_eye + 1e-3 * np.array([math.cos(a) - 1.0, math.sin(a), 0.0])
            move(p, Rotation.from_matrix(R).as_quat(scalar_first=True))
    th = threading.Thread(target=run, daemon=True)
    th.start()
    return th


class BrowserProcess:
    """The browser stand-in (``tests/view/view_client.py``) in its own process, as a real
    browser is: receiving the scene and dragging the gizmo cost the view's process nothing of
    its own (in a thread here they took this process's GIL for every message)."""

    def __init__(self, port: int):
        self.proc = subprocess.Popen(
            [sys.executable, str(CLIENT), str(port)], stdin=subprocess.PIPE,
            stdout=subprocess.PIPE, text=True)
        if self.proc.stdout.readline().strip() != "connected":
            self.proc.kill()
            raise RuntimeError("the browser stand-in did not connect")

    def drag(self, position_mm, wxyz) -> None:
        self.proc.stdin.write(" ".join(repr(float(v)) for v in (*position_mm, *wxyz)) + "\n")
        self.proc.stdin.flush()

    def close(self) -> int:
        """Stop it; the messages it received."""
        self.proc.stdin.close()
        out = self.proc.stdout.read()
        self.proc.wait(10)
        return int(out.split()[-1]) if out.split() else 0


def case(robot, duration: float, with_view: bool) -> dict:
    session = TeleopSession(robot)
    gizmo = GizmoDevice(session.teleop_config)
    view = browser = None
    stop = threading.Event()
    received = 0
    try:
        if with_view:
            view = LiveView(robot, "127.0.0.1", 0, controls=COMMANDS, gizmo=gizmo).start()
            watch_session(session, view, gizmo)
            browser = BrowserProcess(view.port)
            wait_for(lambda: view.clients() == 1, what="the client")
            view.commands.append("enable")
            session.advance(())
            wait_for(lambda: view._gizmo.visible, what="the gizmo")
            p, R = gizmo.pose()
            browser.drag(p * 1e3, Rotation.from_matrix(R).as_quat(scalar_first=True))
        else:
            gizmo.engage(session.sim.state().tip_pose, robot.eye.centre_in_base)
            p, R = gizmo.pose()
            dragger(gizmo.set_pose, p, R, stop)
        updates0 = view.updates if view else 0
        wall0 = time.perf_counter()
        on_block = None
        if view is not None:  # odd blocks paused: the same run, a client connected, no drawing
            def on_block(k):
                view.paused = k % 2 == 1
        periods, compute, cpu, overruns = loop(session, gizmo, duration, on_block)
        wall = time.perf_counter() - wall0
        updates = view.updates - updates0 if view else 0
        if browser is not None:
            received, browser = browser.close(), None
        return {"periods": periods, "compute": compute, "cpu": cpu, "overruns": overruns,
                # drawing half the time (on blocks only)
                "frames_per_s": 2.0 * updates / wall if view else 0.0,
                "messages_received": received,
                "tip_moved": float(np.linalg.norm(session.sim.state().tip_pose[:3, 3]
                                                  - robot.eye.centre_in_base - p)),
                "gizmo_moves": gizmo.moves}
    finally:
        stop.set()
        if browser is not None:
            browser.close()
        if view is not None:
            view.stop()


def serve_case(robot, duration: float, priority: int) -> dict:
    """``sheris serve``'s loop (the robot node on the simulation, its publisher process, the
    loop under SCHED_FIFO ``priority`` if allowed) with the view (``watch_node``) and the
    browser stand-in connected, ENABLED and holding; blocks of 500 ms alternately drawing and
    paused. Its period medians per block (the node's own record of its cycles)."""
    import random

    from sheris.ros2 import dds
    from sheris.ros2.node import RobotNode
    from sheris.ros2.robot import SimulatedRobot
    from sheris.view.loops import watch_node

    participant = dds.Node(random.SystemRandom().randint(150, 230))
    node = RobotNode(robot, SimulatedRobot(robot), participant, priority=priority)
    gizmo = GizmoDevice()
    view = LiveView(robot, "127.0.0.1", 0, controls=COMMANDS, gizmo=gizmo).start()
    watch_node(node, view, gizmo)
    browser = None
    try:
        node.start()
        browser = BrowserProcess(view.port)
        wait_for(lambda: view.clients() == 1, what="the client")
        node._queue("state", "enable")
        time.sleep(1.0)
        marks, updates = [], []
        for k in range(max(2, int(duration / 0.5)) // 2 * 2):
            view.paused = k % 2 == 1
            marks.append(node.cycles)
            u0 = view.updates
            time.sleep(0.5)
            updates.append(view.updates - u0)
        marks.append(node.cycles)
        periods = np.array(node._periods)  # [i]: between cycles i + 1 and i + 2
        blocks = [periods[a:b - 1] for a, b in zip(marks[:-1], marks[1:])]
        ratios = [float(np.median(on) / np.median(off)) for on, off in zip(blocks[::2],
                                                                            blocks[1::2])]
        drawing = np.concatenate(blocks[::2])
        paused = np.concatenate(blocks[1::2])
        stats = node.loop_stats()
        return {"blocks_ratio_period_median": statistics.median(ratios), "pairs": len(ratios),
                "drawing_period_median": float(np.median(drawing)),
                "drawing_period_p99": float(np.percentile(drawing, 99)),
                "paused_period_median": float(np.median(paused)),
                "paused_period_p99": float(np.percentile(paused, 99)),
                "drawing_overrun_share": float(np.mean(drawing > 1.05e-3)),
                "paused_overrun_share": float(np.mean(paused > 1.05e-3)),
                "frames_per_s": statistics.median(u / 0.5 for u in updates[::2]),
                "compute_median": stats["compute_median"]}
    finally:
        if browser is not None:
            browser.close()
        node.stop()
        view.stop()
        participant.close()


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--duration", type=float, default=4.0, help="s per case and repeat")
    ap.add_argument("--serve", type=float, default=10.0,
                    help="s of sheris serve's loop with the view, drawing and paused blocks "
                    "(0: none; default 10)")
    ap.add_argument("--priority", type=int, default=50,
                    help="SCHED_FIFO priority of the serve loop (default 50, as sheris serve)")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    robot = Robot.reference()
    runs = {"bare": [], "view": []}
    for _ in range(args.repeats):
        for name in ("bare", "view"):
            runs[name].append(case(robot, args.duration, name == "view"))
    result = {"load_average": os.getloadavg(), "repeats": args.repeats,
              "duration": args.duration}
    for name, rs in runs.items():
        periods = np.concatenate([r["periods"] for r in rs])
        compute = np.concatenate([r["compute"] for r in rs])
        result[name] = {
            "period_median": float(np.median(periods)),
            "period_p99": float(np.percentile(periods, 99)),
            "compute_median": float(np.median(compute)),
            "compute_p99": float(np.percentile(compute, 99)),
            "cpu_median": float(np.median(np.concatenate([r["cpu"] for r in rs]))),
            "overrun_share": sum(r["overruns"] for r in rs) / len(periods),
            "frames_per_s": statistics.median(r["frames_per_s"] for r in rs),
            "gizmo_moves": sum(r["gizmo_moves"] for r in rs),
            "messages_received": sum(r["messages_received"] for r in rs)}
    # within the view's runs: each drawing block against the paused block after it
    block_ratio = {"period": [], "cpu": []}
    for r in runs["view"]:
        n = len(r["periods"]) // BLOCK
        for k in range(0, n - 1, 2):
            on, off = slice(k * BLOCK, (k + 1) * BLOCK), slice((k + 1) * BLOCK, (k + 2) * BLOCK)
            for key, name in (("period", "periods"), ("cpu", "cpu")):
                block_ratio[key].append(float(np.median(r[name][on]) / np.median(r[name][off])))
    result["blocks_ratio_period_median"] = statistics.median(block_ratio["period"])
    result["blocks_ratio_cpu_median"] = statistics.median(block_ratio["cpu"])
    result["block_pairs"] = len(block_ratio["period"])
    pairs = list(zip(runs["bare"], runs["view"]))
    result["ratio_period_median"] = statistics.median(
        float(np.median(v["periods"]) / np.median(b["periods"])) for b, v in pairs)
    result["ratio_period_p99"] = statistics.median(
        float(np.percentile(v["periods"], 99) / np.percentile(b["periods"], 99))
        for b, v in pairs)
    result["ratio_compute_median"] = statistics.median(
        float(np.median(v["compute"]) / np.median(b["compute"])) for b, v in pairs)
    result["ratio_cpu_median"] = statistics.median(
        float(np.median(v["cpu"]) / np.median(b["cpu"])) for b, v in pairs)
    if args.serve > 0:
        result["serve"] = serve_case(robot, args.serve, args.priority)
        result["load_average_end"] = os.getloadavg()
    if args.json:
        print(json.dumps(result, indent=2))
        return 0
    print(f"live view cost: 1 kHz teleop loop, {args.repeats} x {args.duration:g} s per case, "
          f"load average {' '.join(f'{x:.2f}' for x in result['load_average'])}")
    for name in ("bare", "view"):
        r = result[name]
        print(f"  {name:4s}: period median {r['period_median'] * 1e3:.3f} ms, p99 "
              f"{r['period_p99'] * 1e3:.3f} ms; compute median {r['compute_median'] * 1e3:.3f}"
              f" ms, p99 {r['compute_p99'] * 1e3:.3f} ms, loop-thread CPU median "
              f"{r['cpu_median'] * 1e3:.3f} ms; overruns {r['overrun_share']:.1%}"
              + (f"; view {r['frames_per_s']:.1f} frames/s" if name == "view" else ""))
    print(f"  view / bare: period median {result['ratio_period_median']:.3f}, p99 "
          f"{result['ratio_period_p99']:.3f}; compute median "
          f"{result['ratio_compute_median']:.3f}, loop-thread CPU median "
          f"{result['ratio_cpu_median']:.3f}")
    print(f"  drawing / paused blocks of the same runs ({result['block_pairs']} pairs of "
          f"{BLOCK} cycles): period median {result['blocks_ratio_period_median']:.3f}, "
          f"loop-thread CPU median {result['blocks_ratio_cpu_median']:.3f} "
          "(goal: period within 5 %, >= 30 frames/s)")
    if "serve" in result:
        r = result["serve"]
        print(f"  sheris serve's loop with the view ({r['pairs']} pairs of 500 ms blocks, load "
              f"average at the end {' '.join(f'{x:.2f}' for x in result['load_average_end'])}):"
              f" period median drawing {r['drawing_period_median'] * 1e3:.3f} ms (p99 "
              f"{r['drawing_period_p99'] * 1e3:.3f}), paused {r['paused_period_median'] * 1e3:.3f}"
              f" ms (p99 {r['paused_period_p99'] * 1e3:.3f}); drawing / paused "
              f"{r['blocks_ratio_period_median']:.3f}; periods over 1.05 ms "
              f"{r['drawing_overrun_share']:.1%} / {r['paused_overrun_share']:.1%}; view "
              f"{r['frames_per_s']:.1f} frames/s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
