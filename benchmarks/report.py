"""The evaluation report's metrics from saved run files (``sheris report RUNS --no-report``).

For each run file (default: ``out/runs/*.npz`` from ``make demo``), the lens clearance series
that dominated the report's time, computed two ways side by side in this process: sheris's
(``min_lens_clearance``: exact distances only for the parts whose bound can reach each
sample's minimum, the shaft's segment by regula falsi) against the baseline it replaced (every
part exactly by bisection, then the minimum), their largest difference, then the whole
``series`` + ``summarise`` of the run. CPU seconds (``time.process_time``: the machine is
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
from sheris.control.geometry import lens_clearance, segment_lens_clearance_batch
from sheris.evaluation import EvaluationRun, series, summarise
from sheris.evaluation.metrics import _geometry, min_lens_clearance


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
    totals = {"sheris": 0.0, "baseline": 0.0, "series": 0.0}
    for path in files:
        run = EvaluationRun.load(path)
        robot = run.robot()
        q = run.recording.q[::args.stride]
        frames, a, b, _ = _geometry(robot, q)
        snake = frames[:, SNAKE_BASE_FRAME:, :3, 3]
        body, shaft_r = robot.params.snake.radius, robot.params.tool.shaft_radius
        parts_a = np.concatenate((a[:, None], snake), axis=1)
        parts_b = np.concatenate((b[:, None], snake), axis=1)
        radii = np.array([shaft_r] + [body] * snake.shape[1])
        new_t, old_t = [], []
        for _ in range(args.repeats):  # interleaved
            new, t = _timed(lambda: min_lens_clearance(parts_a, parts_b, radii, robot.eye), 1)
            new_t += t
            old, t = _timed(lambda: np.minimum(
                lens_clearance(snake.reshape(-1, 3), robot.eye).reshape(len(q), -1).min(axis=1)
                - body, segment_lens_clearance_batch(a, b, robot.eye) - shaft_r), 1)
            old_t += t
        _, whole = _timed(lambda: summarise(robot, run, series(robot, run)), 1)
        med_new, med_old = float(np.median(new_t)), float(np.median(old_t))
        totals["sheris"] += med_new
        totals["baseline"] += med_old
        totals["series"] += whole[0]
        print(f"{run.trajectory.name:<26} {len(q):>6} samples: lens sheris {med_new:.2f} s "
              f"(p99 {np.percentile(new_t, 99):.2f}), baseline {med_old:.2f} s "
              f"(p99 {np.percentile(old_t, 99):.2f}), {med_old / med_new:.1f}x; max difference "
              f"{np.abs(new - old).max():.2g} m; whole series + summary {whole[0]:.2f} s")
    print(f"all runs: lens {totals['sheris']:.2f} s against {totals['baseline']:.2f} s "
          f"({totals['baseline'] / totals['sheris']:.1f}x); series + summaries "
          f"{totals['series']:.2f} s; load average now {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
