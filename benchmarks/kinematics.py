"""Kinematics speed: forward kinematics, Jacobian and inverse kinematics, against two baselines.

Targets: random reachable tip poses (eye coordinates uniform within the joint limits with
0 <= dist <= 25 mm, kept when the robot joints are within limits and the tip is at least the
retina margin inside the eye), solved from the default start (not the true configuration).

Measured (medians of the repeats; the machine is shared, so numbers carry its load):

* forward kinematics and the tip Jacobian: one Python call, and per configuration batched;
* 5-DoF IK: one Python call per target (``Robot.solve_ik``) and per target batched
  (``Robot.solve_ik_batch``, C++ loop, GIL released); position-only IK likewise;
* the batched solutions on all targets: converged count, statuses, iterations (median, p90,
  p99, max), and the worst residuals and RCM error recomputed from q by forward kinematics
  (docs/kinematics.md quotes these);
* baseline (a): damped least squares over the 7 joints with Pinocchio on the generated URDF
  (tip position, tip direction and RCM as tasks; ``baselines/pinocchio_ik.py``);
* baseline (b): the same eye-coordinate Newton method as sheris in plain numpy
  (``baselines/numpy_ik.py``).

Both baselines get the same targets and tolerances (1e-7 m, 1e-6 rad; Pinocchio's RCM to 1e-9 m)
and the same analytic start as sheris (computed outside their timing: sheris' times include it).

    .venv/bin/python benchmarks/kinematics.py [--targets 5000] [--baseline-targets 150]
                                              [--repeats 7] [--json]
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))  # for baselines/ when run as a script

from baselines.numpy_ik import NumpyEyeIK  # noqa: E402
from baselines.pinocchio_ik import PinocchioDLS  # noqa: E402

from sheris import Robot  # noqa: E402
from sheris.kinematics.workspace import random_reachable  # noqa: E402

TOL_P, TOL_D = 1e-7, 1e-6
#: Performance targets of issue 2 (µs, and bytes for the model).
TARGETS = {"ik_batched_us": 5.0, "ik_single_us": 15.0, "ik_vs_pinocchio": 50.0,
           "fk_batched_us": 1.0, "model_bytes": 1 << 20}


def reachable_targets(robot: Robot, n: int, rng: np.random.Generator):
    """n random reachable targets: (q (n,7), positions in E (n,3), directions (n,3))."""
    sample = random_reachable(robot, n, rng)
    return sample.q, sample.positions_in_eye, sample.directions


def solution_stats(robot: Robot, res, P, D=None) -> dict:
    """Success and accuracy of a batch result, the errors recomputed from its q by forward
    kinematics: converged count, statuses, iterations (median, p90, p99, max), the worst
    position (m) and direction (rad) errors of the converged rows, the worst RCM error (m)."""
    tips = robot.forward_batch(res.q)
    ok = np.asarray(res.converged)
    dp = np.linalg.norm(robot.eye.to_eye(tips[:, :3, 3]) - P, axis=1)
    _, rcm = robot.to_eye_batch(res.q)
    out = {"converged": int(ok.sum()), "targets": len(ok),
           "statuses": dict(zip(res.STATUS_NAMES, np.bincount(res.status, minlength=4).tolist())),
           "iterations": {k: float(v) for k, v in zip(
               ("median", "p90", "p99", "max"),
               np.percentile(res.iterations, [50, 90, 99, 100]))},
           "worst_position_error": float(dp[ok].max(initial=0.0)),
           "worst_rcm_error": float(rcm.max(initial=0.0))}
    if D is not None:  # angle by atan2 of sine and cosine: accurate near 0
        dd = np.arctan2(np.linalg.norm(np.cross(tips[:, :3, 2], D), axis=1),
                        np.sum(tips[:, :3, 2] * D, axis=1))
        out["worst_direction_error"] = float(dd[ok].max(initial=0.0))
    return out


def per_call_us(fn, args_list, repeats: int) -> float:
    """Median over repeats of the median per-call time (µs) of fn(*args) over args_list."""
    medians = []
    for _ in range(repeats):
        times = []
        for args in args_list:
            t = time.perf_counter_ns()
            fn(*args)
            times.append(time.perf_counter_ns() - t)
        medians.append(statistics.median(times) / 1e3)
    return statistics.median(medians)


def batched_us(fn, n: int, repeats: int) -> float:
    """Median over repeats of the time of fn() divided by n (µs per item)."""
    times = []
    for _ in range(repeats):
        t = time.perf_counter_ns()
        fn()
        times.append((time.perf_counter_ns() - t) / n / 1e3)
    return statistics.median(times)


def baseline(solve, items) -> tuple[float, float, float]:
    """(median µs per target, success rate, median iterations) of a baseline over items."""
    times, ok, its = [], 0, []
    for args in items:
        t = time.perf_counter_ns()
        _, converged, iterations = solve(*args)
        times.append((time.perf_counter_ns() - t) / 1e3)
        ok += bool(converged)
        its.append(iterations)
    return statistics.median(times), ok / len(items), float(np.median(its))


def run(n_targets: int, n_baseline: int, repeats: int) -> dict:
    robot = Robot.reference()
    rng = np.random.default_rng(2024)
    q, P, D = reachable_targets(robot, n_targets, rng)
    single = [(P[i], D[i]) for i in range(min(n_targets, 1000))]
    out: dict = {"targets": n_targets, "baseline_targets": n_baseline, "repeats": repeats}

    # forward kinematics and Jacobian
    qs = [(q[i],) for i in range(min(n_targets, 1000))]
    out["fk_single_us"] = per_call_us(robot.forward, qs, repeats)
    out["fk_batched_us"] = batched_us(lambda: robot.forward_batch(q), n_targets, repeats)
    out["jacobian_single_us"] = per_call_us(robot.jacobian, qs, repeats)
    out["jacobian_batched_us"] = batched_us(lambda: robot.jacobian_batch(q), n_targets, repeats)

    # sheris IK
    res = robot.solve_ik_batch(P, D)
    out["ik_success"] = res.success_rate()
    out["ik_iterations_median"] = float(np.median(res.iterations))
    out["ik_iterations_p99"] = float(np.percentile(res.iterations, 99))
    out["ik_solutions"] = solution_stats(robot, res, P, D)
    out["ik_single_us"] = per_call_us(robot.solve_ik, single, repeats)
    out["ik_batched_us"] = batched_us(lambda: robot.solve_ik_batch(P, D), n_targets, repeats)
    pos = robot.solve_ik_position_batch(P)
    out["ik_position_success"] = pos.success_rate()
    out["ik_position_solutions"] = solution_stats(robot, pos, P)
    out["ik_position_single_us"] = per_call_us(robot.solve_ik_position, [(p,) for p, _ in single],
                                               repeats)
    out["ik_position_batched_us"] = batched_us(lambda: robot.solve_ik_position_batch(P),
                                               n_targets, repeats)

    # baselines on the first n_baseline targets, from sheris' analytic start
    n_b = min(n_baseline, n_targets)
    starts = [robot.from_eye(robot.ik_initial_guess(P[i], D[i])) for i in range(n_b)]
    pin_ik = PinocchioDLS(robot)
    out["pinocchio_us"], out["pinocchio_success"], out["pinocchio_iterations_median"] = baseline(
        lambda p, d, q0: pin_ik.solve(p, d, q0, TOL_P, TOL_D),
        [(P[i], D[i], starts[i]) for i in range(n_b)])
    np_ik = NumpyEyeIK(robot)
    out["numpy_us"], out["numpy_success"], out["numpy_iterations_median"] = baseline(
        lambda p, d: np_ik.solve(p, d, TOL_P, TOL_D), [(P[i], D[i]) for i in range(n_b)])
    # sheris on the same subset, for paired ratios
    sub = single[:n_b]
    out["ik_single_subset_us"] = per_call_us(robot.solve_ik, sub, repeats)
    out["ik_batched_subset_us"] = batched_us(lambda: robot.solve_ik_batch(P[:n_b], D[:n_b]), n_b,
                                             repeats)
    out["ratio_pinocchio_vs_single"] = out["pinocchio_us"] / out["ik_single_subset_us"]
    out["ratio_pinocchio_vs_batched"] = out["pinocchio_us"] / out["ik_batched_subset_us"]
    out["ratio_numpy_vs_single"] = out["numpy_us"] / out["ik_single_subset_us"]
    out["ratio_numpy_vs_batched"] = out["numpy_us"] / out["ik_batched_subset_us"]
    out["model_bytes"] = robot.model.nbytes
    out["checks"] = {
        "ik_batched_us": out["ik_batched_us"] <= TARGETS["ik_batched_us"],
        "ik_single_us": out["ik_single_us"] <= TARGETS["ik_single_us"],
        "ik_vs_pinocchio": out["ratio_pinocchio_vs_single"] >= TARGETS["ik_vs_pinocchio"],
        "fk_batched_us": out["fk_batched_us"] <= TARGETS["fk_batched_us"],
        "model_bytes": out["model_bytes"] < TARGETS["model_bytes"],
        "ik_success": out["ik_success"] >= 0.999,
    }
    return out


def report(out: dict) -> None:
    try:
        from rich.console import Console
        from rich.table import Table
    except ImportError:  # plain text
        for k, v in out.items():
            print(f"{k}: {v}")
        return
    t = Table(title=f"sheris kinematics ({out['targets']} targets; baselines on "
                    f"{out['baseline_targets']}; medians of {out['repeats']} repeats)")
    t.add_column("quantity")
    t.add_column("sheris", justify="right")
    t.add_column("Pinocchio DLS", justify="right")
    t.add_column("numpy eye-Newton", justify="right")
    t.add_column("target", justify="right")
    ok = lambda k: "[green]ok[/]" if out["checks"][k] else "[red]MISSED[/]"  # noqa: E731
    t.add_row("FK, single call (µs)", f"{out['fk_single_us']:.2f}", "", "", "")
    t.add_row("FK, batched per config (µs)", f"{out['fk_batched_us']:.3f}", "", "",
              f"≤ {TARGETS['fk_batched_us']} {ok('fk_batched_us')}")
    t.add_row("Jacobian, single call (µs)", f"{out['jacobian_single_us']:.2f}", "", "", "")
    t.add_row("Jacobian, batched per config (µs)", f"{out['jacobian_batched_us']:.3f}", "", "", "")
    t.add_row("IK 5-DoF, single call (µs)", f"{out['ik_single_us']:.2f}",
              f"{out['pinocchio_us']:.0f}", f"{out['numpy_us']:.0f}",
              f"≤ {TARGETS['ik_single_us']} {ok('ik_single_us')}")
    t.add_row("IK 5-DoF, batched per target (µs)", f"{out['ik_batched_us']:.2f}", "", "",
              f"≤ {TARGETS['ik_batched_us']} {ok('ik_batched_us')}")
    t.add_row("IK success rate", f"{out['ik_success']:.4%}", f"{out['pinocchio_success']:.2%}",
              f"{out['numpy_success']:.2%}", f"≥ 99.9% {ok('ik_success')}")
    t.add_row("IK iterations (median)", f"{out['ik_iterations_median']:.0f}",
              f"{out['pinocchio_iterations_median']:.0f}", f"{out['numpy_iterations_median']:.0f}", "")
    t.add_row("baseline / sheris single call", "", f"{out['ratio_pinocchio_vs_single']:.0f}×",
              f"{out['ratio_numpy_vs_single']:.0f}×",
              f"≥ {TARGETS['ik_vs_pinocchio']:.0f}× {ok('ik_vs_pinocchio')}")
    t.add_row("baseline / sheris batched", "", f"{out['ratio_pinocchio_vs_batched']:.0f}×",
              f"{out['ratio_numpy_vs_batched']:.0f}×", "")
    t.add_row("IK position-only, single call (µs)", f"{out['ik_position_single_us']:.2f}", "", "", "")
    t.add_row("IK position-only, batched (µs)", f"{out['ik_position_batched_us']:.2f}", "", "", "")
    t.add_row("IK position-only success rate", f"{out['ik_position_success']:.4%}", "", "", "")
    t.add_row("model memory (bytes)", f"{out['model_bytes']}", "", "",
              f"< 1 MB {ok('model_bytes')}")
    console = Console(width=120)
    console.print(t)
    for label, key, angle in (("IK 5-DoF", "ik_solutions", True),
                              ("IK position-only", "ik_position_solutions", False)):
        st = out[key]
        it = st["iterations"]
        others = ", ".join(f"{v} {k}" for k, v in st["statuses"].items() if v and k != "converged")
        console.print(
            f"{label}: {st['converged']}/{st['targets']} converged"
            + (f" ({others})" if others else "")
            + f"; iterations median {it['median']:.0f}, p90 {it['p90']:.0f}, "
            f"p99 {it['p99']:.0f}, max {it['max']:.0f}")
        console.print(
            f"  from q by FK, converged rows: worst |dp| {st['worst_position_error']:.2e} m"
            + (f", angle {st['worst_direction_error']:.2e} rad" if angle else "")
            + f"; all rows: worst RCM error {st['worst_rcm_error']:.1e} m")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--targets", type=int, default=5000)
    ap.add_argument("--baseline-targets", type=int, default=150)
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--json", action="store_true", help="print the numbers as JSON")
    args = ap.parse_args(argv)
    for name in ("targets", "baseline_targets", "repeats"):
        if getattr(args, name) < 1:
            ap.error(f"--{name.replace('_', '-')}: must be >= 1 (got {getattr(args, name)})")
    out = run(args.targets, args.baseline_targets, args.repeats)
    if args.json:
        print(json.dumps(out, indent=2))
    else:
        report(out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
