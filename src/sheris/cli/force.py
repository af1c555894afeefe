"""``sheris force simulate | calibrate | estimate``: FBG force sensing on the command line.

``simulate`` writes example CSVs (a rig campaign, held-out rig loads, in-eye samples with the
true forces) from a synthetic as-built tool; ``calibrate`` fits a calibration file to rig
readings; ``estimate`` turns samples (joints + 9 shifts) into forces, depth and status.
Files are CSV (SI: N, m; shifts in m) and JSON (calibration).
"""

from __future__ import annotations

import json
import sys
import tempfile
from collections import Counter
from pathlib import Path

import numpy as np

from .outputs import STDOUT, output_file

PM = 1e12
MN = 1e3
MM = 1e3


def register(sub) -> None:
    force = sub.add_parser("force", help="FBG force sensing: simulate, calibrate, estimate",
                           description=__doc__.split("\n\n")[1].replace("``", ""))
    cmds = force.add_subparsers(dest="force_command", metavar="SUBCOMMAND", required=True)

    sim = cmds.add_parser("simulate", help="write an example CSV from a synthetic tool")
    sim.add_argument("kind", choices=("rig", "validation", "samples"),
                     help="rig: calibration campaign; validation: held-out rig loads; "
                          "samples: in-eye configurations and forces (with the truth)")
    sim.add_argument("-o", "--output", required=True, metavar="CSV")
    sim.add_argument("--seed", type=int, default=0, help="seed of the loads and noise")
    sim.add_argument("--tool-seed", type=int, default=0, help="seed of the as-built tool")
    sim.add_argument("--perturb", type=float, default=0.0, metavar="FRACTION",
                     help="as-built tool: matrices off by this fraction of the sensitivity "
                          "and a random bias of std FRACTION x 500 pm (default 0: the "
                          "parameter file)")
    sim.add_argument("--count", type=int, default=200, help="rows (validation, samples)")
    sim.add_argument("--averaged", type=int, default=200, metavar="N",
                     help="each row is the mean of N interrogator samples (noise /sqrt(N))")
    sim.add_argument("--noise-free", action="store_true", help="no grating noise")
    sim.add_argument("--temperature", type=float, default=0.0, metavar="K",
                     help="random temperature change per row and segment, this std (K)")
    _json_option(sim)
    sim.set_defaults(func=_simulate)

    cal = cmds.add_parser("calibrate", help="fit a calibration file to rig readings")
    cal.add_argument("rig", metavar="RIG_CSV", help="rig loads and shifts (see simulate rig)")
    cal.add_argument("-o", "--output", required=True, metavar="JSON")
    cal.add_argument("--validation", metavar="CSV", help="held-out rig loads to validate on")
    cal.add_argument("--averaged", type=int, default=None, metavar="N",
                     help="rows of the validation file are means of N samples (default: its "
                          "n_averaged column, else 200)")
    _json_option(cal)
    cal.set_defaults(func=_calibrate)

    est = cmds.add_parser("estimate", help="forces, insertion depth and status from samples")
    est.add_argument("samples", metavar="CSV", help="columns: the 7 joints and dl_0..dl_8")
    est.add_argument("-o", "--output", required=True, metavar="CSV",
                     help="estimates CSV; '-' writes it to standard output")
    est.add_argument("--calibration", metavar="JSON", help="calibration file (default: the "
                     "parameter file's matrices and bias)")
    est.add_argument("--averaged", type=int, default=None, metavar="N",
                     help="each row is the mean of N interrogator samples (sets the std; "
                          "default: the file's n_averaged column, else 1)")
    est.add_argument("--dead", default="", metavar="I,J",
                     help="indices of gratings known to be dead")
    _json_option(est)
    est.set_defaults(func=_estimate)


def _json_option(p) -> None:
    p.add_argument("--json", action="store_true",
                   help="print the summary as JSON (SI units) instead of a sentence")


def _report(args, data: dict, text: str) -> None:
    """The command's summary: ``data`` as JSON with ``--json``, else ``text``; on standard
    error when the output file is standard output."""
    stream = sys.stderr if args.output == STDOUT else sys.stdout
    print(json.dumps(data, indent=2) if args.json else text, file=stream)


