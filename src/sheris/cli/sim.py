"""``sheris sim``: run the scripted motion in the simulated eye, with video and a recording;
``sheris sim --gazebo-urdf FILE`` writes the Gazebo-ready URDF instead.

The summary is a dictionary of SI values; ``--json`` prints it as is, the default renders it
with rich in mm, mN and pm.
"""

from __future__ import annotations

import json
import time
from contextlib import contextmanager
from pathlib import Path

import numpy as np
from rich.console import Console
from rich.table import Table

from .longrun import check_recording_fits, progress_bar
from .mcaplog import add_mcap_option, mcap_path, write_mcap
from .outputs import output_directory, output_file
from .view import add_view_option, open_view
from .plant_option import add_plant_option, plant_from_args

MM, MN, PM = 1e3, 1e3, 1e12


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "sim", help="simulate SHER + I²RIS in the eye (MuJoCo): scripted circle, video, recording",
        description="Run the scripted motion (the tip draws a horizontal circle through the RCM) "
                    "in the simulated eye and print a summary. Units: m, s, N.")
    p.add_argument("--duration", type=float, default=5.0, help="simulated time, s (default 5)")
    p.add_argument("--radius", type=float, default=0.001, help="circle radius, m (default 0.001)")
    p.add_argument("--period", type=float, default=5.0,
                   help="time for one circle, s (default 5; the stages move ~5x the tip's "
                        "speed about the trocar, so faster circles meet the speed limits)")
    p.add_argument("--video", metavar="MP4", help="write microscope + side views to this MP4")
    p.add_argument("--frames", metavar="DIR", help="write every video frame as PNG into DIR")
    p.add_argument("--fps", type=float, default=30.0, help="video frame rate, Hz (default 30)")
    p.add_argument("--size", type=int, nargs=2, default=(480, 360), metavar=("W", "H"),
                   help="pixels per camera view (default 480 360)")
    p.add_argument("--record", metavar="NPZ", help="save the sensor recording (.npz)")
    p.add_argument("--seed", type=int, default=0, help="sensor noise seed (default 0)")
    p.add_argument("--control-rate", type=float, default=100.0,
                   help="controller rate, Hz (default 100)")
    p.add_argument("--eye-rotation", action="store_true", help="let the eye turn in its orbit")
    p.add_argument("--snake-model", choices=("kinematic", "coupled"), default="kinematic",
                   help="snake model (default kinematic)")
    p.add_argument("--realtime", action="store_true", help="pace to the wall clock")
    p.add_argument("--gazebo-urdf", metavar="URDF",
                   help="write the Gazebo-ready URDF (ros2_control, F/T sensor) and exit")
    p.add_argument("--reference", metavar="FILE", default=None,
                   help="play a timed trajectory written by `sheris plan -o FILE` (.csv or .npz) "
                        "instead of the circle, for its duration plus 0.5 s")
    p.add_argument("--json", action="store_true", help="print the summary as JSON (SI units)")
    add_mcap_option(p)
    add_view_option(p)
    add_plant_option(p)
    p.set_defaults(func=_sim)


@contextmanager
def _writing(option: str, path):
    """An output file's OSError as a one-line error naming the option and the path."""
    try:
        yield
    except OSError as exc:
        reason = (exc.strerror or str(exc)).splitlines()[0]  # ffmpeg's errors run on
        raise ValueError(f"{option}: cannot write: {reason} (got {str(path)!r})") from None


class _Progress:
    """The controller, also advancing the progress display about every 0.1 s of simulated
    time (it is called every control period with the state, so the run needs no hook)."""

    def __init__(self, controller, progress, task):
        self.controller, self.progress, self.task = controller, progress, task
        self.next_update = 0.0

    def __call__(self, state):
        if state.t >= self.next_update:
            self.progress.update(self.task, completed=state.t)
            self.next_update = state.t + 0.1
        return self.controller(state)


