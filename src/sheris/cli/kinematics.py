"""``sheris info | fk | ik | urdf | tour``: the kinematics area on the command line.

Each command builds one dictionary of SI values (m, rad, s); ``--json`` prints it as is, the
default renders it with rich in mm and degrees (units always shown).
"""

from __future__ import annotations

import json
import math
import re
import time
from pathlib import Path

import numpy as np
from rich import box
from rich.console import Console
from rich.table import Table

from ..kinematics import EYE_COORDINATES
from .outputs import output_file

MM, DEG = 1e3, 180.0 / math.pi

#: Tour targets on the retina: (polar from +z, azimuth from +x toward +y) in degrees, in E.
TOUR_TARGETS_DEG = ((180.0, 0.0), (160.0, 210.0), (150.0, 180.0), (150.0, 270.0),
                    (165.0, 100.0), (140.0, 240.0))
#: Tour targets lie this far inside the retina (m), the tip pointing outward at it.
TOUR_DEPTH = 0.001
_NEGATIVE_NUMBER = re.compile(r"^-(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$|^-(inf|nan)$")

#: Timings are the median of this many identical calls.
TIMING_REPEATS = 21


# ---- helpers --------------------------------------------------------------------------------

def _console() -> Console:
    return Console(highlight=False)


def _emit(args, data: dict, render) -> int:
    if args.json:
        print(json.dumps(data, indent=2))
    else:
        render(_console(), data)
    return 0


def _numbers(field: str, values: list[str], counts: tuple[int, ...]) -> np.ndarray:
    """Command-line numbers; ValueError naming the field and the bad value."""
    if len(values) not in counts:
        expected = " or ".join(str(c) for c in counts)
        raise ValueError(f"{field}: expected {expected} numbers (got {len(values)}: {values!r})")
    out = []
    for i, v in enumerate(values):
        try:
            out.append(float(v))
        except ValueError:
            raise ValueError(f"{field}[{i}]: not a number (got {v!r})") from None
    return np.array(out)


def _list(a) -> list:
    return np.asarray(a, dtype=float).tolist()


def _mm(v) -> str:
    return "(" + ", ".join(f"{x * MM:+.4f}" for x in v) + ") mm"


def _vec(v) -> str:
    return "(" + ", ".join(f"{x:+.6f}" for x in v) + ")"


def _joint_value(unit: str, x: float) -> str:
    return f"{x * MM:+.4f} mm" if unit == "m" else f"{x * DEG:+.4f}°"


def _timed(f, *a, **kw):
    """``(result, median time in s)`` of ``TIMING_REPEATS`` identical calls."""
    times = []
    for _ in range(TIMING_REPEATS):
        t0 = time.perf_counter()
        result = f(*a, **kw)
        times.append(time.perf_counter() - t0)
    return result, float(np.median(times))


def _joint_units(robot) -> list[str]:
    return ["m" if j.type == "prismatic" else "rad" for j in robot.params.joints] + ["rad"] * 2


def _named(robot, q) -> dict:
    return dict(zip(robot.joint_names, _list(q)))


# ---- info -----------------------------------------------------------------------------------

