"""``sheris plan``: plan a motion inside the eye between two configurations or tip targets.

Each end is one of ``--from-eye/--to-eye`` (dist m, roll rad, tilt rad, pitch_snake rad,
yaw_snake rad), ``--from-q/--to-q`` (the 7 robot joints, m and rad) or ``--from-tip/--to-tip``
(tip position in the eye frame, m, then pointing direction). Prints a summary, or ``--json``.
Exit code 0 with a plan, 1 without (the reason is printed), 2 for bad input.
"""

from __future__ import annotations

import json
import math
import sys

import numpy as np

_ENDS = (("eye", 5, "D R P PS YS"), ("q", 7, "Q1 .. Q7"), ("tip", 6, "X Y Z DX DY DZ"))


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "plan", help="plan a motion inside the eye (validity, linear, PRM, timing)",
        description="Plan a motion inside the eye between two configurations or tip targets; "
                    "units m, rad, s. Tries the straight line, then a PRM roadmap.")
    for side in ("from", "to"):
        for kind, count, metavar in _ENDS:
            p.add_argument(f"--{side}-{kind}", nargs="+", metavar=metavar.split(" ")[0],
                           help=f"{side} end as {metavar} ({count} numbers)")
    p.add_argument("--method", default="auto",
                   help="auto (default), linear, linear_tip, PRM or PRMstar")
    p.add_argument("--nodes", type=int, default=None, help="roadmap milestones (default 1000)")
    p.add_argument("--seed", type=int, default=None, help="roadmap sampling seed (default 0)")
    p.add_argument("--lazy", action="store_true", help="check roadmap edges when first used")
    p.add_argument("--roadmap", metavar="DIR", help="use the roadmap saved in DIR")
    p.add_argument("--save-roadmap", metavar="DIR",
                   help="save the roadmap to DIR (built even when the straight line is free)")
    p.add_argument("--rate", type=float, default=1000.0, help="trajectory sample rate, Hz")
    p.add_argument("--no-timing", action="store_true", help="skip the timed trajectory")
    p.add_argument("--output", "-o", metavar="FILE",
                   help="write the timed joint and tip trajectory to FILE (.csv or .npz, by "
                        "extension; `sheris sim --reference FILE` and `sheris evaluate "
                        "--reference FILE` run it)")
    p.add_argument("--json", action="store_true", help="print JSON instead of a summary")
    p.set_defaults(func=run)


def _end(args, side: str):
    given = [(kind, count, getattr(args, f"{side}_{kind}")) for kind, count, _ in _ENDS
             if getattr(args, f"{side}_{kind}") is not None]
    if len(given) != 1:
        raise ValueError(f"give exactly one of --{side}-eye, --{side}-q, --{side}-tip")
    kind, count, values = given[0]
    try:
        numbers = [float(v) for v in values]
    except ValueError:
        raise ValueError(f"--{side}-{kind}: expected {count} numbers (got {values!r})") from None
    if len(numbers) != count:
        raise ValueError(f"--{side}-{kind}: expected {count} numbers (got {len(numbers)})")
    return kind, np.array(numbers)


def _tip(option: str, values):
    """A TipTarget from the 6 numbers of ``--from-tip``/``--to-tip``, errors naming the option."""
    from sheris.planning import TipTarget

    try:
        return TipTarget(values[:3], values[3:])
    except ValueError as exc:
        raise ValueError(f"{option}: {exc}") from None


def run(args) -> int:
    from sheris.cli.main import load_robot
    from sheris.cli.outputs import output_directory
    from sheris.planning import METHODS, Planner, PlanningOptions, Roadmap

    if args.method not in METHODS:
        raise ValueError(f"--method: expected one of {', '.join(METHODS)} (got {args.method!r})")
    if args.nodes is not None and args.nodes < 2:
        raise ValueError(f"--nodes: expected an integer >= 2 (got {args.nodes})")
    if args.roadmap and (args.nodes is not None or args.seed is not None or args.lazy):
        raise ValueError("--nodes, --seed, --lazy: they build a roadmap; not with --roadmap")
    ends = [_end(args, "from"), _end(args, "to")]
    if args.output is not None:
        from sheris.planning.export import check_output

        if args.no_timing:
            raise ValueError("--output: writes the timed trajectory; not with --no-timing")
        check_output(args.output, "--output")  # before planning, not after
    robot = load_robot(args)
    output_directory("--save-roadmap", args.save_roadmap)  # before planning, not after
    if args.roadmap:
        roadmap = Roadmap.load(args.roadmap, robot)
        planner = Planner(robot, roadmap.motion.options)
        planner.use_roadmap(roadmap)
    else:
        options = PlanningOptions() if args.nodes is None \
            else PlanningOptions(roadmap_nodes=args.nodes)
        planner = Planner(robot, options, seed=args.seed or 0, lazy=args.lazy)
    targets = []
    for (kind, values), name in zip(ends, ("from", "to")):
        targets.append(_tip(f"--{name}-tip", values) if kind == "tip"
                       else values)
    kinds = [k for k, _ in ends]
    if args.method == "linear_tip" and kinds != ["tip", "tip"]:
        raise ValueError("--method linear_tip: needs --from-tip and --to-tip")
    if kinds == ["tip", "tip"]:
        result = planner.plan_tip(targets[0], targets[1], method=args.method)
    else:
        result = _plan_eye(planner, kinds, targets, args.method)
    trajectory = None
    if result.ok and not args.no_timing:
        trajectory = planner.time(result, rate=args.rate)
    if args.save_roadmap:
        if planner.roadmap is None:  # the straight line was free: build the one asked for
            planner.build_roadmap(planner=args.method if args.method in ("PRM", "PRMstar")
                                  else "PRM")
        planner.roadmap.save(args.save_roadmap)
    summary = _summary(planner, result, trajectory)
    if args.output is not None and trajectory is not None:
        from sheris.planning.export import save_planned

        try:
            summary["output"] = str(save_planned(args.output, trajectory, robot))
        except OSError as exc:
            raise ValueError(f"--output: cannot write: {exc.strerror or exc} "
                             f"(got {args.output!r})") from None
    if args.save_roadmap:
        rm = planner.roadmap
        summary["saved_roadmap"] = {"directory": str(args.save_roadmap), "planner": rm.planner,
                                    "nodes": rm.node_count, "edges": rm.edge_count}
    if args.json:
        json.dump(summary, sys.stdout, indent=1)
        sys.stdout.write("\n")
    else:
        _print(summary)
    return 0 if result.ok else 1


