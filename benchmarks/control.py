"""Constrained control: controller cycle time, and tracking on the standard trajectories.

1. Controller cycle, from Python, with all constraints (RCM, retina, lens, light pipe, joint
   box): the time of ``Controller.step`` along a realistic sequence of states (a kinematic
   plant following a circle 1 mm off the retina), median and p99. Side by side, interleaved in
   the same process, two baselines on the same states:
   * ``qpsolvers``: the same cycle with the same QP handed to ``qpsolvers.solve_qp`` (ProxQP
     through its generic interface: set up from scratch every call, no warm start);
   * ``pinv``: an unconstrained resolved-rate step (damped pseudo-inverse of the tip and RCM
     Jacobians), the cost of tracking without any constraint.
   And the part of our cycle before the solver: ``build``, the core's one call that assembles
   the QP (constraint rows, objective, joint box) into the workspace.
2. Simulation on the standard trajectories (``sheris.evaluation``): tip RMS error, max RCM
   error, constraint violations, against the goals (<= 20 um, <= 50 um, 0).

The machine is shared by several jobs: the numbers carry the load of the moment.

    .venv/bin/python benchmarks/control.py [--cycles 4000] [--repeats 5] [--no-sim] [--json]
"""

from __future__ import annotations

import argparse
import gc
import json
import time

import numpy as np
import qpsolvers

from sheris import Robot
from sheris.control import Controller, TipTarget

GOALS = {"median_us": 100.0, "p99_us": 300.0, "tip_rms_um": 20.0, "rcm_max_um": 50.0,
         "violations": 0}


def _states(robot, controller, n):
    """Joint states along a circle followed by the controller on a kinematic plant."""
    trocar = robot.eye.instrument_trocar_in_base
    p = robot.eye.to_base(np.array([0.0, 0.0, -0.0105]))
    u = (p - trocar) / np.linalg.norm(p - trocar)
    q = robot.from_eye(np.array([np.linalg.norm(p - trocar) - robot.params.snake.length,
                                 np.arctan2(-u[0], -u[2]), np.arcsin(u[1]), 0.0, 0.0]))
    data = controller.new_data()
    centre = robot.forward(q)[:3, 3] - robot.eye.centre_in_base
    states, targets = [], []
    for k in range(n):
        a = 2 * np.pi * k / 4000.0
        t = TipTarget.make(centre + 1.5e-3 * np.array([np.cos(a) - 1, np.sin(a), 0.0]),
                           np.array([0.2 * np.sin(a), 0.2 * np.cos(a), -1.0]))
        states.append(q.copy())
        targets.append(t)
        q = q + controller.step(data, q, t).qd * 1e-3
    return states, targets


def _qpsolvers_solve(H, g, C, u, lower, upper):
    x = qpsolvers.solve_qp(H, g, G=C, h=u, lb=lower, ub=upper, solver="proxqp",
                           eps_abs=1e-9, eps_rel=0.0)
    return (x, True, 0) if x is not None else (np.zeros(len(g)), False, 0)


def _pinv_step(robot, q, target, gain=40.0, rcm_gain=50.0, damping=1e-6):
    J = robot.jacobian(q)
    e, J_e = robot.rcm_error_vector(q)
    T = robot.forward(q)
    v = target.velocity_in_eye + gain * (target.position_in_eye + robot.eye.centre_in_base
                                         - T[:3, 3])
    w = gain * np.cross(T[:3, 2], target.direction_in_eye)
    A = np.vstack((J[:3], J[3:], J_e))
    b = np.concatenate((v, w, -rcm_gain * e))
    return A.T @ np.linalg.solve(A @ A.T + damping * np.eye(9), b)