def _positive(name: str, value: int) -> int:
    if value < 1:
        raise ValueError(f"--{name}: must be >= 1 (got {value})")
    return value


def _tool(robot, args):
    from sheris.force import FbgSensor
    from sheris.force.campaign import as_built

    nominal = FbgSensor.from_robot(robot)
    if not np.isfinite(args.perturb) or args.perturb < 0.0:
        raise ValueError(f"--perturb: must be a finite fraction >= 0 (got {args.perturb})")
    if args.perturb == 0.0:
        return nominal
    cal = as_built(nominal.params, np.random.default_rng(args.tool_seed),
                   perturbation=args.perturb, bias_std=5e-10 * args.perturb)
    return FbgSensor.from_robot(robot, calibration=cal)


def _simulate(args) -> int:
    from sheris.cli.main import load_robot
    from sheris.force import csvio
    from sheris.force.campaign import (random_configurations, random_loads, rig_campaign,
                                       rig_validation)

    robot = load_robot(args)
    output_file("--output", args.output)
    tool = _tool(robot, args)
    rng = np.random.default_rng(args.seed)
    n_avg = _positive("averaged", args.averaged)
    count = _positive("count", args.count)
    if not np.isfinite(args.temperature) or args.temperature < 0.0:
        raise ValueError(f"--temperature: must be a finite std >= 0 (got {args.temperature})")
    common = dict(noise=not args.noise_free, n_averaged=n_avg,
                  temperature_drift=args.temperature)
    if args.kind in ("rig", "validation"):
        data = rig_campaign(tool, rng, **common) if args.kind == "rig" \
            else rig_validation(tool, rng, count, **common)
        csvio.write_rig(args.output, data, n_avg)
        _report(args, {"kind": args.kind, "output": args.output, "rows": len(data)},
                f"wrote {len(data)} rig readings to {args.output}")
        return 0
    q = random_configurations(robot, rng, count)
    tip, sclera = random_loads(rng, count)
    dT = rng.normal(0.0, args.temperature, (count, 3)) if args.temperature else 0.0
    geometry = tool.kinematics.geometry(q)
    shifts = tool.shifts_from_geometry(geometry, tip, sclera, temperature_change=dT,
                                       noise=not args.noise_free, rng=rng, n_averaged=n_avg)
    z = geometry.shaft_axis_in_base
    lateral = sclera - np.sum(sclera * z, axis=1)[:, None] * z
    truth = np.column_stack([tip, lateral, geometry.dist])
    csvio.write_samples(args.output, robot.joint_names, q, shifts, n_avg, truth)
    _report(args, {"kind": args.kind, "output": args.output, "rows": count},
            f"wrote {count} samples (joints, shifts, true forces in T and B, true depth) "
            f"to {args.output}")
    return 0


def _calibrate(args) -> int:
    from sheris.cli.main import load_robot
    from sheris.force import ForceEstimator, csvio
    from sheris.force.calibration import fit, save_calibration, validate

    robot = load_robot(args)
    output_file("--output", args.output)
    estimator = ForceEstimator.from_robot(robot)
    data, _ = csvio.read_rig(args.rig)
    cal, report = fit(estimator, data)
    validation = None
    if args.validation:
        held_out, averaged = csvio.read_rig(args.validation)
        n = _averaging(args.averaged, averaged, args.validation, default=200)
        if np.ndim(n) and len(set(n.tolist())) > 1:
            raise ValueError(f"{args.validation}: column 'n_averaged': expected one value for "
                             f"all rows (got {sorted(set(n.tolist()))})")
        validation = validate(ForceEstimator.from_robot(robot, calibration=cal), held_out,
                              n_averaged=int(np.ravel(n)[0]))
    save_calibration(args.output, cal, report=report, validation=validation, source=args.rig)
    rms = ", ".join(f"{n} {r * PM:.3f} pm" for n, r in zip(("I", "II", "III"),
                                                           report.residual_rms))
    lines = [f"fitted {sum(report.readings)} segment readings ({report.unloaded} unloaded); "
             f"residual RMS: {rms}"]
    if validation:
        v = validation

        def show(key, scale, unit):
            s = v[key]
            return "n/a" if s["rms"] is None else f"{s['rms'] * scale:.3f} {unit} ({s['count']})"

        lines.append(f"validation on {v['readings']} held-out loads, RMS: tip "
                     f"{show('tip_force', MN, 'mN')}, sclera {show('sclera_force', MN, 'mN')}, "
                     f"contact {show('contact_position', MM, 'mm')}")
    lines.append(f"wrote {args.output}")
    _report(args, {"output": args.output, "readings": int(sum(report.readings)),
                   "unloaded": int(report.unloaded),
                   "residual_rms": dict(zip(("I", "II", "III"),
                                            map(float, report.residual_rms))),
                   "validation": validation}, "\n".join(lines))
    return 0


