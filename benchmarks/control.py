"""Constrained control: the controller cycle's time and worst case, per QP solver, and tracking
on the standard trajectories.

1. Controller cycle, from Python, with all constraints (RCM, retina, lens, light pipe, joint
   box): the time of ``Controller.step`` on the SAME sequences of states and targets for each
   solver, interleaved cycle by cycle in one process (so the machine's load hits all alike),
   in this thread's CPU time (``time.thread_time_ns``) and in wall time: median, p99, p99.9,
   max. Solvers:
   * ``daqp``: DAQP, warm started from the previous active set (the default), reading the
     core's QP buffers in place, called from the core (daqp's own C functions, no Python glue),
     the whole cycle one core call (``_core.control_cycle``);
   * ``daqp_stepwise``: the same cycle called part by part from Python
     (``Controller.step_python``: the core's build, DAQP's solve, the command check; the path
     before the core cycle, the baseline of that change, the same outputs bit for bit);
   * ``daqp_python``: the same through daqp's Python interface (the path before the direct
     calls: the baseline of this change, the same iterations and commands bit for bit);
   * ``daqp_copying``: the same with the former glue, the QP copied from the core's read-only
     views into DAQP's own buffers every cycle (the baseline of the glue);
   * ``proxqp``: ProxQP dense, warm started, outer and inner iterations capped;
   * ``proxqp_today``: ProxQP as before this change (inner iterations not capped);
   * ``quadprog``: Goldfarb-Idnani, cold every cycle;
   * ``qpsolvers``: the baseline, the same QP handed to ``qpsolvers.solve_qp`` (ProxQP
     through its generic interface: set up from scratch every call, no warm start).
   Cases:
   * ``standard``: the cycles of the five standard trajectories (states of the controller
     following each on a kinematic plant, every ``--stride``-th cycle, in order);
   * ``shuffled``: the same states visited out of order (every cycle a jump);
   * ``random_jumps``: random states (shaft through the trocar, bent snakes, some beyond the
     joint limits) with random targets (``sheris.control.cases.jumping_cycles``, as the
     tests);
   * ``infeasible``: targets far outside the eye, through the lens and into the light pipe,
     from a plant pressed against the boundary (slacks and rows active);
   * ``switching``: a target swept back and forth across the lens's and the light pipe's
     clearance and RCM errors injected, so rows enter and leave the active set.
   And a profile of the default cycle from Python: the one core call, the Python around it,
   and the core call's parts called alone (the QP build, the solve, the command check, a
   thread-clock read).
2. Simulation on the standard trajectories (``sheris.evaluation``): tip RMS error, max RCM
   error, constraint violations, against the goals (<= 20 um, <= 50 um, 0).

The machine is shared by several jobs: the load average is printed with the numbers, and a
reference of the machine's speed at the moment from work sheris' code does not touch, before
and after the timing: bare ``mj_step`` on the generated model (``benchmarks/sim.py``'s) and one
read of the thread clock (a system call). A shared VM's speed drifts (by 2x over hours here):
compare runs by it.

    .venv/bin/python benchmarks/control.py [--stride 4] [--random 2000] [--no-sim] [--json]
    valgrind --tool=callgrind .venv/bin/python benchmarks/control.py --callgrind moving 500
"""

from __future__ import annotations

import argparse
import gc
import json
import os
import time

import numpy as np
import qpsolvers

from sheris import Robot
from sheris.control import Controller, ControllerConfig, TipTarget
from sheris.control.cases import aimed, jumping_cycles
from sheris.control.qp import DaqpQP

GOALS = {"median_us": 30.0, "p99_us": 80.0, "cpu_max_us": 1000.0, "cpu_p999_us": 250.0,
         "tip_rms_um": 20.0, "rcm_max_um": 50.0, "violations": 0}
SOLVERS = ("daqp", "daqp_stepwise", "daqp_python", "daqp_copying", "proxqp", "proxqp_today",
           "quadprog", "qpsolvers")
CASES = ("standard", "shuffled", "random_jumps", "infeasible", "switching")


# ---- the states ------------------------------------------------------------------------------
def _follow(controller, q0, targets):
    """(q, target) of each cycle of the controller following targets on a kinematic plant."""
    data = controller.new_data()
    q, out = np.array(q0, dtype=float), []
    for t in targets:
        out.append((q.copy(), t))
        q = q + controller.step(data, q, t).qd * controller.config.timestep
    return out


def standard_states(robot, controller, stride):
    from sheris.trajectories import STANDARD, build

    cycles = []
    for name in STANDARD:
        traj = build(robot, name)
        n = int(round(traj.duration / controller.config.timestep))
        targets = [traj.target(k * controller.config.timestep) for k in range(n)]
        cycles += _follow(controller, traj.q_start, targets)[::stride]
    return cycles