def _plan_eye(planner, kinds, targets, method):
    """Plan between ends given as eye coordinates, joints or one tip target (solved by IK;
    when IK fails, the result says so as plan_tip's would)."""
    from sheris.planning import PlanResult
    from sheris.planning.motion import to_eye_checked

    eyes, failed = [], None
    for kind, target, side, end in zip(kinds, targets, ("from", "to"), ("start", "goal")):
        if kind == "q":
            target = to_eye_checked(planner.checker, f"--{side}-q", target)
        elif kind == "tip":
            target, why = planner.tip_to_eye(f"--{side}-tip", target)
            if target is None and failed is None:
                failed = PlanResult(f"unreachable_{end}", why, "", np.zeros((0, 5)), None)
        eyes.append(target)
    return failed or planner.plan_eye(eyes[0], eyes[1], method=method)


def _summary(planner, result, trajectory) -> dict:
    out = {
        "status": result.status,
        "message": result.message,
        "planner": result.planner,
        "attempts": list(result.attempts),
        "plan_time_s": result.plan_time,
        "roadmap": None,
    }
    rm = planner.roadmap
    if rm is not None and result.roadmap_nodes:
        out["roadmap"] = {"planner": rm.planner, "nodes": rm.node_count, "edges": rm.edge_count,
                          "lazy": rm.lazy, "build_time_s": rm.build_time}
    if result.ok:
        m = result.motion
        tips = planner.robot.forward_batch(m.q)[:, :3, 3]
        out.update({
            "waypoints_eye": result.waypoints.tolist(),
            "waypoints_q": planner.robot.from_eye_batch(result.waypoints).tolist(),
            "checked_configurations": len(m.q_eye),
            "max_step_m": m.max_step,
            "tip_path_length_m": float(np.sum(np.linalg.norm(np.diff(tips, axis=0), axis=1))),
            "min_margins_m": m.report.min_margins(),
        })
    if trajectory is not None:
        v, a = trajectory.limit_ratios()
        out["trajectory"] = {"duration_s": trajectory.duration, "rate_hz": trajectory.rate,
                             "samples": len(trajectory.t), "peak_velocity_ratio": v,
                             "peak_acceleration_ratio": a}
    return out


def _mm(x: float) -> str:
    return f"{x * 1e3:.3g} mm"


def _print(s: dict) -> None:
    if s["status"] != "ok":
        print(f"sheris plan: no plan ({s['status']}): {s['message']}")
    else:
        rm = s["roadmap"]
        used = f" (roadmap {rm['nodes']} nodes, {rm['edges']} edges)" if rm else ""
        print(f"sheris plan: ok, planner {s['planner']}{used}, {s['plan_time_s']:.3g} s")
        print(f"  path: {len(s['waypoints_eye'])} waypoints, {s['checked_configurations']} "
              f"configurations checked (max step {_mm(s['max_step_m'])})")
        print(f"  tip path length: {_mm(s['tip_path_length_m'])}")
        if "trajectory" in s:
            t = s["trajectory"]
            print(f"  duration: {t['duration_s']:.3f} s, {t['samples']} samples at "
                  f"{t['rate_hz']:g} Hz (peak speed {100 * t['peak_velocity_ratio']:.0f}%, peak "
                  f"acceleration {100 * t['peak_acceleration_ratio']:.0f}% of the limits)")
        margins = ", ".join(f"{k} {_mm(v)}" for k, v in s["min_margins_m"].items()
                            if math.isfinite(v))
        print(f"  min margins: {margins}")
    for a in s["attempts"]:
        print(f"  tried {a}")
    if s.get("output"):
        print(f"  timed trajectory written to {s['output']}")
    if "saved_roadmap" in s:
        r = s["saved_roadmap"]
        print(f"  roadmap {r['planner']} ({r['nodes']} nodes, {r['edges']} edges) saved to "
              f"{r['directory']}")