def info_data(robot) -> dict:
    """The robot, its snake and the eye in the base frame (SI)."""
    p, eye = robot.params, robot.eye
    joints = []
    for i, (name, unit) in enumerate(zip(robot.joint_names, _joint_units(robot))):
        entry = {"name": name, "unit": unit, "lower": float(robot.lower[i]),
                 "upper": float(robot.upper[i]), "velocity": float(robot.velocity_limit[i]),
                 "acceleration": float(robot.acceleration_limit[i])}
        if i < 5:
            j = p.joints[i]
            entry.update(type=j.type, axis=list(j.axis),
                         origin={"xyz": list(j.origin.xyz), "rpy": list(j.origin.rpy)})
        else:
            entry.update(type="snake", axis=[0.0, 1.0, 0.0] if i == 5 else [1.0, 0.0, 0.0])
        joints.append(entry)
    s = p.snake
    return {
        "name": p.name, "source": p.source,
        "units": {"length": "m", "angle": "rad", "velocity": "m/s or rad/s",
                  "acceleration": "m/s^2 or rad/s^2"},
        "joints": joints,
        "tool": {"shaft_length": p.tool.shaft_length, "shaft_radius": p.tool.shaft_radius,
                 "mount": {"xyz": list(p.tool.mount.xyz), "rpy": list(p.tool.mount.rpy)}},
        "snake": {"joint_count": s.joint_count, "virtual_joints": 2 * s.joint_count,
                  "virtual_ratio": 1.0 / s.joint_count, "rolling_radius": s.rolling_radius,
                  "link_length": s.link_length, "tip_length": s.tip_length,
                  "radius": s.radius, "bending_length": s.bending_length, "length": s.length},
        "eye": {"centre_in_base": _list(eye.centre_in_base), "radius": eye.radius,
                "limbus_radius": eye.limbus_radius, "retina_margin": eye.retina_margin,
                "instrument_trocar_in_base": _list(eye.instrument_trocar_in_base),
                "light_pipe_trocar_in_base": _list(eye.light_pipe_trocar_in_base),
                "lens": {"centre_in_base": _list(eye.lens_centre_in_base),
                         "semi_axes": _list(eye.lens_semi_axes)},
                "light_pipe": {"tip_in_base": _list(eye.light_pipe_tip_in_base),
                               "direction": _list(eye.light_pipe_direction),
                               "radius": eye.light_pipe_radius}},
    }


def _render_info(con: Console, d: dict) -> None:
    con.print(f"[bold]{d['name']}[/bold]  ({d['source']})")
    t = Table(title="Joints q (7)", title_justify="left", box=box.SIMPLE_HEAD, pad_edge=False,
              collapse_padding=True, show_edge=False)
    for col in ("", "name", "type", "axis", "lower", "upper", "unit", "speed /s", "accel. /s²"):
        t.add_column(col, justify="right" if col in ("lower", "upper", "speed /s",
                                                     "accel. /s²") else "left")
    for i, j in enumerate(d["joints"]):
        k, unit = (MM, "mm") if j["unit"] == "m" else (DEG, "°")
        axis = "(" + ", ".join(f"{a:.4g}" for a in j["axis"]) + ")"
        t.add_row(f"q{i + 1}", j["name"], j["type"], axis, f"{j['lower'] * k:+.4g}",
                  f"{j['upper'] * k:+.4g}", unit, f"{j['velocity'] * k:.4g}",
                  f"{j['acceleration'] * k:.4g}")
    con.print(t)
    tool, s = d["tool"], d["snake"]
    # Offsets between SHER's axes (none on the nominal robot), each in the previous frame.
    origins = [(j["name"], j["origin"]) for j in d["joints"]
               if "origin" in j and any(j["origin"]["xyz"] + j["origin"]["rpy"])]
    if any(tool["mount"]["xyz"]):
        origins.append(("tool mount", tool["mount"]))
    if origins:
        con.print("Origins (in the previous frame):")
    for name, origin in origins:
        con.print(f"  {name + ':':<12} xyz ({', '.join(f'{x * MM:+.3f}' for x in origin['xyz'])})"
                  f" mm, rpy ({', '.join(f'{a * DEG:+.3f}' for a in origin['rpy'])})°")
    con.print(f"Shaft: {tool['shaft_length'] * MM:.3f} mm long, "
              f"Ø {2 * tool['shaft_radius'] * MM:.3f} mm; mount rpy "
              f"({', '.join(f'{a * DEG:.4g}' for a in tool['mount']['rpy'])})°")
    con.print(f"Snake: {s['joint_count']} rolling joints (odd k yaw, even k pitch): "
              f"{s['virtual_joints']} virtual joints at 1/{s['joint_count']}")
    con.print(f"  rolling radius {s['rolling_radius'] * MM:.3f} mm, link "
              f"{s['link_length'] * MM:.3f} mm, tip {s['tip_length'] * MM:.3f} mm, "
              f"Ø {2 * s['radius'] * MM:.3f} mm")
    con.print(f"  bending section {s['bending_length'] * MM:.3f} mm, snake "
              f"{s['length'] * MM:.3f} mm")
    e = d["eye"]
    t = Table(title="Eye in the base frame B (E: B's axes at the eye centre)",
              title_justify="left", box=box.SIMPLE_HEAD, pad_edge=False,
              collapse_padding=True, show_edge=False)
    t.add_column("quantity")
    t.add_column("value", justify="right")
    rows = [("centre", _mm(e["centre_in_base"])), ("radius", f"{e['radius'] * MM:.3f} mm"),
            ("limbus radius", f"{e['limbus_radius'] * MM:.3f} mm"),
            ("retina margin", f"{e['retina_margin'] * MM:.3f} mm"),
            ("instrument trocar (RCM)", _mm(e["instrument_trocar_in_base"])),
            ("light pipe trocar", _mm(e["light_pipe_trocar_in_base"])),
            ("lens centre", _mm(e["lens"]["centre_in_base"])),
            ("lens semi-axes", _mm(e["lens"]["semi_axes"]).replace("+", "")),
            ("light pipe tip", _mm(e["light_pipe"]["tip_in_base"])),
            ("light pipe direction", _vec(e["light_pipe"]["direction"])),
            ("light pipe Ø", f"{2 * e['light_pipe']['radius'] * MM:.3f} mm")]
    for row in rows:
        t.add_row(*row)
    con.print(t)


