"""The 1 kHz teleoperation cycle's cost: ``TeleopSession.advance`` (device samples into the
mapping, the simulation's state, the control loop, the simulation's step, the force estimate,
the haptic feedback) per cycle, this tree's package against a baseline revision's, side by
side in one process.

The baseline is the Python package of git revision ``--baseline`` (default: the commit that
recorded ``tests/control/data/teleop_golden.npz``, the path before the cycle was sped up),
extracted with ``git archive`` into a temporary directory and imported as
``sheris_baseline``, on this tree's C++ core (the change did not touch it). Both run the same
streams from the same start, cycle by cycle interleaved (old, new, old, ...: a shared
machine's load hits both alike), and every cycle's command, status and feedback are checked to
be the same bits in both (the golden test's claim, on these streams too).

Cases:

- ``gizmo``: a 1 kHz device stream (the scripted circle; the view's gizmo and the Omni report
  at the loop's rate), the force estimated every 10th cycle (the session's default): the loop
  of ``sheris teleop`` / ``sheris serve`` / ``benchmarks/view.py``;
- ``view``: the same loop driven by the browser's target gizmo
  (:class:`~sheris.view.GizmoDevice`: a sample every cycle, the pose dragged on a 1 mm circle
  every 33rd cycle, as ``benchmarks/view.py``'s 30 Hz drag; the drag itself, on the web
  server's thread there, is not timed), the sample's making timed with the cycle;
- ``fuzz``: adversarial streams (:func:`sheris.teleop.fuzz.adversarial_stream`: NaN samples,
  jumps, bad quaternions, dropouts, ...), the force estimated every cycle: the fault
  campaign's (``sheris fuzz``).

Reported per case and path: the cycle's wall time and the thread's CPU time per cycle
(median, p99), the ratio new / old of the medians, and the load average.

    .venv/bin/python benchmarks/teleop.py [--cycles 2500] [--repeats 2] [--baseline REV]
"""

from __future__ import annotations

import argparse
import importlib
import json
import os
import subprocess
import sys
import tarfile
import tempfile
import time
from pathlib import Path

import numpy as np

import sheris
import sheris._core

ROOT = Path(__file__).resolve().parents[1]
GOLDEN = "tests/control/data/teleop_golden.npz"


def golden_commit() -> str:
    """The commit that added the golden recording ("teleop: record the session's golden
    outputs", 3f0a883 on its branch): the path before the speed-up."""
    out = subprocess.run(["git", "-C", str(ROOT), "log", "--diff-filter=A", "--format=%h",
                          "--", GOLDEN], check=True, capture_output=True, text=True).stdout
    return out.split()[-1]


def load_baseline(rev: str, into: Path):
    """The package ``sheris`` of revision ``rev`` as the module ``sheris_baseline`` (its
    ``_core`` is this tree's)."""
    data = subprocess.run(["git", "-C", str(ROOT), "archive", rev, "src/sheris"],
                          check=True, capture_output=True).stdout
    tar = into / "baseline.tar"
    tar.write_bytes(data)
    with tarfile.open(tar) as t:
        t.extractall(into, filter="data")
    (into / "src" / "sheris").rename(into / "sheris_baseline")
    sys.path.insert(0, str(into))
    sys.modules["sheris_baseline._core"] = sheris._core  # one core: its types registered once
    return importlib.import_module("sheris_baseline")


def streams(pkg, case: str, cycles: int, seed: int):
    """(samples, force_every) of a case, from the package's own stream makers."""
    if case == "gizmo":
        from_pkg = importlib.import_module(pkg.__name__ + ".teleop.device")
        return from_pkg.scripted_stream("circle", cycles * 1e-3), 10
    fuzz = importlib.import_module(pkg.__name__ + ".teleop.fuzz")
    return fuzz.adversarial_stream(np.random.default_rng(seed), cycles * 1e-3), 1


def make(pkg, force_every: int):
    session_mod = importlib.import_module(pkg.__name__ + ".teleop.session")
    control = importlib.import_module(pkg.__name__ + ".control")
    robot = pkg.Robot.reference()
    # the largest budget: a loaded machine's deadline stays out of the comparison
    config = control.ControllerConfig(cycle_budget=1.0)
    return session_mod.TeleopSession(robot, controller_config=config, force_every=force_every)


