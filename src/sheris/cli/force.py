"""``sheris force simulate | calibrate | estimate``: FBG force sensing on the command line.

``simulate`` writes example CSVs (a rig campaign, held-out rig loads, in-eye samples with the
true forces) from a synthetic as-built tool; ``calibrate`` fits a calibration file to rig
readings; ``estimate`` turns samples (joints + 9 shifts) into forces, depth and status.
Files are CSV (SI: N, m; shifts in m) and JSON (calibration).
"""

from __future__ import annotations

from collections import Counter

import numpy as np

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
    sim.set_defaults(func=_simulate)

    cal = cmds.add_parser("calibrate", help="fit a calibration file to rig readings")
    cal.add_argument("rig", metavar="RIG_CSV", help="rig loads and shifts (see simulate rig)")
    cal.add_argument("-o", "--output", required=True, metavar="JSON")
    cal.add_argument("--validation", metavar="CSV", help="held-out rig loads to validate on")
    cal.add_argument("--averaged", type=int, default=200, metavar="N",
                     help="rows of the validation file are means of N samples")
    cal.set_defaults(func=_calibrate)

    est = cmds.add_parser("estimate", help="forces, insertion depth and status from samples")
    est.add_argument("samples", metavar="CSV", help="columns: the 7 joints and dl_0..dl_8")
    est.add_argument("-o", "--output", required=True, metavar="CSV")
    est.add_argument("--calibration", metavar="JSON", help="calibration file (default: the "
                     "parameter file's matrices and bias)")
    est.add_argument("--averaged", type=int, default=1, metavar="N",
                     help="each row is the mean of N interrogator samples (sets the std)")
    est.add_argument("--dead", default="", metavar="I,J",
                     help="indices of gratings known to be dead")
    est.set_defaults(func=_estimate)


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
        csvio.write_rig(args.output, data)
        print(f"wrote {len(data)} rig readings to {args.output}")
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
    csvio.write_samples(args.output, robot.joint_names, q, shifts, truth)
    print(f"wrote {count} samples (joints, shifts, true forces in T and B, true depth) "
          f"to {args.output}")
    return 0


def _calibrate(args) -> int:
    from sheris.cli.main import load_robot
    from sheris.force import ForceEstimator, csvio
    from sheris.force.calibration import fit, save_calibration, validate

    robot = load_robot(args)
    estimator = ForceEstimator.from_robot(robot)
    data = csvio.read_rig(args.rig)
    cal, report = fit(estimator, data)
    validation = None
    if args.validation:
        held_out = csvio.read_rig(args.validation)
        validation = validate(ForceEstimator.from_robot(robot, calibration=cal), held_out,
                              n_averaged=_positive("averaged", args.averaged))
    save_calibration(args.output, cal, report=report, validation=validation, source=args.rig)
    rms = ", ".join(f"{n} {r * PM:.3f} pm" for n, r in zip(("I", "II", "III"),
                                                           report.residual_rms))
    print(f"fitted {sum(report.readings)} segment readings ({report.unloaded} unloaded); "
          f"residual RMS: {rms}")
    if validation:
        v = validation

        def show(key, scale, unit):
            s = v[key]
            return "n/a" if s["rms"] is None else f"{s['rms'] * scale:.3f} {unit} ({s['count']})"

        print(f"validation on {v['readings']} held-out loads, RMS: tip "
              f"{show('tip_force', MN, 'mN')}, sclera {show('sclera_force', MN, 'mN')}, "
              f"contact {show('contact_position', MM, 'mm')}")
    print(f"wrote {args.output}")
    return 0


def _dead(text: str):
    if not text.strip():
        return None
    try:
        return [int(t) for t in text.split(",")]
    except ValueError:
        raise ValueError(f"--dead: expected grating indices like 3,7 (got {text!r})") from None


def _estimate(args) -> int:
    from sheris.cli.main import load_robot
    from sheris.force import ForceEstimator, Status, csvio
    from sheris.force.calibration import load_calibration

    robot = load_robot(args)
    cal = load_calibration(args.calibration) if args.calibration else None
    estimator = ForceEstimator.from_robot(robot, calibration=cal)
    q, shifts = csvio.read_samples(args.samples, robot.joint_names)
    e = estimator.estimate(shifts, q, n_averaged=_positive("averaged", args.averaged),
                           dead_gratings=_dead(args.dead))
    csvio.write_estimate(args.output, e)
    counts = Counter(flag.name for s in e.status for flag in Status if s & flag)
    flags = ", ".join(f"{k} {v}" for k, v in sorted(counts.items())) or "none"
    print(f"estimated {len(e)} samples; flags: {flags}; wrote {args.output}")
    return 0
