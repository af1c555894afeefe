"""``sheris evaluate | report | teleop``: the control area on the command line.

``evaluate`` runs the standard trajectories in simulation under the constrained controller,
prints the summary table and writes the self-contained HTML report; ``--save-runs DIR`` also
writes each run to a file. ``report`` rebuilds the table and the report from such files
without simulating (the same metrics code: a simulated run and a loaded one are one object).
``teleop`` drives the simulated robot from a device stream (file or script) or, in a terminal,
from the keyboard.
"""

from __future__ import annotations

import html
import json
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
from rich.console import Console
from rich.markup import escape
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Table

from ..evaluation.report import GOALS
from .longrun import check_recording_fits, progress_bar
from .mcaplog import add_mcap_option, mcap_path, write_mcap
from .outputs import output_directory, output_file
from .view import add_view_option, open_view
from .plant_option import add_plant_option, plant_from_args, plant_sim_options


def register(sub) -> None:
    p = sub.add_parser("evaluate", help="run the standard trajectories in simulation and write "
                       "the HTML report")
    p.add_argument("--trajectories", nargs="+", metavar="NAME", default=None,
                   help="which standard trajectories (default: all)")
    p.add_argument("--config", metavar="TOML", default=None,
                   help="controller configuration (a [control] table)")
    p.add_argument("--seed", type=int, default=0, help="sensor noise seed (default 0)")
    p.add_argument("--mode", choices=("trajectory", "cooperative"), default="trajectory",
                   help="trajectory: the controller follows each reference (default); "
                   "cooperative: a simulated surgeon's hand on the handle, each trajectory with "
                   "and without the adaptive sclera-force term (table or --json, and the report)")
    p.add_argument("--cooperative-config", metavar="TOML", default=None,
                   help="with --mode cooperative: a [cooperative] table of gains and limits")
    p.add_argument("--save-runs", metavar="DIR", default=None,
                   help="also write each trajectory's run to DIR/<name>.npz (recording, "
                   "reference, controller log and configuration; read by `sheris report`)")
    p.add_argument("--reference", metavar="FILE", default=None,
                   help="also evaluate a trajectory written by `sheris plan -o FILE` (.csv or "
                   ".npz); alone unless --trajectories names standard ones too")
    add_mcap_option(p, directory=True)
    _report_options(p, "evaluation.html")
    add_view_option(p)
    add_plant_option(p)
    p.set_defaults(func=evaluate)

    r = sub.add_parser("report", help="rebuild the summary table and the HTML report from "
                       "saved run files (no simulation)")
    r.add_argument("runs", nargs="+", metavar="RUN",
                   help="run files (.npz from `evaluate --save-runs`, .mcap from `evaluate "
                   "--mcap`) or directories of them")
    _report_options(r, "report.html")
    r.set_defaults(func=report)

    t = sub.add_parser("teleop", help="teleoperate the simulated robot (keyboard in a terminal, "
                       "or a device stream)")
    src = t.add_mutually_exclusive_group()
    src.add_argument("--stream", metavar="CSV", help="play a recorded device stream file")
    src.add_argument("--script", choices=("circle", "square", "still"),
                     help="play a scripted stylus motion")
    src.add_argument("--keyboard", action="store_true",
                     help="the keyboard in this terminal (default when interactive)")
    t.add_argument("--duration", type=float, default=None,
                   help="simulated time (s) (default: the stream's, or until you quit)")
    t.add_argument("--gap", type=float, nargs=2, metavar=("T0", "T1"), default=None,
                   help="scripted stream: drop the samples between T0 and T1 s (watchdog demo)")
    t.add_argument("--write-stream", metavar="CSV", default=None,
                   help="write the scripted stream to this file too")
    t.add_argument("--record", metavar="NPZ", default=None, help="save the simulation recording")
    t.add_argument("--config", metavar="TOML", default=None,
                   help="controller and mapping configuration ([control], [teleop] tables)")
    t.add_argument("--json", action="store_true", help="print the summary as JSON (SI units)")
    add_mcap_option(t)
    add_view_option(t, extra="; without --stream, --script or --keyboard, the view's target "
                    "gizmo drives the robot (press Enable in the panel)")
    add_plant_option(t)
    t.set_defaults(func=teleop)


