"""Simulation speed: real-time factor of the full scene at 1 kHz with sensors on (rendering
excluded), against bare ``mj_step`` on the same model (the target: within 2x), the per-step
work's old Python path (the tests' oracle, ``tests/sim/python_stepper.py``) and the naive
baseline of 24 simulated hinges coupled by equality constraints.

Scene: the tool 0.3 mm off the RCM (the sclera spring loaded), the bent snake pressing the
retina (the contact force on), moving slowly in every joint; sensors sampled every step
(joints, tip pose, RCM error, true forces, the 9 FBG wavelengths with noise). Cases run
interleaved; reported: the median over the repeats of the real-time factor in wall-clock time
and in this process's CPU time (the machine is shared: wall-clock numbers carry the load of the
moment, CPU time much less), the median of the paired ratios (bare mj_step / full scene, full
scene / old Python path, full scene / coupled baseline), the per-step wall time (median, p99,
over 10-step blocks) of the full scene and of bare mj_step, and the load average.

The plant column: the same scene on the realistic plant (``--plant realistic``: latency, hold,
actuator dynamics, friction, encoders, the snake's cables and tip-load yield, the bending shaft,
eye motion; its per-step work in the core, ``sheris.sim.plant_core``) beside the ideal one, its
real-time factor, per-step median and p99, and the paired ratio ideal / realistic (target: the
realistic plant >= 20x real time).

    .venv/bin/python benchmarks/sim.py [--repeats 9] [--duration 1] [--json]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
from pathlib import Path

import mujoco
import numpy as np

from sheris import Robot
from sheris.sim import SimOptions, Simulation, to_mjcf
from sheris.sim.plant_params import from_robot_params
from sheris.sim.scripted import retina_contact_configuration

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from tests.sim.python_stepper import PythonSimulation  # noqa: E402 (the old path, as oracle)

BLOCK = 10  # steps per timed block (per-step percentiles)

#: Eye-coordinate velocities during the run (m/s, rad/s): inserting 0.1 mm/s deeper while
#: rolling, pitching and bending slowly, so the tip keeps pressing the retina.
MOTION_EYE = np.array([0.0001, 0.005, -0.005, 0.01, -0.01])


def loaded_start(robot: Robot) -> np.ndarray:
    """Bent snake 0.5 mm into the retina, the stages 0.3 mm off the RCM."""
    q = retina_contact_configuration(robot, 0.0005, bend=(-0.25, 0.35))
    q[0] += 0.0003
    return q


def motion(robot: Robot, q0) -> np.ndarray:
    """Joint velocities (7,) of MOTION_EYE at q0."""
    q_eye, _ = robot.to_eye(q0)
    return robot.from_eye_jacobian(q_eye) @ MOTION_EYE


def run_scene(robot, options, q0, duration, controller=None, cls=Simulation
              ) -> tuple[tuple, dict]:
    sim = cls(robot, options)
    sim.reset(q0)
    sim.command_velocity(motion(robot, q0))
    start, cpu = time.perf_counter(), time.process_time()
    rec = sim.run(duration, controller)
    wall, cpu = time.perf_counter() - start, time.process_time() - cpu
    coupling = 0.0
    if options.snake_model == "coupled":
        s = sim.state()
        expected = np.tile(np.repeat(s.q[5:7], 2), 6) / 12.0
        coupling = float(np.abs(sim.virtual_joint_angles() - expected).max())
    checks = {
        "samples": len(rec),
        "tip_force_min": float(np.linalg.norm(rec.tip_force_in_base, axis=1).min()),
        "sclera_force_min": float(np.linalg.norm(rec.sclera_force_in_base, axis=1).min()),
        "coupling_error_end": coupling,
    }
    return (duration / wall, duration / max(cpu, 1e-9)), checks


def raw_mujoco(robot, snake_model, q0, duration) -> tuple[float, float]:
    """mj_step alone on the generated MJCF (no tissue forces, no sensors)."""
    m = mujoco.MjModel.from_xml_string(to_mjcf(robot, SimOptions(snake_model=snake_model)))
    d = mujoco.MjData(m)
    d.qpos[:7] = q0
    if snake_model == "coupled":
        d.qpos[7:31] = np.tile(np.repeat(q0[5:7], 2), 6) / 12.0
    d.ctrl[:] = motion(robot, q0)
    steps = round(duration / m.opt.timestep)
    start, cpu = time.perf_counter(), time.process_time()
    for _ in range(steps):
        mujoco.mj_step(m, d)
    wall, cpu = time.perf_counter() - start, time.process_time() - cpu
    return duration / wall, duration / max(cpu, 1e-9)


def step_times(robot, q0, duration, plant=None) -> tuple[list, list]:
    """Per-step wall time (s) over blocks of BLOCK steps: the full scene (recording, sensors
    on; on ``plant``, default ideal) and bare mj_step on the same (kinematic) model,
    interleaved block by block."""
    sim = Simulation(robot, SimOptions(plant=plant))
    sim.reset(q0)
    sim.command_velocity(motion(robot, q0))
    sim.start_recording()
    m = mujoco.MjModel.from_xml_string(to_mjcf(robot, SimOptions()))
    d = mujoco.MjData(m)
    d.qpos[:7] = q0
    d.ctrl[:] = motion(robot, q0)
    full, bare = [], []
    clock = time.perf_counter
    for _ in range(round(duration / m.opt.timestep) // BLOCK):
        t0 = clock()
        sim.step(BLOCK)
        t1 = clock()
        for _ in range(BLOCK):
            mujoco.mj_step(m, d)
        t2 = clock()
        full.append((t1 - t0) / BLOCK)
        bare.append((t2 - t1) / BLOCK)
    sim.stop_recording()
    return full, bare


def _p(values, q) -> float:
    return float(np.percentile(values, q))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeats", type=int, default=9)
    parser.add_argument("--duration", type=float, default=1.0, help="simulated s per run")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    robot = Robot.reference()
    realistic = from_robot_params(robot.params)
    q0 = loaded_start(robot)
    qd = motion(robot, q0)

    def kinematic_controller(state):  # reads what the control area's ControlLoop reads
        return qd if state.tip_pose[3, 3] == 1.0 and state.q.shape == (7,) else -qd

    def force_controller(state):  # reads the FBG shifts too, every step
        return qd if state.fbg_shifts.shape == (9,) else -qd

    cases = {
        "full scene (kinematic snake)": lambda: run_scene(robot, SimOptions(), q0, args.duration),
        "full scene, old Python step (tests' oracle)": lambda: run_scene(
            robot, SimOptions(), q0, args.duration, cls=PythonSimulation),
        "full scene, eye rotation on": lambda: run_scene(
            robot, SimOptions(eye_rotation=True), q0, args.duration),
        "baseline: 24 coupled hinges": lambda: run_scene(
            robot, SimOptions(snake_model="coupled"), q0, args.duration),
        "full scene + controller (t, q, tip pose) at 1 kHz": lambda: run_scene(
            robot, SimOptions(control_rate=1000.0), q0, args.duration, kinematic_controller),
        "full scene + controller reading the FBG at 1 kHz": lambda: run_scene(
            robot, SimOptions(control_rate=1000.0), q0, min(args.duration, 0.2),
            force_controller),
        "full scene, realistic plant": lambda: run_scene(
            robot, SimOptions(plant=realistic), q0, args.duration),
        "full scene + controller at 1 kHz, realistic plant": lambda: run_scene(
            robot, SimOptions(control_rate=1000.0, plant=realistic), q0, args.duration,
            kinematic_controller),
        "raw mj_step, kinematic MJCF": lambda: (
            raw_mujoco(robot, "kinematic", q0, args.duration), {}),
        "raw mj_step, coupled MJCF": lambda: (raw_mujoco(robot, "coupled", q0, args.duration), {}),
    }
    load_start = os.getloadavg()
    for case in cases.values():  # warm-up (imports, first compile)
        case()
    wall = {name: [] for name in cases}
    cpu = {name: [] for name in cases}
    checks = {}
    for _ in range(args.repeats):
        for name, case in cases.items():
            (w, c), info = case()
            wall[name].append(w)
            cpu[name].append(c)
            checks[name] = info
    load_end = os.getloadavg()
    full_steps, bare_steps = step_times(robot, q0, args.duration * 3)
    plant_steps, _ = step_times(robot, q0, args.duration * 3, realistic)
    full, base = "full scene (kinematic snake)", "baseline: 24 coupled hinges"
    raw, old = "raw mj_step, kinematic MJCF", "full scene, old Python step (tests' oracle)"
    med = {name: statistics.median(v) for name, v in wall.items()}
    med_cpu = {name: statistics.median(v) for name, v in cpu.items()}

    def paired(a, b, runs):
        return statistics.median(x / y for x, y in zip(runs[a], runs[b]))
    ratio = paired(full, base, wall)
    ratio_cpu = paired(full, base, cpu)
    slowdown, slowdown_cpu = paired(raw, full, wall), paired(raw, full, cpu)
    speedup, speedup_cpu = paired(full, old, wall), paired(full, old, cpu)
    real = "full scene, realistic plant"
    plant_cost, plant_cost_cpu = paired(full, real, wall), paired(full, real, cpu)
    # the preset turns the eye: against the ideal plant with the eye on, the plant's own cost
    eye = "full scene, eye rotation on"
    plant_own, plant_own_cpu = paired(eye, real, wall), paired(eye, real, cpu)
    per_step = {"full_median_us": _p(full_steps, 50) * 1e6, "full_p99_us": _p(full_steps, 99) * 1e6,
                "bare_median_us": _p(bare_steps, 50) * 1e6, "bare_p99_us": _p(bare_steps, 99) * 1e6,
                "realistic_median_us": _p(plant_steps, 50) * 1e6,
                "realistic_p99_us": _p(plant_steps, 99) * 1e6}
    result = {"real_time_factor_median": med, "real_time_factor_cpu_median": med_cpu,
              "runs_wall": wall, "runs_cpu": cpu, "checks": checks,
              "ratio_full_over_baseline": ratio, "ratio_full_over_baseline_cpu": ratio_cpu,
              "slowdown_full_vs_bare_mj_step": slowdown,
              "slowdown_full_vs_bare_mj_step_cpu": slowdown_cpu,
              "speedup_full_vs_old_python_step": speedup,
              "speedup_full_vs_old_python_step_cpu": speedup_cpu, "per_step": per_step,
              "ratio_ideal_over_realistic_plant": plant_cost,
              "ratio_ideal_over_realistic_plant_cpu": plant_cost_cpu,
              "ratio_ideal_eye_on_over_realistic_plant": plant_own,
              "ratio_ideal_eye_on_over_realistic_plant_cpu": plant_own_cpu,
              "realistic_plant_meets_20x": med[real] >= 20.0,
              "load_average_start": load_start, "load_average_end": load_end,
              "targets": {"slowdown_vs_bare_max": 2.0, "real_time_factor_min": 50.0},
              "meets_targets": slowdown <= 2.0 and med[full] >= 50.0, "repeats": args.repeats,
              "duration_per_run": args.duration}
    if args.json:
        print(json.dumps(result, indent=2))
        return 0
    print(f"Simulation at 1 kHz, sensors on, rendering excluded; {args.repeats} interleaved runs "
          f"of {args.duration:g} s simulated each (shared machine: wall time carries its load)")
    print(f"  load average (1, 5, 15 min): start {load_start[0]:.2f} {load_start[1]:.2f} "
          f"{load_start[2]:.2f}, end {load_end[0]:.2f} {load_end[1]:.2f} {load_end[2]:.2f}")
    width = max(len(n) for n in cases)
    print(f"  {'case':<{width}}  wall: median [min .. max]      CPU: median")
    for name in cases:
        spread = f"[{min(wall[name]):.1f} .. {max(wall[name]):.1f}]"
        print(f"  {name:<{width}}  {med[name]:7.1f}x {spread:<17}  {med_cpu[name]:7.1f}x")
    print(f"  bare mj_step / full scene (same model, median of paired ratios): {slowdown:.2f}x "
          f"wall, {slowdown_cpu:.2f}x CPU (target <= 2x: "
          f"{'met' if slowdown <= 2.0 else 'NOT met'})")
    print(f"  full scene / old Python step: {speedup:.2f}x faster wall, {speedup_cpu:.2f}x CPU")
    print(f"  full scene / coupled baseline (median of paired ratios): {ratio:.2f}x wall, "
          f"{ratio_cpu:.2f}x CPU")
    print(f"  per step, {BLOCK}-step blocks interleaved: full scene median "
          f"{per_step['full_median_us']:.2f} us, p99 {per_step['full_p99_us']:.2f} us; bare "
          f"mj_step median {per_step['bare_median_us']:.2f} us, p99 "
          f"{per_step['bare_p99_us']:.2f} us")
    print(f"  target >= 50x real time (wall, median): {'met' if med[full] >= 50.0 else 'NOT met'}")
    print(f"  plant: realistic {med[real]:.1f}x real time wall ({med_cpu[real]:.1f}x CPU), "
          f"target >= 20x: {'met' if med[real] >= 20.0 else 'NOT met'}; ideal / realistic "
          f"{plant_cost:.2f}x wall, {plant_cost_cpu:.2f}x CPU (median of paired ratios); per "
          f"step median {per_step['realistic_median_us']:.2f} us, p99 "
          f"{per_step['realistic_p99_us']:.2f} us (ideal {per_step['full_median_us']:.2f}, "
          f"{per_step['full_p99_us']:.2f} us)")
    print(f"  plant's own cost (the preset turns the eye): ideal with the eye on / realistic "
          f"{plant_own:.2f}x wall, {plant_own_cpu:.2f}x CPU (median of paired ratios)")
    info = checks[full]
    print(f"  (scene check: {info['samples']} samples/run, tip force >= "
          f"{info['tip_force_min'] * 1e3:.1f} mN, sclera force >= "
          f"{info['sclera_force_min'] * 1e3:.1f} mN throughout; baseline's virtual joints "
          f"{checks[base]['coupling_error_end']:.1e} rad off at the end)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