def cmd_info(args) -> int:
    from .main import load_robot

    return _emit(args, info_data(load_robot(args)), _render_info)


# ---- fk -------------------------------------------------------------------------------------

def fk_data(robot, q) -> dict:
    """Tip pose in B and E, tip direction, eye coordinates and RCM error at joints q (SI)."""
    tip_in_base = robot.forward(q)
    tip_in_eye = tip_in_base.copy()
    tip_in_eye[:3, 3] = robot.eye.to_eye(tip_in_base[:3, 3])
    q_eye, rcm_error = robot.to_eye(q)
    return {
        "q": _named(robot, q),
        "tip_in_base": _list(tip_in_base), "tip_in_eye": _list(tip_in_eye),
        "tip_position_in_base": _list(tip_in_base[:3, 3]),
        "tip_position_in_eye": _list(tip_in_eye[:3, 3]),
        "tip_direction": _list(tip_in_base[:3, 2]),
        "eye_coordinates": dict(zip(EYE_COORDINATES, _list(q_eye))),
        "rcm_error": rcm_error,
        "tip_depth_inside_eye": float(robot.eye.depth_inside(tip_in_base[:3, 3])),
        "within_limits": robot.within_limits(q),
    }


def _render_q(con: Console, q: dict, within_limits: bool) -> None:
    items = [f"{k} {_joint_value('m' if i < 3 else 'rad', v)}" for i, (k, v) in enumerate(q.items())]
    con.print("q: " + ", ".join(items[:3]))
    con.print("   " + ", ".join(items[3:5]))
    con.print("   " + ", ".join(items[5:])
              + ("" if within_limits else "  [red](outside the limits)[/red]"))


def _render_eye_coordinates(con: Console, d: dict) -> None:
    e = d["eye_coordinates"]
    con.print(f"Eye coordinates: dist {e['dist'] * MM:+.4f} mm, "
              + ", ".join(f"{k} {e[k] * DEG:+.4f}°" for k in EYE_COORDINATES[1:3]))
    con.print(" " * 17 + ", ".join(f"{k} {e[k] * DEG:+.4f}°" for k in EYE_COORDINATES[3:]))


