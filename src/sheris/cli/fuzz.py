"""``sheris fuzz``: the fault campaign (:mod:`sheris.evaluation.fuzz`) on the command line.

Runs the closed teleoperation loop in the simulation under random adversarial device streams,
injected grating faults and measurement glitches, checks every cycle against the geometry and
prints one table. Exit 0 when the campaign passes (0 exceptions, 0 violations, hold within one
cycle of the watchdog, every injected fault flagged, no feedback from a flagged estimate), 1
when it does not, 2 on bad arguments.
"""

from __future__ import annotations

import json
import os

from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn
from rich.table import Table


def register(sub) -> None:
    p = sub.add_parser("fuzz", help="fault campaign: the teleoperation loop under adversarial "
                       "streams and injected faults, every cycle checked")
    p.add_argument("--streams", type=int, default=200, help="number of streams (default 200)")
    p.add_argument("--seed", type=int, default=0, help="campaign seed (default 0)")
    p.add_argument("--duration", type=float, default=0.5,
                   help="simulated time per stream (s, default 0.5)")
    p.add_argument("--workers", type=int, default=1,
                   help=f"worker processes (default 1; this machine has {os.cpu_count()} cores)")
    p.add_argument("--json", action="store_true", help="print the summary as JSON (SI units)")
    p.set_defaults(func=fuzz)


def fuzz(args) -> int:
    from ..evaluation.fuzz import CampaignOptions, format_table, run_campaign
    from .main import load_robot

    options = CampaignOptions(streams=args.streams, seed=args.seed, duration=args.duration,
                              workers=args.workers)
    robot = load_robot(args)
    console = Console(stderr=True)
    with Progress(TextColumn("fuzz"), BarColumn(), MofNCompleteColumn(), TimeRemainingColumn(),
                  console=console, disable=args.json or not console.is_terminal) as bar:
        task = bar.add_task("streams", total=options.streams)
        try:
            report = run_campaign(robot, options,
                                  progress=lambda done: bar.update(task, completed=done))
        except KeyboardInterrupt:
            console.print("fuzz: interrupted; no summary")
            return 130
    summary = report.summary()
    if args.json:
        print(json.dumps({**summary, "passed": report.passed}, indent=2))
    else:
        table = Table(title=f"fault campaign (seed {options.seed}, "
                      f"{options.duration:g} s per stream)")
        table.add_column("quantity")
        table.add_column("value", justify="right")
        for label, value in format_table(summary):
            table.add_row(label, value)
        Console().print(table)
        for e in summary["first_exceptions"]:
            print(e)
        print("passed" if report.passed else "FAILED")
    return 0 if report.passed else 1