def infeasible_states(robot, controller, n):
    eye = robot.eye
    q0 = aimed(robot, np.array([0.0015, 0.001, -0.007]))
    goals = [TipTarget.make(np.array([0.0, 0.0, -2.0 * eye.radius]), np.array([0.0, 0.0, -1.0])),
             TipTarget.make(eye.lens_centre_in_base - eye.centre_in_base),
             TipTarget.make(eye.light_pipe_tip_in_base - eye.centre_in_base),
             TipTarget.make(np.array([0.03, -0.03, 0.02]), np.array([1.0, 1.0, 0.0]))]
    per = n // len(goals)
    return sum((_follow(controller, q0, [g] * per) for g in goals), [])


def switching_states(robot, controller, n, seed=5):
    """A target swept across the lens's and the light pipe's boundaries, with RCM errors."""
    eye = robot.eye
    rng = np.random.default_rng(seed)
    q0 = aimed(robot, np.array([0.0015, 0.001, -0.007]))
    centre = robot.forward(q0)[:3, 3] - eye.centre_in_base
    out = []
    for goal in (eye.lens_centre_in_base - eye.centre_in_base,
                 eye.light_pipe_tip_in_base - eye.centre_in_base):
        targets = [TipTarget.make(centre + (0.5 - 0.5 * np.cos(2 * np.pi * k / 1500.0))
                                  * (goal - centre)) for k in range(n // 2)]
        cycles = _follow(controller, q0, targets)
        for k in range(0, len(cycles), 97):  # RCM errors: the shaft pushed off the trocar
            cycles[k] = (cycles[k][0] + np.r_[rng.normal(0, 3e-5, 3), np.zeros(4)], cycles[k][1])
        out += cycles
    return out


# ---- the solvers -----------------------------------------------------------------------------
def _qpsolvers_solve(H, g, C, u, lower, upper):
    x = qpsolvers.solve_qp(H, g, G=C, h=u, lb=lower, ub=upper, solver="proxqp",
                           eps_abs=1e-9, eps_rel=0.0)
    return (x, True, 0) if x is not None else (np.zeros(len(g)), False, 0)


def controllers(robot):
    """name -> (controller, data) for each solver."""
    out = {}
    for name in SOLVERS:
        solver = {"proxqp_today": "proxqp", "qpsolvers": "proxqp", "daqp_copying": "daqp",
                  "daqp_python": "daqp", "daqp_stepwise": "daqp"}.get(name, name)
        c = Controller(robot, ControllerConfig(solver=solver))
        data = c.new_data()
        if name == "daqp_python":  # bound, but through daqp's Python interface
            data.qp._direct = None
        if name == "daqp_copying":  # not bound to the workspace: copies every cycle
            cfg = c.config
            data.qp = DaqpQP(data.qp.n, data.qp.m, cfg.solver_tolerance,
                             cfg.solver_max_iterations, cold_lower=range(7, data.qp.n))
        if name == "proxqp_today":
            data.qp._solver.settings.max_iter_in = 1500  # proxsuite's default: not capped by us
        if name == "qpsolvers":
            data.qp.solve = _qpsolvers_solve
        if name == "daqp_stepwise":
            c.step = c.step_python
        out[name] = (c, data)
    return out


def _stats(ns) -> dict:
    a = np.asarray(ns, dtype=float) * 1e-3  # us
    return {"median": float(np.median(a)), "p99": float(np.percentile(a, 99)),
            "p999": float(np.percentile(a, 99.9)), "max": float(np.max(a))}


def time_case(robot, cycles, names=SOLVERS, repeats=1) -> dict:
    """The number of cycles and, per solver: wall and thread-CPU statistics (us), statuses,
    iterations, and the largest difference of its commands from DAQP's where both solved (m/s,
    rad/s); and DAQP's thread-CPU times (ns) of every cycle."""
    ctl = controllers(robot)
    wall = {k: [] for k in names}
    cpu = {k: [] for k in names}
    status = {k: {} for k in names}
    iters = {k: [] for k in names}
    diff = {k: 0.0 for k in names}
    clock, thread = time.perf_counter_ns, time.thread_time_ns
    # Interleaved cycle by cycle, in a random order each cycle (a solver pays for the caches
    # the one before it evicted, and gains when the one before ran the same code: a fixed or
    # rotated order favours some); qpsolvers, which sets everything up anew each call and
    # evicts the most, in a pass of its own afterwards.
    interleaved = [n for n in names if n != "qpsolvers"]
    passes = [interleaved] + ([["qpsolvers"]] if "qpsolvers" in names else [])
    refs = {}
    order = np.random.default_rng(0)
    gc.disable()
    try:
        for group, _ in ((g, r) for g in passes for r in range(repeats)):
            for k, (q, t) in enumerate(cycles):
                ref = refs.get(k)
                last = {}
                for i in order.permutation(len(group)):
                    name = group[i]
                    c, data = ctl[name]
                    c0, w0 = thread(), clock()
                    out = c.step(data, q, t)
                    w1, c1 = clock(), thread()
                    wall[name].append(w1 - w0)
                    cpu[name].append(c1 - c0)
                    status[name][out.status] = status[name].get(out.status, 0) + 1
                    if out.status in ("ok", "relaxed"):
                        last[name] = out.qd
                    else:
                        last.pop(name, None)
                    iters[name].append(out.iterations)
                    if out.status in ("ok", "relaxed") and name == "daqp":
                        refs[k] = ref = out.qd
                for name in group:  # the commands against DAQP's, once all have run
                    if ref is not None and name != "daqp" and name in last:
                        diff[name] = max(diff[name], float(np.max(np.abs(last[name] - ref))))
    finally:
        gc.enable()
    solvers = {k: {"wall_us": _stats(wall[k]), "cpu_us": _stats(cpu[k]), "statuses": status[k],
                   "iterations_max": int(np.max(iters[k])), "qd_diff_max": diff[k]}
               for k in names}
    return {"cycles": len(cycles), "solvers": solvers, "daqp_cpu_ns": np.array(cpu["daqp"])}


def profile(robot, cycles) -> dict:
    """The default cycle's parts from Python, thread CPU time (us, medians): ``step`` (the whole
    cycle), ``core_cycle`` (the one core call alone, its clock reads included), and the core
    call's parts called one by one: ``build`` (the QP), ``solve`` (DAQP on it), ``command``
    (the check), ``clock`` (one read of the thread clock, a system call); ``python`` is step
    minus core_cycle (the output, the checks around the call)."""
    from sheris import _core

    c = Controller(robot)
    full, core, parts_data = c.new_data(), c.new_data(), c.new_data()
    direct, solver = core.qp.core_solver, parts_data.qp.core_solver
    budget, qd, slack = c._budget_ns, np.empty(7), np.empty(4)
    thread = time.thread_time_ns
    parts = {"step": [], "core_cycle": [], "build": [], "solve": [], "command": [], "clock": []}
    gc.disable()
    try:
        for q, t in cycles:
            t0 = thread()
            c.step(full, q, t)
            t1 = thread()
            r = _core.control_cycle(c._model, core.workspace, direct, q, t.position_in_eye,
                                    t.direction_in_eye, t.velocity_in_eye,
                                    t.angular_velocity_in_eye, core.qp.warm, budget, True, qd,
                                    slack)
            core.qp.warm = r[3]
            t2 = thread()
            _core.control_qp(c._model, parts_data.workspace, q, t.position_in_eye,
                             t.direction_in_eye, t.velocity_in_eye, t.angular_velocity_in_eye)
            t3 = thread()
            flag, _ = _core.daqp_direct_solve(solver, parts_data.qp.warm)
            t4 = thread()
            parts_data.qp.warm = flag == 1
            _core.control_command_into(c._model, q, solver.x, qd, slack)
            t5 = thread()
            thread()
            t6 = thread()
            for k, v in zip(parts, (t1 - t0, t2 - t1, t3 - t2, t4 - t3, t5 - t4, t6 - t5)):
                parts[k].append(v)
    finally:
        gc.enable()
    out = {k: float(np.median(v)) * 1e-3 for k, v in parts.items()}
    out["python"] = out["step"] - out["core_cycle"]
    return out


def machine_reference(robot, duration: float = 0.5) -> dict:
    """The machine's speed now: bare ``mj_step``'s real-time factor on the generated model
    (``sim.raw_mujoco``, median of 3 runs of ``duration`` simulated s) and one thread-clock
    read (us, median of 2000; the controller's cycle makes one)."""
    import importlib.util
    from pathlib import Path

    spec = importlib.util.spec_from_file_location("bench_sim", Path(__file__).with_name("sim.py"))
    sim = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(sim)
    q0 = sim.loaded_start(robot)
    rates = [sim.raw_mujoco(robot, "kinematic", q0, duration)[0] for _ in range(3)]
    clock, thread, reads = time.perf_counter_ns, time.thread_time_ns, []
    for _ in range(2000):
        t0 = clock()
        thread()
        reads.append(clock() - t0)
    return {"mj_step_x": float(np.median(rates)), "clock_read_us": float(np.median(reads)) * 1e-3}


def controller_cycle(stride: int, n_random: int) -> dict:
    robot = Robot.reference()
    controller = Controller(robot)
    reference_before = machine_reference(robot)
    standard = standard_states(robot, controller, stride)
    rng = np.random.default_rng(3)
    shuffled = [standard[i] for i in rng.permutation(len(standard))[:n_random]]
    cases = {"standard": standard, "shuffled": shuffled,
             "random_jumps": jumping_cycles(robot, n_random, seed=11),
             "infeasible": infeasible_states(robot, controller, n_random),
             "switching": switching_states(robot, controller, n_random)}
    load_before = os.getloadavg()
    out = {"cases": {k: time_case(robot, v) for k, v in cases.items()},
           "profile_us": profile(robot, standard[: 4000])}
    out["load_average"] = {"before": load_before, "after": os.getloadavg()}
    out["machine_reference"] = {"before": reference_before, "after": machine_reference(robot)}
    every = {k: [] for k in SOLVERS}
    for case in out["cases"].values():
        for k in SOLVERS:
            every[k].append(case["solvers"][k]["cpu_us"]["max"])
    out["cpu_max_us_over_cases"] = {k: max(v) for k, v in every.items()}
    s = out["cases"]["standard"]["solvers"]
    out["ratio_qpsolvers_over_daqp"] = s["qpsolvers"]["wall_us"]["median"] / s["daqp"]["wall_us"]["median"]
    out["ratio_proxqp_over_daqp"] = s["proxqp"]["wall_us"]["median"] / s["daqp"]["wall_us"]["median"]
    out["ratio_copying_over_daqp"] = (s["daqp_copying"]["wall_us"]["median"]
                                      / s["daqp"]["wall_us"]["median"])
    out["ratio_python_over_daqp"] = (s["daqp_python"]["wall_us"]["median"]
                                     / s["daqp"]["wall_us"]["median"])
    out["ratio_python_over_daqp_cpu"] = (s["daqp_python"]["cpu_us"]["median"]
                                         / s["daqp"]["cpu_us"]["median"])
    out["ratio_stepwise_over_daqp"] = (s["daqp_stepwise"]["wall_us"]["median"]
                                       / s["daqp"]["wall_us"]["median"])
    out["ratio_stepwise_over_daqp_cpu"] = (s["daqp_stepwise"]["cpu_us"]["median"]
                                           / s["daqp"]["cpu_us"]["median"])
    # issue 9's bound, over every case: thread CPU p99.9 and max of the default solver
    cpu = np.concatenate([case["daqp_cpu_ns"] for case in out["cases"].values()]) * 1e-3
    out["daqp_cpu_over_cases_us"] = {"p999": float(np.percentile(cpu, 99.9)),
                                     "max": float(np.max(cpu)), "cycles": int(cpu.size)}
    for case in out["cases"].values():
        del case["daqp_cpu_ns"]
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


def callgrind_cycles(case: str, cycles: int, n: int = 500) -> None:
    """Steps a fresh default controller through the first ``cycles`` of ``n`` cycles of a case
    (``moving``: a plant following a moving target; ``jumping``: random jumping states), without
    timing: run it under ``valgrind --tool=callgrind`` with 0 and with n cycles; the difference
    of the instruction counts over n is the cycle's (repeatable on a loaded machine)."""
    robot = Robot.reference()
    controller = Controller(robot)
    if case == "jumping":
        states = jumping_cycles(robot, n, seed=11)
    else:
        q0 = aimed(robot, np.array([0.0015, 0.001, -0.007]))
        p0 = robot.forward(q0)[:3, 3] - robot.eye.centre_in_base
        v = np.array([2e-3, -1e-3, 0.5e-3])
        states = _follow(controller, q0, [TipTarget.make(p0 + v * 1e-3 * k, [0.0, 0.0, -1.0], v)
                                          for k in range(n)])
    data = controller.new_data()
    for q, t in states[:cycles]:
        controller.step(data, q, t)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--stride", type=int, default=4,
                    help="benchmark every STRIDE-th cycle of the standard trajectories")
    ap.add_argument("--random", type=int, default=2000,
                    help="cycles of each adversarial case")
    ap.add_argument("--no-sim", action="store_true")
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--callgrind", nargs=2, metavar=("CASE", "CYCLES"),
                    help="only step CYCLES (0-500) cycles of CASE (moving or jumping), untimed, "
                         "for valgrind --tool=callgrind (see callgrind_cycles)")
    args = ap.parse_args()
    if args.callgrind:
        callgrind_cycles(args.callgrind[0], int(args.callgrind[1]))
        return 0
    result = {"cycle": controller_cycle(args.stride, args.random), "goals": GOALS}
    if not args.no_sim:
        result["simulation"] = simulation()
    if args.json:
        print(json.dumps(result, indent=2))
        return 0
    c = result["cycle"]
    la = c["load_average"]
    print(f"controller cycle (all constraints), from Python; load average "
          f"{la['before'][0]:.2f} before, {la['after'][0]:.2f} after (1 min)")
    ref = c["machine_reference"]
    print(f"  machine reference (code sheris does not touch): bare mj_step "
          f"{ref['before']['mj_step_x']:.0f}x real time before, {ref['after']['mj_step_x']:.0f}x "
          f"after; a thread-clock read {ref['before']['clock_read_us']:.2f} us before, "
          f"{ref['after']['clock_read_us']:.2f} us after")
    for case, r in c["cases"].items():
        print(f"  {case} ({r['cycles']} cycles)           thread CPU us: median   p99  p99.9"
              f"    max | wall us: median   p99  p99.9    max | iter max  statuses")
        for k in SOLVERS:
            s = r["solvers"][k]
            cu, wu = s["cpu_us"], s["wall_us"]
            st = ", ".join(f"{a} {b}" for a, b in sorted(s["statuses"].items()))
            print(f"    {k:13s}                    {cu['median']:6.1f} {cu['p99']:6.1f} "
                  f"{cu['p999']:6.1f} {cu['max']:6.0f} |       {wu['median']:6.1f} "
                  f"{wu['p99']:6.1f} {wu['p999']:6.1f} {wu['max']:6.0f} | {s['iterations_max']:8d}"
                  f"  {st}; max |qd - daqp| {s['qd_diff_max']:.2g}")
    p = c["profile_us"]
    print(f"  profile of the default cycle (thread CPU medians): step {p['step']:.1f} us = "
          f"core cycle {p['core_cycle']:.1f} + Python {p['python']:.1f}; the core cycle's parts "
          f"called alone: build {p['build']:.1f}, solve {p['solve']:.1f}, command "
          f"{p['command']:.1f}, a thread-clock read {p['clock']:.1f}")
    print("  worst thread-CPU cycle over all cases: " + ", ".join(
        f"{k} {v:.0f} us" for k, v in c["cpu_max_us_over_cases"].items()))
    std = c["cases"]["standard"]["solvers"]["daqp"]
    print(f"  goals: median <= {GOALS['median_us']:.0f} us (daqp, standard, wall: "
          f"{std['wall_us']['median']:.1f}), p99 <= {GOALS['p99_us']:.0f} us "
          f"({std['wall_us']['p99']:.1f}); every cycle <= {GOALS['cpu_max_us']:.0f} us thread CPU"
          f" ({c['cpu_max_us_over_cases']['daqp']:.0f}), p99.9 <= {GOALS['cpu_p999_us']:.0f} us "
          f"({c['daqp_cpu_over_cases_us']['p999']:.0f}, {c['daqp_cpu_over_cases_us']['cycles']} "
          f"cycles of all cases)")
    print(f"  ratios of medians (standard): daqp_stepwise / daqp = "
          f"{c['ratio_stepwise_over_daqp']:.2f} wall, {c['ratio_stepwise_over_daqp_cpu']:.2f} "
          f"thread CPU (the cycle in one core call against the stepwise Python path)")
    print(f"  ratios of medians (standard): daqp_python / daqp = "
          f"{c['ratio_python_over_daqp']:.2f} wall, {c['ratio_python_over_daqp_cpu']:.2f} thread "
          f"CPU (the direct calls against daqp's Python interface)")
    print(f"  ratios of medians (standard, wall): daqp_copying / daqp = "
          f"{c['ratio_copying_over_daqp']:.2f}, qpsolvers / daqp = "
          f"{c['ratio_qpsolvers_over_daqp']:.1f}, proxqp / daqp = {c['ratio_proxqp_over_daqp']:.2f}")
    for row in result.get("simulation", []):
        ok = (row["tip_rms_um"] <= GOALS["tip_rms_um"] and row["rcm_max_um"] <= GOALS["rcm_max_um"]
              and row["violations"] == 0)
        print(f"  {row['trajectory']:27s} tip RMS {row['tip_rms_um']:7.3f} um  max "
              f"{row['tip_max_um']:7.3f} um  RCM max {row['rcm_max_um']:7.3f} um  violations "
              f"{row['violations']}  {'ok' if ok else 'GOAL MISSED'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
