"""Planning benchmarks: validity checks, roadmap building, queries, success rate, timing.

    .venv/bin/python benchmarks/planning.py [--quick] [--json FILE]

Targets (issue 6): validity <= 5 us per configuration batched; a 2000-node roadmap in <= 2 s;
a query in <= 10 ms; >= 99 % success on random start/goal pairs that have a path.

* Validity: a batch of configurations drawn uniformly from the planner's sampling box, checked
  in one call (the full report with margins, and the verdict alone), against the baseline run
  side by side: the same checker called once per configuration in a Python loop.
* Roadmap: OMPL PRM with 2000 milestones, every edge checked at the resolution (eager), and the
  lazy variant (edges checked when a query first uses them); PRM* for comparison.
* Queries on the 2000-node PRM roadmap: pairs of valid configurations near the obstacles whose
  straight line is blocked (uniform pairs are joined by a straight line 99 % of the time).
* Success: a pair "has a path" when a dense reference roadmap (8000 milestones, another seed)
  joins it; success is the share of those pairs the 2000-node roadmap joins too.

Times are medians of repeated runs, wall clock and process CPU; the machine (2 cores) is shared
with other jobs, so wall times are noisy: the load average is printed with them.
"""

from __future__ import annotations

import argparse
import json
import os
import time

import numpy as np

from sheris import Robot
from sheris.planning import Planner, Roadmap, time_path
from sheris.planning.ompl_space import eye_bounds


def _timed(fn, repeats):
    wall, cpu = [], []
    out = None
    for _ in range(repeats):
        w, c = time.perf_counter(), time.process_time()
        out = fn()
        wall.append(time.perf_counter() - w)
        cpu.append(time.process_time() - c)
    return float(np.median(wall)), float(np.median(cpu)), out


