"""A study's cooperative run: the simulated surgeon on the handle of the drawn robot, the
controller knowing the study's model of it.

The loop of :func:`sheris.evaluation.cooperative.run_cooperative` (the surgeon's wrench and
joystick each 1 kHz cycle, the handle sensor's reading, the load on the eye, the
:class:`~sheris.control.cooperative.CooperativeLoop`), with what a study changes: the
simulation is the drawn robot under the study's options (plant, tissue, sensor noise), while
the mode and the controller know the study's model robot (``controller_model``); the surgeon
and the handle sensor act on the real tool. It also records the simulation, so each run is a
run file (:class:`~sheris.evaluation.runfile.EvaluationRun`: the reference is the surgeon's
intended path) that ``sheris report`` and ``sheris view`` open; its metrics are those of
:func:`~sheris.evaluation.cooperative.summarise_cooperative` on the true robot.
"""

from __future__ import annotations

import time

import numpy as np


def run_cooperative_case(ctx, trajectory, *, adaptive: bool, cooperative, surgeon,
                         settle: float, seed: int, label: str):
    """Run the surgeon along ``trajectory`` (built for ``ctx.model_robot``) for its duration
    plus ``settle`` s (capped at ``ctx.duration``): ``(CooperativeRun, EvaluationRun)``.
    ``seed`` draws the surgeon's tremor and the handle sensor's noise."""
    from ..control import Controller
    from ..control.cooperative import CooperativeLoop, CooperativeMode
    from ..evaluation.cooperative import CooperativeRun
    from ..evaluation.runfile import ControlLog, EvaluationRun, TrajectoryInfo
    from ..evaluation.surgeon import Surgeon
    from ..sim import Simulation
    from ..sim.handle import HandleSensor

    config, options = ctx.config, ctx.sim_options
    coop = cooperative.replace(adaptive=adaptive, timestep=config.timestep)
    total = trajectory.duration + settle
    if ctx.duration is not None:
        total = min(total, ctx.duration)
    real = ctx.true_robot
    sim = Simulation(real, options)
    sim.reset(trajectory.q_start)
    mode = CooperativeMode(ctx.model_robot, coop)
    loop = CooperativeLoop(Controller(ctx.model_robot, config), mode, keep_log=True)
    hand = Surgeon(real, trajectory, surgeon, duration=total + 1.0, dt=config.timestep,
                   seed=seed, joystick_rate=coop.joystick_rate)
    sensor = HandleSensor(real, rng=np.random.default_rng((seed, 0x4A4D)))
    trocar = np.array(real.eye.instrument_trocar_in_base)
    centre = np.array(real.eye.centre_in_base)
    eye_free = sim.options.eye_rotation
    log: dict[str, list] = {k: [] for k in (
        "t", "q", "qd", "tip", "intended", "tremor", "sclera", "port", "pivot", "level",
        "action", "resisting", "status", "seconds")}

    def cycle(state):
        force, torque, joystick = hand.hand(state)
        if eye_free:  # a fixed eye takes no load (the study's sim.eye_rotation = false)
            sim.push_eye(hand.eye_force(state.t), trocar)
        mode.set_inputs(sensor.read(state.t, state.q, force, torque), joystick)
        qd = loop(state)
        s = mode.status
        log["t"].append(state.t)
        log["q"].append(np.array(state.q))
        log["qd"].append(qd)
        log["tip"].append(state.tip_pose[:3, 3] - centre)
        log["intended"].append(hand.intended(state.t).position_in_eye)
        log["tremor"].append(hand.tremor_at(state.t)[0])
        log["sclera"].append(np.array(state.sclera_force_in_base))
        log["port"].append(state.rcm_error)
        log["pivot"].append(s.pivot_offset)
        log["level"].append(s.cue)
        log["action"].append(s.action)
        log["resisting"].append(",".join(s.resisting))
        log["status"].append(loop.last.status)
        log["seconds"].append(loop.last_cpu_seconds)
        return qd

    wall0 = time.perf_counter()
    sim.start_recording()
    sim.run(round(total / config.timestep) * config.timestep, controller=cycle, record=False)
    recording = sim.stop_recording()
    wall = time.perf_counter() - wall0
    a = {k: np.array(v) for k, v in log.items()}
    run = CooperativeRun(trajectory.name, adaptive, a["t"], a["q"], a["qd"], a["tip"],
                         a["intended"], a["tremor"], a["sclera"], a["port"], a["pivot"],
                         a["level"], a["action"], a["resisting"], a["status"], a["seconds"],
                         config, coop, hand.params, wall)
    ref_p, ref_d = trajectory.reference(recording.t)
    info = TrajectoryInfo(label, f"cooperative, the simulated surgeon along "
                          f"{trajectory.name} (adaptive sclera force {'on' if adaptive else 'off'})",
                          float(trajectory.duration), tuple(trajectory.segment_labels))
    return run, EvaluationRun(info, recording, ref_p, ref_d, ControlLog.from_loop(loop), config,
                              ctx.robot_info, wall)