def _report_options(p, default: str) -> None:
    p.add_argument("--output", "-o", default=default, metavar="HTML",
                   help=f"report file (default: {default})")
    p.add_argument("--no-report", action="store_true", help="print the table only")
    p.add_argument("--json", action="store_true", help="print the metrics as JSON (SI units)")
    p.add_argument("--check", action="store_true",
                   help="exit 1 unless every trajectory meets the performance goals")


# ---- evaluate, report ----------------------------------------------------------------------------
def _progress(console) -> Progress:
    return Progress(TextColumn("{task.description:<28}"), BarColumn(),
                    TextColumn("{task.percentage:>3.0f}%"), TimeElapsedColumn(), console=console,
                    transient=False)


def _controller_config(path):
    from ..control import ControllerConfig

    return ControllerConfig() if path is None else ControllerConfig.load(path)


def evaluate(args) -> int:
    if args.mode == "cooperative":
        from .cooperative import evaluate_cooperative

        return evaluate_cooperative(args)
    from ..evaluation import run_trajectory, series, summarise
    from ..sim import SimOptions
    from ..trajectories import STANDARD, build
    from .main import load_robot

    robot = load_robot(args)
    plant = plant_from_args(args, robot)
    config = _controller_config(args.config)
    names = tuple(args.trajectories or (() if args.reference else STANDARD))
    for n in names:
        if n not in STANDARD:
            raise ValueError(f"--trajectories: unknown name, expected some of {list(STANDARD)} "
                             f"(got {n!r})")
    if args.seed < 0:
        raise ValueError(f"--seed: expected an integer >= 0 (got {args.seed!r})")
    _report_output(args)
    planned = None
    if args.reference:  # read and checked before anything is simulated
        from .reference import load_reference

        planned = load_reference(args.reference, robot)
    runs_dir = output_directory("--save-runs", args.save_runs)
    mcap_dir = mcap_path(args, directory=True)
    console = Console(highlight=False, stderr=args.json)
    runs, all_series, metrics = [], [], []
    ideal_metrics = [] if plant is not None else None  # beside a realistic plant's runs
    view = open_view(args, robot, controller_config=config)
    wall0 = time.perf_counter()
    jobs = [(n, None) for n in names] + ([(planned.name, planned)] if planned else [])
    try:
        with _progress(console) as progress:
            for name, given in jobs:
                task = progress.add_task(f"{name}: planning", total=1.0)
                traj = build(robot, name, dt=config.timestep) if given is None else given
                progress.update(task, description=f"{name}: simulating")
                options = SimOptions(timestep=config.timestep, seed=args.seed,
                                     realtime=view is not None, plant=plant)
                run = run_trajectory(robot, traj, config, sim_options=options,
                                     progress=lambda f, task=task: progress.update(task,
                                                                                   completed=f),
                                     on_cycle=None if view is None else _observer(view))
                if runs_dir is not None:
                    progress.update(task, description=f"{name}: saving")
                    run.save(runs_dir / f"{name}.npz")
                if mcap_dir is not None:
                    from ..logs import write_run

                    progress.update(task, description=f"{name}: writing the log")
                    write_run(mcap_dir / f"{name}.mcap", robot, run, option="--mcap")
                progress.update(task, description=f"{name}: metrics")
                s = series(robot, run)
                runs.append(run)
                all_series.append(s)
                metrics.append(summarise(robot, run, s))
                if plant is not None:  # the same on the ideal plant, for the side by side
                    progress.update(task, description=f"{name}: ideal plant", completed=0.0)
                    ideal = run_trajectory(
                        robot, traj, config, sim_options=replace(options, plant=None),
                        progress=lambda f, task=task: progress.update(task, completed=f))
                    ideal_metrics.append(summarise(robot, ideal))
                progress.update(task, description=f"{name}: done", completed=1.0)
    except KeyboardInterrupt:
        names = tuple(name for name, _ in jobs)
        return _interrupted(args, console, names, metrics, runs_dir, time.perf_counter() - wall0)
    finally:
        if view is not None:
            view.stop()
    notes = (f"Robot {robot.params.name!r} ({robot.params.source}); controller at "
             f"{1.0 / config.timestep:.0f} Hz; plant {args.plant} (docs/plant.md); "
             f"sensor noise seed {args.seed}; "
             f"evaluation wall time {time.perf_counter() - wall0:.0f} s. Controller times "
             "are wall-clock per cycle on this machine, from Python.")
    if runs_dir is not None:
        console.print(f"runs: {runs_dir.resolve()} ({len(runs)} files)")
    return _conclude(args, console, [robot] * len(runs), runs, all_series, metrics, notes,
                     ideal_metrics)