def _sim(args) -> int:
    from .main import INTERRUPTED, load_robot

    robot = load_robot(args)
    if args.gazebo_urdf:
        from ..description.gazebo import write_gazebo_urdf

        output_file("--gazebo-urdf", args.gazebo_urdf)
        with _writing("--gazebo-urdf", args.gazebo_urdf):
            path = write_gazebo_urdf(robot.params, args.gazebo_urdf)
        _print(args, {"gazebo_urdf": str(path), "joints": list(robot.joint_names)})
        return 0
    from ..sim import SimOptions, Simulation
    from ..sim.render import SceneRenderer, VideoWriter, save_png
    from ..sim.scripted import CircleController, start_configuration

    options = SimOptions(seed=args.seed, control_rate=args.control_rate,
                         eye_rotation=args.eye_rotation, snake_model=args.snake_model,
                         realtime=args.realtime or args.view is not None,
                         plant=plant_from_args(args, robot))
    sim = Simulation(robot, options)
    planned = None
    if args.reference:  # a planned trajectory instead of the circle, checked before the run
        from .reference import load_reference

        planned = load_reference(args.reference, robot)
        args.duration = planned.duration + 0.5
    sim.steps_for(args.duration)  # a bad duration fails before any file is opened
    # The run is recorded whole (the summary and --record read it): refuse one too long to fit.
    check_recording_fits("--duration", args.duration, options.sensor_rate)
    q0 = start_configuration(robot) if planned is None else planned.q_start
    if planned is None:
        controller = CircleController(robot, robot.forward(q0)[:3, 3], radius=args.radius,
                                      period=args.period)
        controller.check(q0)  # a circle out of the eye or beyond the limits: refused, with why
    else:
        from .reference import JointPlayer

        controller = JointPlayer(robot, planned)
    record = output_file("--record", args.record, suffix=".npz")
    mcap = mcap_path(args)
    output_file("--video", args.video)
    output_directory("--frames", args.frames)
    sim.reset(q0)
    renderer = writer = None
    on_frame = None
    if args.video or args.frames:
        width, height = args.size
        renderer = SceneRenderer(sim, width=width, height=height)
        with _writing("--video", args.video):
            writer = VideoWriter(args.video, fps=args.fps) if args.video else None
        count = [0]

        def on_frame(s):
            image = renderer.views()
            if writer:  # ffmpeg opens the file at the first frame: errors show up here
                with _writing("--video", args.video):
                    writer.add(image)
            if args.frames:
                with _writing("--frames", args.frames):
                    save_png(Path(args.frames) / f"frame_{count[0]:05d}.png", image)
            count[0] += 1
    interrupted = False
    view = open_view(args, robot)
    control = controller
    if view is not None:
        from ..view.loops import publishing

        control = publishing(controller, view)
    wall0 = time.perf_counter()
    try:
        with progress_bar() as progress:
            task = progress.add_task("sim: simulated time", total=args.duration)
            rec = sim.run(args.duration, _Progress(control, progress, task), record=True,
                          on_frame=on_frame, frame_rate=args.fps)
    except KeyboardInterrupt:
        interrupted = True
        rec = sim.stop_recording()  # the samples up to the interruption
    finally:
        if view is not None:
            view.stop()
        if renderer:
            renderer.close()
        if writer:
            with _writing("--video", args.video):
                writer.close()
    wall = time.perf_counter() - wall0
    if planned is None:
        reference = controller.positions(rec.t)
    else:
        reference = planned.reference(rec.t)[0] + robot.eye.centre_in_base
    tip_error = np.linalg.norm(rec.tip_pose[:, :3, 3] - reference, axis=1)
    summary = {
        "duration": rec.duration, "duration_requested": args.duration,
        "interrupted": interrupted, "samples": len(rec), "wall_time": wall,
        "real_time_factor": rec.duration / wall if wall > 0 else None,
        "rendering": bool(renderer), "circle_radius": args.radius, "circle_period": args.period,
        "tip_error_max": float(tip_error.max()),
        "tip_error_rms": float(np.sqrt(np.mean(tip_error ** 2))),
        "rcm_error_max": float(rec.rcm_error.max()),
        "sclera_force_max": float(np.linalg.norm(rec.sclera_force_in_base, axis=1).max()),
        "tip_force_max": float(np.linalg.norm(rec.tip_force_in_base, axis=1).max()),
        "fbg_range": [float(rec.fbg.min()), float(rec.fbg.max())],
        "q_final": rec.q[-1].tolist(),
        "video": args.video, "frames": args.frames,
        "video_frames": writer.frames if writer else 0,
        "reference": args.reference,
    }
    if record:
        with _writing("--record", args.record):
            summary["record"] = str(rec.save(record))
    if mcap:
        summary["mcap"] = write_mcap(mcap, robot, rec)
    _print(args, summary)
    return INTERRUPTED if interrupted else 0


def _print(args, data: dict) -> None:
    if args.json:
        print(json.dumps(data, indent=2))
        return
    console = Console(highlight=False)
    if "gazebo_urdf" in data:
        console.print(f"Gazebo URDF written to {data['gazebo_urdf']} "
                      f"(ros2_control velocity interfaces for {len(data['joints'])} joints, "
                      "F/T sensor at the tool)")
        return
    table = Table(title="sheris sim: scripted circle through the RCM", show_header=False)
    table.add_column("quantity", no_wrap=True)
    table.add_column("value", justify="right", overflow="fold")
    rtf = data["real_time_factor"]
    rows = [
        ("simulated time", f"{data['duration']:.3f} s ({data['samples']} samples)"
         + (f", [yellow]interrupted[/] of {data['duration_requested']:g} s"
            if data["interrupted"] else "")),
        ("wall time", f"{data['wall_time']:.2f} s" + (" (with rendering)" if data["rendering"]
                                                      else "")),
        ("real-time factor", f"{rtf:.1f}×" if rtf else "-"),
        ("reference", data["reference"]) if data.get("reference") else
        ("circle", f"radius {data['circle_radius'] * MM:.3f} mm, period "
                   f"{data['circle_period']:.2f} s"),
        ("tip error (max / RMS)", f"{data['tip_error_max'] * MM * 1e3:.2f} / "
                                  f"{data['tip_error_rms'] * MM * 1e3:.2f} µm"),
        ("RCM error (max)", f"{data['rcm_error_max'] * MM * 1e3:.3f} µm"),
        ("sclera force (max)", f"{data['sclera_force_max'] * MN:.3f} mN"),
        ("tip force (max)", f"{data['tip_force_max'] * MN:.3f} mN"),
        ("FBG shifts (range)",
         f"{data['fbg_range'][0] * PM:+.1f} .. {data['fbg_range'][1] * PM:+.1f} pm"),
    ]
    if data["video"]:
        rows.append(("video", f"{data['video']} ({data['video_frames']} frames)"))
    if data["frames"]:
        rows.append(("frames", data["frames"]))
    if data.get("record"):
        rows.append(("recording", data["record"]))
    if data.get("mcap"):
        rows.append(("MCAP log", data["mcap"]))
    for row in rows:
        table.add_row(*row)
    console.print(table)