class Gizmo:
    """The view's gizmo as a player: a sample each cycle, dragged on a circle now and then."""

    def __init__(self, pkg, session):
        self.gizmo = importlib.import_module(pkg.__name__ + ".view").GizmoDevice(
            session.teleop_config)
        self.centre = session.robot.eye.centre_in_base
        pose = session.sim.state().tip_pose
        self.gizmo.engage(pose, self.centre)
        self.start, self.R = pose[:3, 3] - self.centre, pose[:3, :3]

    def drag(self, k: int) -> None:
        from scipy.spatial.transform import Rotation
        a = 2.0 * np.pi * 0.25 * k * 1e-3
        self.gizmo.set_pose(self.start + 1e-3 * np.array([np.cos(a) - 1.0, np.sin(a), 0.0]),
                            Rotation.from_matrix(self.R).as_quat(scalar_first=True))


def run_case(old_pkg, new_pkg, case: str, cycles: int, repeats: int) -> dict:
    times = {"old": ([], []), "new": ([], [])}
    for r in range(repeats):
        runs = {}
        for name, pkg in (("old", old_pkg), ("new", new_pkg)):
            samples, force_every = streams(pkg, "gizmo" if case == "view" else case, cycles,
                                           1000 + r)
            session = make(pkg, force_every)
            player = Gizmo(pkg, session) if case == "view" else importlib.import_module(
                pkg.__name__ + ".teleop.device").StreamPlayer(samples)
            runs[name] = (session, player)
        for k in range(cycles):
            outs = []
            for name in ("old", "new") if k % 2 == 0 else ("new", "old"):
                session, player = runs[name]
                if case == "view" and k % 33 == 0:
                    player.drag(k)
                w0, c0 = time.perf_counter(), time.thread_time()
                if case == "view":
                    session.advance((player.gizmo.sample(session.sim.time),))
                else:
                    session.play(player)
                c1, w1 = time.thread_time(), time.perf_counter()
                times[name][0].append(w1 - w0)
                times[name][1].append(c1 - c0)
                out, fb = session.loop.last, session.feedback
                outs.append((out.qd.tobytes(), out.status, out.message,
                             fb.force_in_device.tobytes(), fb.reason))
            if outs[0] != outs[1]:
                raise SystemExit(f"{case}, repeat {r}, cycle {k}: the paths differ: {outs}")
    out = {}
    for name, (wall, cpu) in times.items():
        wall, cpu = np.array(wall) * 1e6, np.array(cpu) * 1e6
        out[name] = {"wall_median_us": float(np.median(wall)),
                     "wall_p99_us": float(np.percentile(wall, 99)),
                     "cpu_median_us": float(np.median(cpu)),
                     "cpu_p99_us": float(np.percentile(cpu, 99))}
    out["ratio_wall_median"] = out["new"]["wall_median_us"] / out["old"]["wall_median_us"]
    out["ratio_cpu_median"] = out["new"]["cpu_median_us"] / out["old"]["cpu_median_us"]
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--cycles", type=int, default=2500, help="cycles per case and repeat")
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--baseline", default=None,
                    help="git revision of the old path (default: the golden's commit)")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    if args.baseline is None:
        args.baseline = golden_commit()
    load_before = os.getloadavg()
    with tempfile.TemporaryDirectory() as tmp:
        old = load_baseline(args.baseline, Path(tmp))
        result = {"baseline": args.baseline, "cycles": args.cycles, "repeats": args.repeats,
                  "cases": {c: run_case(old, sheris, c, args.cycles, args.repeats)
                            for c in ("gizmo", "view", "fuzz")}}
    result["load_average"] = {"before": load_before, "after": os.getloadavg()}
    if args.json:
        print(json.dumps(result, indent=2))
        return 0
    la = result["load_average"]
    print(f"teleop cycle (TeleopSession.advance), {args.repeats} x {args.cycles} cycles per "
          f"case, old = {args.baseline}, interleaved; load average "
          f"{la['before'][0]:.2f} -> {la['after'][0]:.2f}")
    print(f"{'case':8s} {'path':4s} {'wall med':>9s} {'wall p99':>9s} {'cpu med':>9s} "
          f"{'cpu p99':>9s}  (us per cycle)")
    for case, r in result["cases"].items():
        for name in ("old", "new"):
            v = r[name]
            print(f"{case:8s} {name:4s} {v['wall_median_us']:9.1f} {v['wall_p99_us']:9.1f} "
                  f"{v['cpu_median_us']:9.1f} {v['cpu_p99_us']:9.1f}")
        print(f"{case:8s} new/old medians: wall {r['ratio_wall_median']:.3f}, "
              f"cpu {r['ratio_cpu_median']:.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