def _dead(text: str):
    if not text.strip():
        return None
    try:
        return [int(t) for t in text.split(",")]
    except ValueError:
        raise ValueError(f"--dead: expected grating indices like 3,7 (got {text!r})") from None


def _averaging(option, from_file, path, *, default: int):
    """The averaging of a file's rows: its ``n_averaged`` column ((N,) ints), which
    ``--averaged`` may restate but not contradict; without the column ``--averaged`` or
    ``default``."""
    if option is not None:
        _positive("averaged", option)
    if from_file is None:
        return default if option is None else option
    if option is not None and np.any(from_file != option):
        values = sorted(set(from_file.tolist()))
        raise ValueError(f"--averaged {option}: disagrees with the n_averaged column of {path} "
                         f"({', '.join(map(str, values))})")
    return from_file


def _estimate_rows(estimator, shifts, q, n_averaged, dead):
    """``estimator.estimate`` with a number of averaged samples per row: one call per value."""
    values = np.unique(np.atleast_1d(n_averaged))
    e = estimator.estimate(shifts, q, n_averaged=int(values[0]), dead_gratings=dead)
    for n in values[1:]:
        rows = np.flatnonzero(n_averaged == n)
        part = estimator.estimate(shifts[rows], q[rows], n_averaged=int(n), dead_gratings=dead)
        for name, value in vars(part).items():
            getattr(e, name)[rows] = value
    return e


def _estimate(args) -> int:
    import dataclasses

    from sheris.cli.main import load_robot
    from sheris.force import ForceEstimator, Status, csvio
    from sheris.force.calibration import load_calibration

    robot = load_robot(args)
    if args.output == STDOUT and args.json:
        raise ValueError("--json: not with -o - (standard output carries the estimates)")
    output_file("--output", args.output, stdout=True)
    cal = load_calibration(args.calibration) if args.calibration else None
    estimator = ForceEstimator.from_robot(robot, calibration=cal)
    q, shifts, averaged = csvio.read_samples(args.samples, robot.joint_names)
    n_averaged = _averaging(args.averaged, averaged, args.samples, default=1)
    n_averaged = np.broadcast_to(np.asarray(n_averaged, dtype=int), (len(q),))
    dead = _dead(args.dead)
    e = _estimate_rows(estimator, shifts, q, n_averaged, dead)
    # the part across the lever with its own std: every along-lever component unobservable
    params = estimator.params
    never = dataclasses.replace(params, estimator=dataclasses.replace(
        params.estimator, axial_std_limit=5e-324))
    lateral = _estimate_rows(ForceEstimator(robot, never, estimator.calibration), shifts, q,
                             n_averaged, dead)
    if args.output == STDOUT:
        with tempfile.TemporaryDirectory() as tmp:  # the CSV writer writes files
            sys.stdout.write(csvio.write_estimate(Path(tmp) / "estimate.csv", e, lateral,
                                                  n_averaged).read_text(encoding="utf-8"))
            sys.stdout.flush()
    else:
        csvio.write_estimate(args.output, e, lateral, n_averaged)
    counts = Counter(flag.name for s in e.status for flag in Status if s & flag)
    flags = ", ".join(f"{k} {v}" for k, v in sorted(counts.items())) or "none"
    where = "standard output" if args.output == STDOUT else args.output
    _report(args, {"output": args.output, "samples": len(e), "flags": dict(sorted(counts.items()))},
            f"estimated {len(e)} samples; flags: {flags}; wrote {where}")
    return 0
