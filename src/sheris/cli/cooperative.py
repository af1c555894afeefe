"""``sheris evaluate --mode cooperative``: the standard trajectories under the simulated
surgeon's hand, with and without the adaptive sclera-force term; the table (or ``--json``) and
the HTML report (``-o``, checked writable before anything is simulated; ``--no-report``)."""

from __future__ import annotations

import html
import json
import sys
import time
import tomllib
from pathlib import Path

from rich.console import Console
from rich.markup import escape
from rich.table import Table

from .outputs import output_file

#: The issue's targets, checked in the table (adaptive runs; RCM and violations for all).
TARGETS = {"above bound [%]": 1.0, "max / bound": 1.5, "tremor attenuation [dB]": 20.0,
           "RCM max [um]": 50.0, "violations": 0}


def _cooperative_config(path):
    from ..control.cooperative import CooperativeConfig
    from ..model.fields import ParameterError, Table as Fields

    if path is None:
        return CooperativeConfig()
    try:
        with open(path, "rb") as f:
            data = tomllib.load(f)
    except OSError as exc:
        raise ParameterError("file", f"cannot read: {exc.strerror}", str(path)) from None
    except tomllib.TOMLDecodeError as exc:
        raise ParameterError("file", f"not valid TOML: {exc}", str(path)) from None
    top = Fields(data, "")
    config = CooperativeConfig.from_dict(top.raw("cooperative"), "cooperative")
    top.finish()
    return config


def evaluate_cooperative(args) -> int:
    from ..evaluation.cooperative import run_cooperative, summarise_cooperative
    from ..trajectories import STANDARD, build
    from .control import _controller_config
    from .main import load_robot

    robot = load_robot(args)
    config = _controller_config(args.config)
    coop = _cooperative_config(args.cooperative_config)
    names = tuple(args.trajectories or STANDARD)
    for n in names:
        if n not in STANDARD:
            raise ValueError(f"--trajectories: unknown name, expected some of {list(STANDARD)} "
                             f"(got {n!r})")
    if args.seed < 0:
        raise ValueError(f"--seed: expected an integer >= 0 (got {args.seed!r})")
    if args.reference or args.save_runs or getattr(args, "mcap", None) or \
            getattr(args, "view", None) or getattr(args, "plant", "ideal") not in (None, "ideal"):
        raise ValueError("--mode cooperative: --reference, --save-runs, --mcap, --view and "
                         "--plant are not supported in this mode (table, --json and the report)")
    if not args.no_report:
        output_file("--output", args.output)
    console = Console(highlight=False, stderr=True)
    runs, metrics, wall0 = [], [], time.perf_counter()
    for name in names:
        traj = build(robot, name, dt=config.timestep)
        for adaptive in (True, False):
            console.print(f"{name}: adaptive sclera force {'on' if adaptive else 'off'} ...")
            run = run_cooperative(robot, traj, adaptive=adaptive, config=config,
                                  cooperative=coop, seed=args.seed)
            runs.append(run)
            metrics.append(summarise_cooperative(robot, run))
    met = all(_meets(m) for m in metrics)
    if not args.no_report:
        from ..evaluation.cooperative_report import write_cooperative_report

        notes = (f"Robot {robot.params.name!r} ({robot.params.source}); controller at "
                 f"{1.0 / config.timestep:.0f} Hz; ideal plant, the eye free to turn in its "
                 f"orbit; the simulated surgeon (docs/control.md); sensor noise seed "
                 f"{args.seed}; sclera bound {coop.sclera_bound * 1e3:g} mN; evaluation wall "
                 f"time {time.perf_counter() - wall0:.0f} s. Controller times are thread CPU "
                 "time per cycle on this machine, from Python.")
        write_cooperative_report(args.output, runs, metrics,
                                 title="sheris: cooperative mode on the standard trajectories "
                                 "(simulated surgeon)", notes=html.escape(notes))
        console.print(f"report: {Path(args.output).resolve()}")
    if args.json:
        print(json.dumps([{k: getattr(m, k) for k in m.__dataclass_fields__} for m in metrics],
                         indent=2))
    else:
        # one column per run: wider than a terminal's default when not a terminal
        _print_table(Console(highlight=False, width=None if sys.stdout.isatty() else 200),
                     metrics)
        console.print(f"sclera bound {coop.sclera_bound * 1e3:.0f} mN; wall time "
                      f"{time.perf_counter() - wall0:.0f} s; targets (adaptive on: above bound "
                      "< 1 %, max <= 1.5x bound; all: attenuation >= 20 dB, RCM max <= 50 um, "
                      "no violations; adaptive off exceeds the bound): "
                      + ("[green]met[/]" if met else "[red]NOT met[/]"))
    return 0 if met or not args.check else 1


def _meets(m) -> bool:
    ok = m.tremor_attenuation_db >= 20.0 and m.rcm_max <= 50e-6 and m.violations_total == 0
    if m.adaptive:
        return ok and m.time_above_bound < 0.01 and m.sclera_max_over_bound <= 1.5
    return ok and m.time_above_bound > 0.0


def _print_table(console, metrics) -> None:
    rows = [m.row() for m in metrics]
    table = Table(title="cooperative mode on the standard trajectories (simulated surgeon)")
    table.add_column("metric")
    for r in rows:
        table.add_column(f"{r['trajectory'].replace('_', ' ')} ({r['adaptive']})",
                         justify="right")
    for key in rows[0]:
        if key in ("trajectory", "adaptive"):
            continue
        cells = []
        for r in rows:
            v = r[key]
            cells.append(str(v) if isinstance(v, int) else f"{v:.3g}")
        table.add_row(escape(key), *cells)
    console.print(table)