def _observer(view):
    from ..view.loops import observer

    return observer(view)


def _report_output(args) -> None:
    """``--output``: checked writable now, before the runs (unless ``--no-report``)."""
    if not args.no_report:
        output_file("--output", args.output)


def _interrupted(args, console, names, metrics, runs_dir, wall: float) -> int:
    """Ctrl-C during ``evaluate``: what was done (the finished trajectories' table or JSON,
    the saved runs), no report; exit code 130."""
    from .main import INTERRUPTED

    done = names[:len(metrics)]  # the trajectories run in order
    if args.json:
        print(json.dumps([{k: getattr(m, k) for k in m.__dataclass_fields__} for m in metrics],
                         indent=2))
    elif metrics:
        _print_table(console, metrics)
    message = (f"interrupted after {wall:.0f} s: {len(done)} of {len(names)} trajectories done"
               + (f" ({', '.join(done)})" if done else "")
               + (f"; their runs are in {runs_dir.resolve()}" if runs_dir and done else "")
               + "; no report written")
    print(f"\nsheris evaluate: {message}", file=sys.stderr)
    return INTERRUPTED


def _run_files(paths) -> list[Path]:
    """The run files named on the command line, a directory standing for its ``*.npz`` and
    ``*.mcap`` (the standard trajectories' files first, in the order ``evaluate`` runs them)."""
    from ..trajectories import STANDARD

    order = {name: i for i, name in enumerate(STANDARD)}
    files = []
    for p in map(Path, paths):
        if p.is_dir():
            found = sorted([*p.glob("*.npz"), *p.glob("*.mcap")],
                           key=lambda f: (order.get(f.stem, len(order)), f.name))
            if not found:
                raise ValueError(f"RUN: no .npz or .mcap run files in the directory "
                                 f"(got {str(p)!r})")
            files += found
        else:
            files.append(p)
    return files


def report(args) -> int:
    from ..evaluation import EvaluationRun, series, summarise
    from .main import load_robot

    given = load_robot(args) if args.robot else None
    _report_output(args)
    files = _run_files(args.runs)
    console = Console(highlight=False, stderr=args.json)
    robots, runs, all_series, metrics = [], [], [], []
    with _progress(console) as progress:
        for path in files:
            task = progress.add_task(f"{path.name}: loading", total=1.0)
            if path.suffix == ".mcap":
                from ..logs import read_run

                run = read_run(path)
            else:
                run = EvaluationRun.load(path)
            robot = run.robot(given)
            progress.update(task, description=f"{run.trajectory.name}: metrics", completed=0.5)
            s = series(robot, run)
            robots.append(robot)
            runs.append(run)
            all_series.append(s)
            metrics.append(summarise(robot, run, s))
            progress.update(task, description=f"{run.trajectory.name}: done", completed=1.0)
    seeds = sorted({str(r.recording.meta.get("options", {}).get("seed", "?")) for r in runs})
    rates = sorted({f"{1.0 / r.config.timestep:.0f}" for r in runs})
    names = sorted({f"{r.robot_info.name!r}" for r in runs})
    notes = (f"Rebuilt without simulating from {len(runs)} saved run file(s): "
             f"{', '.join(str(f) for f in files)}. Robot {', '.join(names)}; controller at "
             f"{', '.join(rates)} Hz; sensor noise seed {', '.join(seeds)}; simulated runs' "
             f"wall time {sum(r.wall_seconds for r in runs):.0f} s. Controller times are "
             "wall-clock per cycle on the machine that ran them, from Python.")
    return _conclude(args, console, robots, runs, all_series, metrics, notes)


