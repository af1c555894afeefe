"""The evaluation report's metrics from saved run files (``sheris report RUNS --no-report``).

For each run file (default: ``out/runs/*.npz`` from ``make demo``), the lens clearance series
over the shaft inside the eye and the snake's rigid pieces, which dominated the report's time,
computed three ways side by side in this process: the core's (``core_min_lens_clearance``, what
reports use: bound-pruned, the controller's segment distance in C++), numpy's
(``min_lens_clearance``, the fault campaign's independent measure: pruned by the same bounds,
regula falsi) and the baseline (every part exactly by bisection, then the minimum), their
largest differences, then the whole ``series`` + ``summarise`` of the run. CPU seconds (``time.process_time``: the machine is
shared), medians and p99 of the repeats, run interleaved; the load average is printed.

    .venv/bin/python benchmarks/report.py [RUN.npz ...] [--repeats 3] [--stride 1]
"""

from __future__ import annotations

import argparse
import glob
import os
import time

import numpy as np

from sheris.control.bodies import SNAKE_BASE_FRAME
from sheris.control.geometry import segment_lens_clearance_batch
from sheris.evaluation import EvaluationRun, series, summarise
from sheris.evaluation.metrics import _geometry, core_min_lens_clearance, min_lens_clearance


def _timed(fn, repeats):
    out, times = None, []
    for _ in range(repeats):
        t0 = time.process_time()
        out = fn()
        times.append(time.process_time() - t0)
    return out, times


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("runs", nargs="*")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--stride", type=int, default=1, help="use every STRIDE-th sample")
    args = ap.parse_args()
    files = args.runs or sorted(glob.glob("out/runs/*.npz"))
    if not files:
        raise SystemExit("no run files: give some, or run `make demo` for out/runs/")
    print(f"load average {os.getloadavg()[0]:.2f} (1 min); CPU seconds, median / p99 of "
          f"{args.repeats}")
    totals = {"core": 0.0, "numpy": 0.0, "baseline": 0.0, "series": 0.0}
    for path in files:
        run = EvaluationRun.load(path)
        robot = run.robot()
        q = run.recording.q[::args.stride]
        frames, a, b, _ = _geometry(robot, q)
        snake = frames[:, SNAKE_BASE_FRAME:, :3, 3]
        body, shaft_r = robot.params.snake.radius, robot.params.tool.shaft_radius
        parts_a = np.concatenate((a[:, None], snake[:, :-1]), axis=1)
        parts_b = np.concatenate((b[:, None], snake[:, 1:]), axis=1)
        radii = np.array([shaft_r] + [body] * (snake.shape[1] - 1))

        def baseline():
            flat = segment_lens_clearance_batch(parts_a.reshape(-1, 3), parts_b.reshape(-1, 3),
                                                robot.eye)
            return (flat.reshape(len(q), -1) - radii).min(axis=1)

        times = {"core": [], "numpy": [], "baseline": []}
        for _ in range(args.repeats):  # interleaved
            core, t = _timed(lambda: core_min_lens_clearance(robot, parts_a, parts_b, radii), 1)
            times["core"] += t
            pruned, t = _timed(lambda: min_lens_clearance(parts_a, parts_b, radii, robot.eye), 1)
            times["numpy"] += t
            old, t = _timed(baseline, 1)
            times["baseline"] += t
        _, whole = _timed(lambda: summarise(robot, run, series(robot, run)), 1)
        med = {k: float(np.median(v)) for k, v in times.items()}
        for k in med:
            totals[k] += med[k]
        totals["series"] += whole[0]
        p99 = {k: float(np.percentile(v, 99)) for k, v in times.items()}
        print(f"{run.trajectory.name:<26} {len(q):>6} samples: lens core {med['core']:.3f} s "
              f"(p99 {p99['core']:.3f}), numpy {med['numpy']:.2f} s (p99 {p99['numpy']:.2f}), "
              f"baseline {med['baseline']:.2f} s (p99 {p99['baseline']:.2f}); core "
              f"{med['baseline'] / med['core']:.0f}x the baseline, numpy "
              f"{med['baseline'] / med['numpy']:.1f}x; max difference core-baseline "
              f"{np.abs(core - old).max():.2g} m, numpy-baseline {np.abs(pruned - old).max():.2g}"
              f" m; whole series + summary {whole[0]:.2f} s")
    print(f"all runs: lens core {totals['core']:.2f} s, numpy {totals['numpy']:.2f} s, baseline "
          f"{totals['baseline']:.2f} s ({totals['baseline'] / totals['core']:.0f}x, "
          f"{totals['baseline'] / totals['numpy']:.1f}x); series + summaries "
          f"{totals['series']:.2f} s; load average now {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
