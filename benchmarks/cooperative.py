"""Cooperative mode: its control cycle against the teleoperation controller's, side by side.

Both run on kinematic plants (q += qd dt) from the same start, interleaved cycle by cycle in
one process so the machine's load hits both alike, timed in this thread's CPU time:

* ``teleop``: the teleoperation session's cycle: a scripted Phantom Omni circle into
  ``TeleopMapping``, ``ControlLoop`` with ``TeleopMode`` (mapping + QP), and the session's
  force estimate (``ForceMonitor.step``) every 10 cycles;
* ``cooperative``: ``CooperativeLoop`` with ``CooperativeMode``: the handle wrench (a hand
  circling the tip, the handle sensor's reading) and the joystick into the admittance, the
  sclera-force term (``ForceMonitor.step`` on the mean of 10 FBG samples, every 10 cycles), the
  QP, the status with the constraints holding the tool.

The FBG samples (the sensor model with noise, a 30 mN sclera load) and the handle readings are
made outside the timed part. Printed: median and p99 per cycle of each, of their controller
step alone, and the ratios cooperative / teleop, with the load average.

Beside them, the cooperative mode's own work alone (``observe`` + ``target`` + ``conclude``: the
admittance, filters, caps, the sclera term with its ForceMonitor step every 10 cycles, the
status; no QP) on two more modes fed the same states and readings: ``mode_cpp`` (the C++ core,
the default) and ``mode_python`` (``core="python"``, the reference implementation: the mode as
it ran before the core). The sclera term's actions over the run are printed too (the synthetic
FBG samples can make the monitor flag a grating: the term then holds, which costs less).

    .venv/bin/python benchmarks/cooperative.py [--cycles 4000] [--json]
"""

from __future__ import annotations

import argparse
import gc
import json
import os
import time

import numpy as np

from sheris import Robot
from sheris.control import Controller
from sheris.control.bodies import TOOL_FRAME
from sheris.control.cooperative import CooperativeConfig, CooperativeLoop, CooperativeMode
from sheris.control.modes import ControlLoop, TeleopMode
from sheris.force import FbgSensor, ForceEstimator, ForceMonitor
from sheris.sim.handle import HandleSensor
from sheris.teleop.device import scripted_stream
from sheris.teleop.mapping import TeleopConfig, TeleopMapping
from sheris.teleop.session import FORCE_EVERY, start_configuration


class _State:
    __slots__ = ("t", "q", "qd", "tip_pose", "fbg_shifts")

    def __init__(self, t, q, tip_pose, fbg):
        self.t, self.q, self.tip_pose, self.fbg_shifts = t, q, tip_pose, fbg
        self.qd = np.zeros(7)