def _conclude(args, console, robots, runs, all_series, metrics, notes,
              ideal_metrics=None) -> int:
    """Write the report (unless ``--no-report``), print the table or the JSON; the exit code.
    ``ideal_metrics``: the same trajectories on the ideal plant, when ``metrics`` ran on
    ``--plant`` (shown side by side; the goals are checked on the ``--plant`` runs)."""
    from ..evaluation.report import write_report

    plant = getattr(args, "plant", "ideal")
    if not args.no_report:
        write_report(args.output, robots, runs, all_series, metrics,
                     title="sheris: constrained control on the standard trajectories",
                     notes=html.escape(notes), ideal_metrics=ideal_metrics, plant=plant)
    met = all(m.position_rms <= GOALS["tip RMS [um]"] * 1e-6 and
              m.rcm_max <= GOALS["RCM max [um]"] * 1e-6 and m.violations_total == 0
              for m in metrics)
    if args.json:
        out = [_fields(m) for m in metrics]
        if ideal_metrics is not None:  # each entry: the --plant run, and the ideal one beside
            out = [{**m, "plant": plant, "ideal": _fields(i)} for m, i in zip(out, ideal_metrics)]
        print(json.dumps(out, indent=2))
    else:
        _print_table(console, metrics, ideal_metrics, plant)
        if not args.no_report:
            console.print(f"report: {Path(args.output).resolve()}")
        console.print("performance goals (tip RMS <= 20 um, RCM max <= 50 um, no violations): "
                      + ("[green]met[/]" if met else "[red]NOT met[/]"))
    return 0 if met or not args.check else 1


def _fields(m) -> dict:
    return {k: getattr(m, k) for k in m.__dataclass_fields__}


def _print_table(console, metrics, ideal_metrics=None, plant: str = "ideal") -> None:
    """One column per trajectory (fits a terminal), one row per metric; with
    ``ideal_metrics``, each cell is ``ideal / plant``."""
    rows = [m.row() for m in metrics]
    ideal_rows = None if ideal_metrics is None else [m.row() for m in ideal_metrics]
    title = "constrained control on the standard trajectories (simulation)"
    if ideal_rows is not None:
        title += f": ideal / {plant} plant"
    table = Table(title=title)
    table.add_column("metric")
    for r in rows:
        table.add_column(r["trajectory"].replace("_", " "), justify="right")
    for key in rows[0]:
        if key == "trajectory":
            continue
        cells = []
        for i, r in enumerate(rows):
            text = _table_cell(key, r[key])
            if ideal_rows is not None:
                text = f"{_table_cell(key, ideal_rows[i][key])} / {text}"
            cells.append(text)
        table.add_row(escape(key), *cells)
    console.print(table)


def _table_cell(key: str, v) -> str:
    text = str(v) if isinstance(v, int) else f"{v:.3g}"
    goal = GOALS.get(key)
    if goal is not None:
        text = f"[{'green' if v <= goal else 'red'}]{text}[/]"
    return text


# ---- teleop ----------------------------------------------------------------------------------------
def _teleop_configs(path):
    import tomllib

    from ..control import ControllerConfig
    from ..model.fields import ParameterError, Table as Fields
    from ..teleop import TeleopConfig

    if path is None:
        return ControllerConfig(), TeleopConfig()
    try:
        data = tomllib.loads(Path(path).read_text(encoding="utf-8"))
    except OSError as exc:
        raise ParameterError("file", f"cannot read: {exc.strerror}", path) from None
    except tomllib.TOMLDecodeError as exc:
        raise ParameterError("file", f"not valid TOML: {exc}", path) from None
    top = Fields(data, "")
    control = ControllerConfig.from_dict(top.raw("control", {}), "control")
    mapping = TeleopConfig.from_dict(top.raw("teleop", {}), "teleop")
    top.finish()
    return control, mapping


