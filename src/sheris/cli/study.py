"""``sheris study STUDY.toml -o DIR``: a Monte Carlo robustness study (docs/studies.md).

The study file is validated whole, every sample's drawn values included, before any run; the
runs go to a local process pool (``--workers``, default one per CPU; 1: this process) or to Ray
(``--ray ADDRESS``, ``--ray local`` for a local cluster), each stored in DIR as it finishes, so
the same command after Ctrl-C (or a crash) resumes where it stopped. At the end: DIR/summary.json
and DIR/report.html, the failure rates and the commands that open the worst runs.
"""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

from rich.console import Console
from rich.progress import (BarColumn, MofNCompleteColumn, Progress, ProgressColumn, TextColumn,
                           TimeElapsedColumn, TimeRemainingColumn)
from rich.table import Table
from rich.text import Text

from .outputs import output_directory

DEFAULT_STUDY = "default"


def register(sub) -> None:
    p = sub.add_parser("study", help="run a Monte Carlo robustness study (many perturbed runs, "
                       "in parallel or on Ray) and write its report")
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("study", nargs="?", metavar="STUDY.toml", default=None,
                     help="the study file (docs/studies.md)")
    src.add_argument("--default", action="store_true",
                     help="the shipped study: 200 samples of the five standard trajectories "
                     "under the default perturbations (1000 runs)")
    p.add_argument("-o", "--output", required=True, metavar="DIR",
                   help="output directory (runs, summary.json, report.html); the same DIR "
                   "resumes an interrupted study")
    p.add_argument("--workers", type=int, default=None, metavar="N",
                   help="local worker processes (default: one per CPU; 1: in this process)")
    p.add_argument("--ray", metavar="ADDRESS", default=None,
                   help="run the tasks on Ray: 'local' starts a local cluster (ray.init()), "
                   "else the address of a running one (needs pip install 'sheris[ray]')")
    p.add_argument("--samples", type=int, default=None, metavar="N",
                   help="override the study's number of samples (a quick look; a new DIR)")
    p.add_argument("--no-report", action="store_true", help="write summary.json only")
    p.add_argument("--json", action="store_true", help="print the summary as JSON (SI units)")
    p.set_defaults(func=study_command)


def default_study_path() -> Path:
    from importlib import resources

    return Path(str(resources.files("sheris") / "data" / "studies" / f"{DEFAULT_STUDY}.toml"))


class RateColumn(ProgressColumn):
    """Runs per second (rich's running estimate)."""

    def render(self, task) -> Text:
        speed = task.finished_speed or task.speed
        return Text("- runs/s" if speed is None else f"{speed:.2f} runs/s")


def _progress(console) -> Progress:
    return Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
                    RateColumn(), TimeElapsedColumn(), TextColumn("left"),
                    TimeRemainingColumn(), console=console, disable=not console.is_terminal)


def _load(args):
    import dataclasses

    from ..study import spec

    path = default_study_path() if args.default else Path(args.study)
    study = spec.load(path, robot=args.robot)
    if args.samples is not None:
        if isinstance(args.samples, bool) or args.samples < 1:
            raise ValueError(f"--samples: expected an integer >= 1 (got {args.samples!r})")
        study = dataclasses.replace(study, samples=args.samples,
                                    text=study.text + f"\n# --samples {args.samples}\n")
    return study


def _check_engine(args) -> int:
    workers = (os.cpu_count() or 1) if args.workers is None else args.workers
    if isinstance(workers, bool) or workers < 1:
        raise ValueError(f"--workers: expected an integer >= 1 (got {args.workers!r})")
    if args.ray is not None:
        if not args.ray:
            raise ValueError("--ray: expected 'local' or a cluster address (got '')")
        from ..study.engines import _ray

        _ray()  # installed? (one line naming --ray if not)
    return workers