def run(cycles: int) -> dict:
    robot = Robot.reference()
    dt = 1e-3
    q0 = start_configuration(robot)
    rng = np.random.default_rng(0)
    fbg = FbgSensor.from_robot(robot)
    u0 = robot.link_frames(q0)[TOOL_FRAME][:3, 2]
    sclera = np.cross(u0, [1.0, 0.0, 0.0])
    sclera = 0.03 * sclera / np.linalg.norm(sclera)

    # teleoperation
    mapping = TeleopMapping(TeleopConfig(), robot.eye)
    teleop = ControlLoop(Controller(robot), TeleopMode(mapping, robot.eye), keep_log=False)
    monitor = ForceMonitor(ForceEstimator.from_robot(robot))
    samples = iter(scripted_stream("circle", duration=cycles * dt + 1.0))
    pending = next(samples)
    # cooperative
    mode = CooperativeMode(robot, CooperativeConfig())
    coop = CooperativeLoop(Controller(robot), mode, keep_log=False)
    handle = HandleSensor(robot, rng=np.random.default_rng(1))
    # the mode's own work alone, on the C++ core and on the Python reference
    probes = {"mode_cpp": CooperativeMode(robot, CooperativeConfig()),
              "mode_python": CooperativeMode(robot, CooperativeConfig(), core="python")}
    probe_data = coop.controller.new_data()  # observe's pivot offset goes here
    actions: dict[str, int] = {}

    q_t, q_c = q0.copy(), q0.copy()
    times = {k: np.empty(cycles) for k in ("teleop", "cooperative", "teleop_step",
                                           "cooperative_step", *probes)}
    gc.disable()
    try:
        for k in range(cycles):
            t = k * dt
            while pending is not None and pending.t <= t:
                mapping.update(pending)
                pending = next(samples, None)
            shifts_t = fbg.wavelength_shifts(q_t, np.zeros(3), sclera, noise=True, rng=rng)
            shifts_c = fbg.wavelength_shifts(q_c, np.zeros(3), sclera, noise=True, rng=rng)
            a = 2 * np.pi * 0.5 * t
            reading = handle.read(t, q_c, 0.3 * np.array([np.cos(a), np.sin(a), 0.0]),
                                  np.zeros(3))
            joystick = (0.2 * np.sin(a), 0.0)
            mode.set_inputs(reading, joystick)
            for probe in probes.values():
                probe.set_inputs(reading, joystick)
            s_t = _State(t, q_t, robot.forward(q_t), shifts_t)
            s_c = _State(t, q_c, robot.forward(q_c), shifts_c)

            c0 = time.thread_time_ns()
            qd_t = teleop(s_t)
            if k % FORCE_EVERY == 0:
                monitor.step(shifts_t, q_t)
            c1 = time.thread_time_ns()
            qd_c = coop(s_c)
            c2 = time.thread_time_ns()
            times["teleop"][k] = (c1 - c0) * 1e-9
            times["cooperative"][k] = (c2 - c1) * 1e-9
            times["teleop_step"][k] = teleop.last_cpu_seconds
            times["cooperative_step"][k] = coop.last_cpu_seconds
            for name, probe in probes.items():
                p0 = time.thread_time_ns()
                probe.observe(s_c, probe_data)
                probe.target(t, s_c.tip_pose)
                probe.conclude(coop.last, coop.data)
                times[name][k] = (time.thread_time_ns() - p0) * 1e-9
            actions[mode.status.action] = actions.get(mode.status.action, 0) + 1
            q_t = q_t + qd_t * dt
            q_c = q_c + qd_c * dt
    finally:
        gc.enable()
    out = {k: {"median_us": float(np.median(v) * 1e6), "p99_us": float(np.percentile(v, 99) * 1e6)}
           for k, v in times.items()}
    out["ratio_median"] = out["cooperative"]["median_us"] / out["teleop"]["median_us"]
    out["ratio_p99"] = out["cooperative"]["p99_us"] / out["teleop"]["p99_us"]
    out["load_average"] = os.getloadavg()
    out["cycles"] = cycles
    out["statuses"] = {"teleop": teleop.last.status, "cooperative": coop.last.status}
    out["sclera_actions"] = actions
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cycles", type=int, default=4000)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    load0 = os.getloadavg()
    out = run(args.cycles)
    if args.json:
        print(json.dumps(out, indent=2))
        return
    print(f"load average before {load0[0]:.2f}, after {out['load_average'][0]:.2f} "
          f"({args.cycles} cycles each, interleaved, thread CPU time)")
    print(f"{'cycle':<22}{'median us':>12}{'p99 us':>12}")
    for k in ("teleop", "cooperative", "teleop_step", "cooperative_step", "mode_cpp",
              "mode_python"):
        print(f"{k:<22}{out[k]['median_us']:>12.1f}{out[k]['p99_us']:>12.1f}")
    print(f"cooperative / teleop: median {out['ratio_median']:.3f}, p99 {out['ratio_p99']:.3f} "
          f"(target: within 10 %)")
    print(f"the mode's own work, C++ core / Python reference: median "
          f"{out['mode_cpp']['median_us'] / out['mode_python']['median_us']:.3f}; "
          f"sclera term actions over the run: {out['sclera_actions']}")


if __name__ == "__main__":
    main()
