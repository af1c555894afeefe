"""A study's cooperative run: the simulated surgeon on the handle of the drawn robot, the
controller knowing the study's model of it.

:func:`sheris.evaluation.cooperative.simulate_cooperative` (the surgeon's wrench and joystick
each 1 kHz cycle, the handle sensor's reading, the load on the eye, the
:class:`~sheris.control.cooperative.CooperativeLoop`), with what a study changes: the
simulation is the drawn robot under the study's options (plant, tissue, sensor noise), while
the mode and the controller know the study's model robot (``controller_model``); the surgeon
and the handle sensor act on the real tool. It also records the simulation, so each run is a
run file (:class:`~sheris.evaluation.runfile.EvaluationRun`: the reference is the surgeon's
intended path) that ``sheris report`` and ``sheris view`` open; its metrics are those of
:func:`~sheris.evaluation.cooperative.summarise_cooperative` on the true robot.
"""

from __future__ import annotations


def run_cooperative_case(ctx, trajectory, *, adaptive: bool, cooperative, surgeon,
                         settle: float, seed: int, label: str):
    """Run the surgeon along ``trajectory`` (built for ``ctx.model_robot``) for its duration
    plus ``settle`` s (capped at ``ctx.duration``): ``(CooperativeRun, EvaluationRun)``.
    ``seed`` draws the surgeon's tremor and the handle sensor's noise."""
    from ..evaluation.cooperative import simulate_cooperative
    from ..evaluation.runfile import ControlLog, EvaluationRun, TrajectoryInfo

    total = trajectory.duration + settle
    if ctx.duration is not None:
        total = min(total, ctx.duration)
    run, recording, loop = simulate_cooperative(
        ctx.model_robot, trajectory, adaptive=adaptive, config=ctx.config,
        cooperative=cooperative, surgeon=surgeon, seed=seed, duration=total,
        sim_robot=ctx.true_robot, sim_options=ctx.sim_options, record=True)
    ref_p, ref_d = trajectory.reference(recording.t)
    info = TrajectoryInfo(label, f"cooperative, the simulated surgeon along "
                          f"{trajectory.name} (adaptive sclera force {'on' if adaptive else 'off'})",
                          float(trajectory.duration), tuple(trajectory.segment_labels))
    return run, EvaluationRun(info, recording, ref_p, ref_d, ControlLog.from_loop(loop),
                              ctx.config, ctx.robot_info, run.wall)