def _render_fk(con: Console, d: dict) -> None:
    _render_q(con, d["q"], d["within_limits"])
    con.print(f"Tip in base B: {_mm(d['tip_position_in_base'])}")
    depth = d["tip_depth_inside_eye"]
    con.print(f"Tip in eye E:  {_mm(d['tip_position_in_eye'])}  ({abs(depth) * MM:.4f} mm "
              + ("inside the sphere)" if depth >= 0 else "outside the sphere)"))
    con.print(f"Tip direction (B and E): {_vec(d['tip_direction'])}")
    R = np.array(d["tip_in_base"])[:3, :3]
    con.print("Tip rotation R_base_tip: " + _vec(R[0]))
    for row in R[1:]:
        con.print(" " * 24 + _vec(row))
    _render_eye_coordinates(con, d)
    con.print(f"RCM error: {d['rcm_error'] * MM:.6f} mm")


def cmd_fk(args) -> int:
    from .main import load_robot

    robot = load_robot(args)
    q = _numbers("q", args.q, (7,))
    return _emit(args, fk_data(robot, q), _render_fk)


# ---- ik -------------------------------------------------------------------------------------

def _unit(field: str, v) -> np.ndarray:
    v = np.asarray(v, dtype=float)
    n = float(np.linalg.norm(v))
    if not (n > 0.0 and math.isfinite(n)):
        raise ValueError(f"{field}: must be a non-zero finite vector (got {v.tolist()!r})")
    return v / n


def _angle(a, b) -> float:
    """Angle between two vectors (rad), accurate near 0 (unlike arccos of the dot product)."""
    return float(np.arctan2(np.linalg.norm(np.cross(a, b)), np.dot(a, b)))


def _solution(robot, result, position_in_eye, direction_in_eye) -> dict:
    q = np.asarray(result.q, dtype=float)
    tip = robot.forward(q)
    _, rcm_error = robot.to_eye(q)
    return {
        "q": _named(robot, q), "converged": bool(result.converged), "status": str(result.status),
        "iterations": int(result.iterations),
        "position_error": float(result.position_error),
        "direction_error": float(result.direction_error),
        "tip_position_in_eye": _list(robot.eye.to_eye(tip[:3, 3])),
        "tip_direction": _list(tip[:3, 2]),
        "check": {  # recomputed from q by forward kinematics, independent of the solver
            "position_error": float(np.linalg.norm(robot.eye.to_eye(tip[:3, 3]) -
                                                   position_in_eye)),
            "direction_error": (None if direction_in_eye is None else _angle(tip[:3, 2],
                                                                               direction_in_eye)),
            "rcm_error": rcm_error, "within_limits": robot.within_limits(q, 1e-12)},
    }


def ik_data(robot, position_in_eye, direction_in_eye=None, seed=None) -> dict:
    """Solve a 5-DoF target (position + direction) or a position-only one (direction None),
    target in the eye frame E (m); the result, its independent check and the median time."""
    position_in_eye = np.asarray(position_in_eye, dtype=float)
    if direction_in_eye is None:
        result, seconds = _timed(robot.solve_ik_position, position_in_eye, seed=seed)
    else:
        direction_in_eye = _unit("direction", direction_in_eye)
        result, seconds = _timed(robot.solve_ik, position_in_eye, direction_in_eye, seed=seed)
    data = {"target": {"position_in_eye": _list(position_in_eye),
                       "direction_in_eye": None if direction_in_eye is None
                       else _list(direction_in_eye)},
            "seed": None if seed is None else _named(robot, seed)}
    data.update(_solution(robot, result, position_in_eye, direction_in_eye))
    data["solve_time"] = seconds
    data["solve_time_note"] = f"median of {TIMING_REPEATS} calls"
    return data