def bench_validity(checker, motion, n, repeats):
    low, high = eye_bounds(motion)
    x = np.random.default_rng(0).uniform(low, high, (n, 5))
    full_w, full_c, rep = _timed(lambda: checker.check_eye(x), repeats)
    fast_w, fast_c, _ = _timed(lambda: checker.valid_eye(x), repeats)
    m = min(1000, n)
    loop_w, loop_c, _ = _timed(lambda: [checker.check_eye(x[i:i + 1]) for i in range(m)],
                               max(repeats // 2, 1))
    us = 1e6
    return {
        "configurations": n, "valid_fraction": float(rep.valid.mean()),
        "batched_report_us": full_w / n * us, "batched_report_cpu_us": full_c / n * us,
        "batched_verdict_us": fast_w / n * us, "batched_verdict_cpu_us": fast_c / n * us,
        "loop_us": loop_w / m * us, "loop_cpu_us": loop_c / m * us,
        "ratio_loop_over_batched": (loop_w / m) / (full_w / n),
    }


def bench_build(motion, nodes, repeats, planner="PRM", lazy=False):
    walls, cpus, edges = [], [], []
    roadmap = None
    for seed in range(repeats):
        w, c = time.perf_counter(), time.process_time()
        roadmap = Roadmap.build(motion, nodes, planner=planner, seed=seed, lazy=lazy)
        walls.append(time.perf_counter() - w)
        cpus.append(time.process_time() - c)
        edges.append(roadmap.edge_count)
    return {"planner": planner, "lazy": lazy, "nodes": nodes, "edges": int(np.median(edges)),
            "build_s": float(np.median(walls)), "build_cpu_s": float(np.median(cpus)),
            "components": roadmap.components()}, roadmap


def hard_pairs(checker, motion, count, seed):
    """Valid configurations near an obstacle, paired, whose straight line is blocked."""
    low, high = eye_bounds(motion)
    rng = np.random.default_rng(seed)
    x = rng.uniform(low, high, (60000, 5))
    x = x[checker.valid_eye(x)]
    rep = checker.check_eye(x)
    near = x[(rep.checks["lens"].margin < 5e-4) | (rep.checks["light_pipe"].margin < 5e-4)
             | (rep.checks["line_of_sight"].margin < 3e-4)]
    pairs = []
    while len(pairs) < count:
        a = near[rng.integers(0, len(near), 2000)]
        b = near[rng.integers(0, len(near), 2000)]
        blocked = ~motion.check_edges(a, b, ends=False)
        pairs += list(zip(a[blocked], b[blocked]))
    return pairs[:count]


def bench_queries(roadmap, pairs):
    wall, cpu, search, simplify, ok, waypoints = [], [], [], [], 0, []
    for a, b in pairs:
        w, c = time.perf_counter(), time.process_time()
        res = roadmap.query(a, b)
        wall.append(time.perf_counter() - w)
        cpu.append(time.process_time() - c)
        search.append(res.search_time)
        simplify.append(res.simplify_time)
        ok += res.ok
        if res.ok:
            waypoints.append(len(res.waypoints))
    ms = 1e3
    return {"pairs": len(pairs), "answered": ok,
            "query_ms": float(np.median(wall)) * ms, "query_p90_ms": float(np.percentile(wall, 90)) * ms,
            "query_cpu_ms": float(np.median(cpu)) * ms,
            "search_ms": float(np.median(search)) * ms, "simplify_ms": float(np.median(simplify)) * ms,
            "mean_waypoints": float(np.mean(waypoints)) if waypoints else 0.0}


def bench_success(roadmap, reference, pairs):
    have = [(a, b) for a, b in pairs if reference.query(a, b, simplify=False).ok]
    solved = sum(roadmap.query(a, b, simplify=False).ok for a, b in have)
    return {"pairs": len(pairs), "have_a_path": len(have), "solved": solved,
            "success_rate": solved / max(len(have), 1),
            "reference_nodes": reference.node_count}


def bench_timing(robot, roadmap, pairs):
    paths = [roadmap.query(a, b).waypoints for a, b in pairs[:20]]
    paths = [p for p in paths if len(p)]
    wall, cpu, out = _timed(lambda: [time_path(robot, p) for p in paths], 3)
    ratios = np.array([t.limit_ratios() for t in out])
    return {"paths": len(paths), "time_path_ms": wall / len(paths) * 1e3,
            "mean_duration_s": float(np.mean([t.duration for t in out])),
            "peak_velocity_ratio": float(ratios[:, 0].max()),
            "peak_acceleration_ratio": float(ratios[:, 1].max())}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true", help="smaller sizes, for a smoke run")
    parser.add_argument("--json", metavar="FILE", help="also write the numbers to FILE")
    args = parser.parse_args(argv)
    quick = args.quick
    robot = Robot.reference()
    planner = Planner(robot)
    checker, motion = planner.checker, planner.motion
    results = {"load_average_start": os.getloadavg()}

    results["validity"] = v = bench_validity(checker, motion, 4000 if quick else 20000,
                                             3 if quick else 7)
    print(f"validity, {v['configurations']} configurations ({100 * v['valid_fraction']:.0f}% valid):")
    print(f"  batched report  {v['batched_report_us']:.2f} us/config (cpu {v['batched_report_cpu_us']:.2f})")
    print(f"  batched verdict {v['batched_verdict_us']:.2f} us/config (cpu {v['batched_verdict_cpu_us']:.2f})")
    print(f"  per-config loop {v['loop_us']:.1f} us/config (cpu {v['loop_cpu_us']:.1f})"
          f"   ratio loop/batched {v['ratio_loop_over_batched']:.0f}x   [target <= 5 us]")

    nodes = 500 if quick else 2000
    builds = []
    b, roadmap = bench_build(motion, nodes, 1 if quick else 3)
    builds.append(b)
    builds.append(bench_build(motion, nodes, 1 if quick else 3, lazy=True)[0])
    builds.append(bench_build(motion, nodes // 2 if not quick else 200, 1, planner="PRMstar")[0])
    results["roadmap"] = builds
    for b in builds:
        print(f"roadmap {b['planner']}{' lazy' if b['lazy'] else ''}: {b['nodes']} nodes, "
              f"{b['edges']} edges, {b['components']} component(s): build {b['build_s']:.2f} s "
              f"(cpu {b['build_cpu_s']:.2f})" + ("   [target <= 2 s]" if b is builds[0] else ""))

    pairs = hard_pairs(checker, motion, 30 if quick else 150, seed=1)
    results["queries"] = q = bench_queries(roadmap, pairs)
    print(f"queries on the {roadmap.node_count}-node roadmap, {q['pairs']} blocked-line pairs: "
          f"median {q['query_ms']:.1f} ms (p90 {q['query_p90_ms']:.1f}, cpu {q['query_cpu_ms']:.1f}); "
          f"search {q['search_ms']:.1f} ms + simplify {q['simplify_ms']:.1f} ms; "
          f"{q['mean_waypoints']:.1f} waypoints   [target <= 10 ms]")

    ref_nodes = 2000 if quick else 8000
    _, reference = bench_build(motion, ref_nodes, 1) if not quick else (None, roadmap)
    results["success"] = s = bench_success(roadmap, reference, pairs)
    uniform = _uniform_pairs(checker, motion, 300)
    results["success_uniform"] = u = bench_success(roadmap, reference, uniform)
    print(f"success, blocked-line pairs with a path (reference {s['reference_nodes']} nodes): "
          f"{s['solved']}/{s['have_a_path']} = {100 * s['success_rate']:.1f}%   [target >= 99%]")
    print(f"success, uniform pairs with a path: {u['solved']}/{u['have_a_path']} = "
          f"{100 * u['success_rate']:.1f}%")

    results["timing"] = t = bench_timing(robot, roadmap, pairs)
    print(f"timing (Ruckig, 1 kHz): {t['time_path_ms']:.1f} ms per path, mean duration "
          f"{t['mean_duration_s']:.2f} s, peak speed {100 * t['peak_velocity_ratio']:.0f}% and "
          f"acceleration {100 * t['peak_acceleration_ratio']:.0f}% of the limits")
    results["load_average_end"] = os.getloadavg()
    print("load average (1, 5, 15 min) at the start "
          + ", ".join(f"{x:.2f}" for x in results["load_average_start"]) + "; at the end "
          + ", ".join(f"{x:.2f}" for x in results["load_average_end"]))
    if args.json:
        with open(args.json, "w") as f:
            json.dump(results, f, indent=1)
    return 0


def _uniform_pairs(checker, motion, count):
    low, high = eye_bounds(motion)
    x = np.random.default_rng(2).uniform(low, high, (40 * count, 5))
    x = x[checker.valid_eye(x)][:2 * count]
    return list(zip(x[:count], x[count:]))


if __name__ == "__main__":
    raise SystemExit(main())