def teleop(args) -> int:
    from ..teleop import TeleopSession
    from .main import load_robot

    robot = load_robot(args)
    control, mapping = _teleop_configs(args.config)
    if args.duration is not None and not (args.duration > 0 and np.isfinite(args.duration)):
        raise ValueError(f"--duration: expected a finite time > 0 s (got {args.duration!r})")
    if args.gap is not None and args.script is None:
        raise ValueError("--gap: only with --script")
    gizmo = args.view is not None and not (args.keyboard or args.stream or args.script)
    keyboard = args.keyboard or (args.stream is None and args.script is None and not gizmo)
    for option, value in (("--record", args.record if keyboard else None),
                          ("--write-stream", args.write_stream if keyboard or gizmo else None),
                          ("--mcap", args.mcap if keyboard or gizmo else None)):
        if value:
            raise ValueError(f"{option}: only with --stream or --script")
    record = output_file("--record", args.record, suffix=".npz")
    mcap = mcap_path(args)
    stream_out = output_file("--write-stream", args.write_stream)
    session = TeleopSession(robot, controller_config=control, teleop_config=mapping,
                            sim_options=plant_sim_options(args, robot, control.timestep))
    view = _teleop_view(args, robot, session, control, mapping, gizmo)
    try:
        return _teleop_run(args, session, keyboard, gizmo and view.gizmo, record, mcap,
                           stream_out)
    finally:
        if view is not None:
            view.stop()


def _teleop_view(args, robot, session, control, mapping, gizmo):
    """``--view``: the live view on the session (its buttons; the gizmo as the source)."""
    if args.view is None:
        return None
    from ..view import GizmoDevice
    from ..view.loops import watch_session
    from ..view.server import COMMANDS

    device = GizmoDevice(mapping) if gizmo else None
    view = open_view(args, robot, controls=COMMANDS, gizmo=device, controller_config=control)
    watch_session(session, view, device)
    return view


def _teleop_run(args, session, keyboard, gizmo, record, mcap, stream_out) -> int:
    from ..teleop import StreamPlayer, read_stream, scripted_stream, write_stream

    if gizmo:
        return _gizmo_run(args, session, gizmo, record)
    if keyboard:
        if not sys.stdin.isatty():
            raise ValueError("--keyboard: needs an interactive terminal (or use --stream/--script)")
        from ..teleop.terminal import run_terminal

        run_terminal(session, args.duration)
        if args.json:
            print(json.dumps(_teleop_summary(session, session.sim.time, False, None), indent=2))
        else:
            _print_teleop_summary(Console(highlight=False), session)
        return 0
    samples = (read_stream(args.stream) if args.stream else
               scripted_stream(args.script, gap=tuple(args.gap) if args.gap else None))
    player = StreamPlayer(samples)
    duration = args.duration if args.duration is not None else player.end_time + 0.5
    if record or mcap:
        check_recording_fits("--duration" if args.duration is not None else "--stream",
                             duration, session.sim.options.sensor_rate)
    if stream_out:
        write_stream(stream_out, samples)
    steps = int(round(duration / session.sim.options.timestep))
    if record or mcap:
        session.sim.start_recording()
        session.loop.keep_log = bool(mcap)  # the controller's cycles, for the log
    interrupted = False
    wall0 = time.perf_counter()
    try:
        with progress_bar() as progress:
            task = progress.add_task("teleop: simulated time", total=duration)
            chunk = max(1, int(round(0.1 / session.sim.options.timestep)))
            for i in range(steps):
                session.play(player)
                if i % chunk == 0:
                    progress.update(task, completed=session.sim.time)
                if args.view is not None and i % 10 == 0:  # watched: paced to the wall clock
                    time.sleep(max(0.0, session.sim.time - (time.perf_counter() - wall0)))
    except KeyboardInterrupt:
        interrupted = True
    saved = None
    if record or mcap:
        rec = session.sim.stop_recording()
        saved = rec.save(record) if record else None
        if mcap:
            from ..evaluation import ControlLog

            control = ControlLog.from_loop(session.loop) if session.loop.log else None
            print(f"MCAP log: {write_mcap(mcap, session.robot, rec, control)}", file=sys.stderr)
    return _finish_teleop(args, session, duration, interrupted, saved)