def _render_ik(con: Console, d: dict) -> None:
    target = d["target"]
    con.print(f"Target in E: {_mm(target['position_in_eye'])}")
    if target["direction_in_eye"] is not None:
        con.print(f"  direction {_vec(target['direction_in_eye'])}")
    style = "green" if d["converged"] else "red"
    con.print(f"[{style}]{d['status']}[/{style}] after {d['iterations']} iterations, "
              f"{d['solve_time'] * 1e6:.1f} µs ({d['solve_time_note']})")
    c = d["check"]
    _render_q(con, d["q"], c["within_limits"])
    con.print(f"Solver residuals: position {d['position_error']:.3e} m"
              + ("" if target["direction_in_eye"] is None  # position-only: no direction
                 else f", direction {d['direction_error']:.3e} rad"))
    con.print(f"From q by forward kinematics: position {c['position_error']:.3e} m"
              + ("" if c["direction_error"] is None
                 else f", direction {c['direction_error']:.3e} rad"))
    con.print(f"  RCM error {c['rcm_error']:.3e} m, within limits: {c['within_limits']}")


def cmd_ik(args) -> int:
    from .main import load_robot

    robot = load_robot(args)
    if args.position_only:
        target = _numbers("target", args.target, (3,))
        position, direction = target, None
    else:
        target = _numbers("target", args.target, (6,))
        position, direction = target[:3], target[3:]
    seed = None if args.seed is None else _numbers("seed", args.seed, (7,))
    data = ik_data(robot, position, direction, seed)
    _emit(args, data, _render_ik)
    return 0 if data["converged"] else 1


# ---- urdf -----------------------------------------------------------------------------------

def cmd_urdf(args) -> int:
    from ..description import full_joint_names, to_urdf
    from .main import load_robot

    robot = load_robot(args)
    output_file("--output", args.output)
    text = to_urdf(robot.params)
    if args.output:
        try:
            Path(args.output).write_text(text, encoding="utf-8")
        except OSError as exc:
            raise ValueError(f"--output: cannot write: {exc.strerror} (got {args.output!r})") \
                from None
    if args.json:
        print(json.dumps({"path": args.output, "urdf": None if args.output else text,
                          "movable_joints": list(full_joint_names(robot.params)),
                          "actuated_joints": list(robot.joint_names)}, indent=2))
    elif args.output:
        _console().print(f"wrote {args.output} ({len(full_joint_names(robot.params))} movable "
                         f"joints, {len(robot.joint_names)} actuated)")
    else:
        print(text, end="")
    return 0


# ---- tour -----------------------------------------------------------------------------------

def retina_targets(robot, depth: float = TOUR_DEPTH, angles_deg=TOUR_TARGETS_DEG):
    """Targets ``depth`` (m) inside the retina at (polar, azimuth) angles (deg) in E, each with
    the outward direction (the tip points at the retina): ``(positions (N,3), directions)``."""
    polar, azimuth = np.radians(np.array(angles_deg)).T
    directions = np.stack([np.sin(polar) * np.cos(azimuth), np.sin(polar) * np.sin(azimuth),
                           np.cos(polar)], axis=1)
    return (robot.eye.radius - depth) * directions, directions


def tour_data(robot) -> dict:
    """The reference robot and eye, then IK solves of targets on the retina with timings."""
    positions, directions = retina_targets(robot)
    solves = []
    for (polar, azimuth), p, d in zip(TOUR_TARGETS_DEG, positions, directions):
        result, seconds = _timed(robot.solve_ik, p, d)
        entry = {"polar": math.radians(polar), "azimuth": math.radians(azimuth),
                 "position_in_eye": _list(p), "direction_in_eye": _list(d)}
        entry.update(_solution(robot, result, p, d))
        entry["solve_time"] = seconds
        solves.append(entry)
    batch, seconds = _timed(robot.solve_ik_batch, positions, directions)
    return {"robot": info_data(robot), "depth_inside_retina": TOUR_DEPTH, "solves": solves,
            "batch": {"targets": len(positions), "time": seconds,
                      "time_per_target": seconds / len(positions),
                      "converged": int(np.sum(np.asarray(batch.converged)))},
            "timing_note": f"median of {TIMING_REPEATS} calls"}