def study_command(args) -> int:
    from ..study.sample import check_samples
    from ..study.runner import run_study
    from .main import INTERRUPTED

    study = _load(args)
    workers = _check_engine(args)
    out = output_directory("-o", args.output)
    console = Console(stderr=True, highlight=False)
    with _progress(console) as progress:
        task = progress.add_task("checking the samples", total=study.samples)
        check_samples(study, lambda k: progress.update(task, completed=k))
        progress.remove_task(task)
    engine = (f"Ray at {args.ray}" if args.ray else
              "this process" if workers == 1 else f"{workers} local processes")
    state = {}
    with _progress(console) as progress:
        def start(todo, skipped):
            state["task"] = progress.add_task(f"{study.name}: runs", total=todo + skipped,
                                              completed=skipped)
            if skipped:
                console.print(f"resuming: {skipped} of {todo + skipped} runs already done in "
                              f"{out}")

        outcome = run_study(study, out, workers=workers, ray=args.ray, on_start=start,
                            on_result=lambda r: progress.advance(state["task"]))
    done, total = len(outcome.records), study.runs
    if outcome.interrupted:
        print(f"\nsheris study: interrupted after {outcome.seconds:.0f} s: {done} of {total} "
              f"runs done ({outcome.computed} now, {outcome.skipped} before), kept in "
              f"{out.resolve()}; the same command resumes; no report written",
              file=sys.stderr)
        return INTERRUPTED
    notes = (f"{study.name}: {study.samples} samples x {len(study.labels)} runs = {total} runs "
             f"(seed {study.seed}, plant {study.plant}, controller model "
             f"{study.controller_model}, robot {study.robot_source}); {outcome.computed} of them "
             f"run now on {engine} in {outcome.seconds:.0f} s, {outcome.skipped} done before.")
    return _conclude(args, console, study, outcome, notes)


#: The metrics whose worst run the command opens (those the study's runs have).
WORST = ("tip_rms", "rcm_max", "violations", "sclera_over_bound", "tremor_attenuation")


def _worst_commands(study, summary, directory) -> dict:
    """``{what: command}`` opening the worst runs in ``sheris report`` and ``sheris view``
    (the run's robot written beside it for the viewer). A worst run whose file was not kept
    (``keep_runs``) is run again for it."""
    from ..evaluation import EvaluationRun
    from ..study.runner import keep_run_files

    worst = {}
    for name in WORST:
        d = summary["metrics"].get(name)
        if d is not None and d["worst_run"] not in worst.values():
            worst[name] = d["worst_run"]
    keep_run_files(study, directory, list(worst.values()))
    out = {}
    for name, rid in worst.items():
        run_file = directory.run_file(rid)
        if not run_file.exists():  # a run that failed to run has none
            continue
        robot_file = directory.path / "robots" / f"{rid}.toml"
        try:
            text = EvaluationRun.load(run_file).robot_info.parameters
            robot_file.parent.mkdir(exist_ok=True)
            robot_file.write_text(text, encoding="utf-8")
            robot = f" --robot {robot_file}"
        except (ValueError, OSError, TypeError):
            robot = ""
        out[f"worst {name} ({rid}), report"] = (f"sheris report {run_file} -o "
                                               f"{directory.path / f'worst-{rid}.html'}")
        out[f"worst {name} ({rid}), viewer"] = f"sheris view {run_file}{robot}"
    return out


def _conclude(args, console, study, outcome, notes) -> int:
    from ..study.aggregate import aggregate
    from ..study.report import write_report
    from ..study.store import write_atomic

    directory = outcome.directory
    records = list(outcome.records.values())
    summary = aggregate(study, records)
    commands = _worst_commands(study, summary, directory)
    summary["worst_commands"] = commands
    summary["notes"] = notes
    write_atomic(directory.path / "summary.json", json.dumps(summary, indent=1).encode("utf-8"))
    report = None
    if not args.no_report:
        report = write_report(directory.path / "report.html", study, summary, records,
                              commands, notes)
    if args.json:
        print(json.dumps(summary, indent=1))
        return 0
    out = Console(highlight=False)
    table = Table(title=f"study {study.name}: failure rates ({summary['runs']} runs, "
                  f"{summary['confidence']:.0%} Clopper–Pearson intervals)")
    for col in ("goal", "failures / runs", "rate", "interval"):
        table.add_column(col, justify="right")
    for goal, r in summary["failure_rates"].items():
        if r["rate"] is None:
            table.add_row(goal, "0 / 0", "-", "-")
            continue
        table.add_row(goal, f"{r['failures']} / {r['runs']}", f"{100 * r['rate']:.1f} %",
                      f"{100 * r['low']:.1f} – {100 * r['high']:.1f} %")
    out.print(table)
    out.print(notes, soft_wrap=True)
    if summary["errors"]:
        out.print(f"{summary['errors']} runs failed to run; first: {summary['first_errors'][0]}")
    out.print(f"summary: {(directory.path / 'summary.json').resolve()}")
    if report is not None:
        out.print(f"report: {report.resolve()}")
    for what, cmd in commands.items():
        out.print(f"{what}: {cmd}", soft_wrap=True)
    return 0