def controller_cycle(cycles: int, repeats: int) -> dict:
    robot = Robot.reference()
    controller = Controller(robot)
    states, targets = _states(robot, controller, cycles)
    ours, base_qp = controller.new_data(), controller.new_data()
    base_qp.qp.solve = _qpsolvers_solve
    build = controller.new_data()
    names = ("ours", "qpsolvers", "pinv", "build")
    times = {k: [] for k in names}
    cpu = {k: [] for k in names}
    clock, thread = time.perf_counter, time.thread_time
    gc.disable()
    try:
        for _ in range(repeats):  # interleaved, so the machine's load hits all alike
            for q, t in zip(states, targets):
                for name, call in (("ours", lambda: controller.step(ours, q, t)),
                                   ("qpsolvers", lambda: controller.step(base_qp, q, t)),
                                   ("pinv", lambda: _pinv_step(robot, q, t)),
                                ("build", lambda: controller.build(build, q, t))):
                    c0, t0 = thread(), clock()
                    call()
                    t1, c1 = clock(), thread()
                    times[name].append(t1 - t0)
                    cpu[name].append(c1 - c0)
    finally:
        gc.enable()
    # wall clock, and this thread's CPU time (the same minus the time the scheduler gave the
    # core to other jobs: on a shared machine the wall p99 is mostly preemption)
    out = {k: {"median_us": float(np.median(v)) * 1e6, "p99_us": float(np.percentile(v, 99)) * 1e6,
               "cpu_median_us": float(np.median(cpu[k])) * 1e6,
               "cpu_p99_us": float(np.percentile(cpu[k], 99)) * 1e6}
           for k, v in times.items()}
    out["ratio_qpsolvers_over_ours"] = out["qpsolvers"]["median_us"] / out["ours"]["median_us"]
    out["ratio_ours_over_pinv"] = out["ours"]["median_us"] / out["pinv"]["median_us"]
    return out


def simulation() -> list[dict]:
    from sheris.evaluation import run_trajectory, summarise
    from sheris.trajectories import STANDARD, build

    robot = Robot.reference()
    rows = []
    for name in STANDARD:
        res = run_trajectory(robot, build(robot, name))
        m = summarise(robot, res)
        rows.append({"trajectory": name, "tip_rms_um": m.position_rms * 1e6,
                     "tip_max_um": m.position_max * 1e6, "rcm_max_um": m.rcm_max * 1e6,
                     "violations": m.violations_total,
                     "controller_median_us": m.controller_median * 1e6,
                     "controller_p99_us": m.controller_p99 * 1e6})
    return rows


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cycles", type=int, default=4000)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--no-sim", action="store_true")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    result = {"cycle": controller_cycle(args.cycles, args.repeats), "goals": GOALS}
    if not args.no_sim:
        result["simulation"] = simulation()
    if args.json:
        print(json.dumps(result, indent=2))
        return 0
    c = result["cycle"]
    print("controller cycle (all constraints), from Python:")
    for k in ("ours", "qpsolvers", "pinv", "build"):
        print(f"  {k:10s} wall median {c[k]['median_us']:7.1f} us  p99 {c[k]['p99_us']:7.1f} us"
              f"   | thread CPU median {c[k]['cpu_median_us']:7.1f} us  p99 "
              f"{c[k]['cpu_p99_us']:7.1f} us")
    print(f"  goal: median <= {GOALS['median_us']:.0f} us, p99 <= {GOALS['p99_us']:.0f} us; "
          f"qpsolvers / ours = {c['ratio_qpsolvers_over_ours']:.2f}, "
          f"ours / unconstrained pinv = {c['ratio_ours_over_pinv']:.2f}")
    for row in result.get("simulation", []):
        ok = (row["tip_rms_um"] <= GOALS["tip_rms_um"] and row["rcm_max_um"] <= GOALS["rcm_max_um"]
              and row["violations"] == 0)
        print(f"  {row['trajectory']:27s} tip RMS {row['tip_rms_um']:7.3f} um  max "
              f"{row['tip_max_um']:7.3f} um  RCM max {row['rcm_max_um']:7.3f} um  violations "
              f"{row['violations']}  {'ok' if ok else 'GOAL MISSED'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