def _render_tour(con: Console, d: dict) -> None:
    con.rule("[bold]sheris: SHER + I²RIS in the eye[/bold]")
    _render_info(con, d["robot"])
    con.rule(f"[bold]IK: targets {d['depth_inside_retina'] * MM:.1f} mm inside the retina, "
             "tip pointing at it[/bold]")
    t = Table(box=box.SIMPLE_HEAD, pad_edge=False, collapse_padding=True, show_edge=False,
              caption=f"Target at (polar, azimuth) in E. Errors recomputed from q by forward "
                      f"kinematics. Times: {d['timing_note']}, one Python call each.")
    for col in ("polar", "azim.", "status", "iter.", "|Δp| m", "∠ rad", "RCM m",
                "yaw", "pitch", "time µs"):
        t.add_column(col, justify="left" if col == "status" else "right")
    for s in d["solves"]:
        style = "green" if s["converged"] else "red"
        q, c = list(s["q"].values()), s["check"]
        t.add_row(f"{s['polar'] * DEG:.0f}°", f"{s['azimuth'] * DEG:.0f}°",
                  f"[{style}]{s['status']}[/{style}]", str(s["iterations"]),
                  f"{c['position_error']:.0e}", f"{c['direction_error']:.0e}",
                  f"{c['rcm_error']:.0e}", f"{q[5] * DEG:+.1f}°", f"{q[6] * DEG:+.1f}°",
                  f"{s['solve_time'] * 1e6:.1f}")
    con.print(t)
    b = d["batch"]
    con.print(f"Batch: {b['targets']} targets in one call, {b['time'] * 1e6:.1f} µs "
              f"({b['time_per_target'] * 1e6:.2f} µs per target), {b['converged']} converged.")


def cmd_tour(args) -> int:
    from .main import load_robot

    data = tour_data(load_robot(args))
    _emit(args, data, _render_tour)
    return 0 if all(s["converged"] for s in data["solves"]) else 1


# ---- registration ---------------------------------------------------------------------------

def register(subparsers) -> None:
    """Add ``info``, ``fk``, ``ik``, ``urdf`` and ``tour`` to the ``sheris`` command line."""
    def add(name, func, help_text):
        p = subparsers.add_parser(name, help=help_text, description=help_text)
        # Read "-1e-3" as a number, not an option (argparse < 3.13 knows only "-1" and "-.5").
        p._negative_number_matcher = _NEGATIVE_NUMBER
        p.add_argument("--json", action="store_true", help="machine-readable JSON, SI units")
        p.set_defaults(func=func)
        return p

    add("info", cmd_info, "the robot: joints with limits and speeds, snake and eye geometry")
    p = add("fk", cmd_fk, "forward kinematics: tip pose in the base and eye frames, eye "
                          "coordinates, RCM error")
    p.add_argument("q", nargs="*", metavar="Q",
                   help="the 7 joints: sher_x sher_y sher_z (m), sher_roll sher_tilt snake_yaw "
                        "snake_pitch (rad)")
    p = add("ik", cmd_ik, "inverse kinematics of a tip target in the eye frame E (exit code 1 "
                          "when it does not converge)")
    p.add_argument("target", nargs="*", metavar="X",
                   help="X Y Z DX DY DZ: tip position in E (m) and pointing direction; "
                        "X Y Z only with --position-only")
    p.add_argument("--seed", nargs=7, metavar="Q", help="initial joints (7; m, rad)")
    p.add_argument("--position-only", action="store_true",
                   help="position target; the 2 free DoF keep the snake bend small")
    p = add("urdf", cmd_urdf, "the URDF generated from the parameter file")
    p.add_argument("-o", "--output", metavar="FILE", help="write to FILE instead of stdout")
    add("tour", cmd_tour, "a short tour: the reference robot and eye, IK of retina targets "
                          "(exit code 1 if one does not converge)")