def _gizmo_run(args, session, gizmo, record) -> int:
    """Teleoperation from the view's gizmo, in real time, until Ctrl-C or ``--duration``."""
    from ..view.loops import run_gizmo

    if record and args.duration is not None:
        check_recording_fits("--duration", args.duration, session.sim.options.sensor_rate)
    print("teleop: press Enable in the view's panel, then drag the gizmo (Ctrl-C to stop)",
          file=sys.stderr, flush=True)
    if record:
        session.sim.start_recording()
    interrupted = False
    try:
        run_gizmo(session, gizmo, args.duration)
    except KeyboardInterrupt:
        interrupted = True
    saved = session.sim.stop_recording().save(record) if record else None
    duration = args.duration if args.duration is not None else session.sim.time
    return _finish_teleop(args, session, duration, interrupted, saved)


def _finish_teleop(args, session, duration, interrupted, saved) -> int:
    """The session's summary (``--json`` or the table) and the exit code."""
    from .main import INTERRUPTED

    if args.json:
        print(json.dumps(_teleop_summary(session, duration, interrupted, saved), indent=2))
    else:
        _print_teleop_summary(Console(highlight=False), session, duration, interrupted, saved)
    return INTERRUPTED if interrupted else 0


def _teleop_summary(session, duration, interrupted, saved) -> dict:
    """The session's summary in SI units (s, m, N), for ``--json``."""
    s = session.status()
    c = session.min_clearances
    return {
        "time": float(s["t"]), "duration_requested": float(duration),
        "interrupted": interrupted, "tip_in_eye": np.asarray(s["tip_in_eye"]).tolist(),
        "samples_accepted": int(s["accepted"]), "samples_rejected": int(s["rejected"]),
        "watchdog_trips": int(s["watchdog_trips"]), "hold_cycles": int(session.hold_cycles),
        "cycles": int(session.cycles),
        "statuses": {str(k): int(v) for k, v in sorted(session.statuses.items())},
        "rcm_error_max": float(session.max_rcm_error),
        "clearances_min": None if c is None else {k: float(v) for k, v in c._asdict().items()},
        "force_feedback": np.asarray(s["force_feedback"], dtype=float).tolist(),
        "record": None if saved is None else str(saved),
    }


def _print_teleop_summary(console, session, duration=None, interrupted=False,
                          saved=None) -> None:
    s = session.status()
    c = session.min_clearances
    table = Table(title="teleoperation (simulation)", show_header=False)
    table.add_column("quantity")
    table.add_column("value", justify="right")
    p = s["tip_in_eye"] * 1e3
    rows = [("simulated time [s]", f"{s['t']:.2f}" + (f" (interrupted, of {duration:g})"
                                                     if interrupted else "")),
            ("final tip in eye [mm]", " ".join(f"{v:+.3f}" for v in p)),
            ("device samples accepted / rejected", f"{s['accepted']} / {s['rejected']}"),
            *([("stream samples skipped (bad or out-of-order time)",
                str(s["stream"]["rejected_non_finite"] + s["stream"]["rejected_out_of_order"]))]
              if s["stream"] else []),
            ("cycle exceptions (safe stops)", str(s["exceptions"])),
            ("watchdog trips", str(s["watchdog_trips"])),
            ("cycles holding / total", f"{session.hold_cycles} / {session.cycles}"),
            ("controller cycles by status", ", ".join(f"{k}: {v}" for k, v in
                                                     sorted(session.statuses.items()))),
            ("max RCM error [um]", f"{session.max_rcm_error * 1e6:.3f}")]
    if c is not None:
        rows += [("min retina depth [mm]", f"{c.retina * 1e3:.3f}"),
                 ("min lens clearance [mm]", f"{c.lens * 1e3:.3f}"),
                 ("min light-pipe clearance [mm]", f"{c.light_pipe * 1e3:.3f}")]
    rows.append(("last force feedback [N, device]",
                 " ".join(f"{v:+.3f}" for v in np.asarray(s["force_feedback"]))))
    if saved is not None:
        rows.append(("recording", str(saved)))
    for k, v in rows:
        table.add_row(escape(k), v)
    console.print(table)
