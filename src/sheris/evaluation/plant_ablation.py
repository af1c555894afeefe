"""Which imperfection of the realistic plant costs the most accuracy: the standard trajectories
on the ideal plant, on each imperfection alone (``PlantParams.only``), and on the whole
realistic plant; tip RMS, RCM max and violations per trajectory.

    .venv/bin/python -m sheris.evaluation.plant_ablation [--trajectories circle ...] [--json]
"""

from __future__ import annotations

import argparse
import json

from ..sim.plant_params import COMPONENTS


def ablation(robot, names, plant, seed: int = 0) -> list[dict]:
    """Rows ``{"plant", "trajectory", "tip_rms", "tip_max", "rcm_max", "violations"}`` (m)."""
    from ..control import ControllerConfig
    from ..sim import SimOptions
    from ..trajectories import build
    from .metrics import summarise
    from .run import run_trajectory

    from dataclasses import replace

    config = ControllerConfig()
    cases = [("ideal", None)] + [(c, plant.only(c)) for c in COMPONENTS] + [("realistic", plant)]
    if plant.snake is not None and plant.snake.compensate:  # what the compensator buys
        raw = replace(plant, snake=replace(plant.snake, compensate=False))
        cases += [("snake, uncompensated", raw.only("snake")),
                  ("realistic, uncompensated", raw)]
    rows = []
    for name in names:
        traj = build(robot, name, dt=config.timestep)
        for label, params in cases:
            options = SimOptions(timestep=config.timestep, seed=seed, plant=params)
            m = summarise(robot, run_trajectory(robot, traj, config, sim_options=options))
            rows.append({"plant": label, "trajectory": name, "tip_rms": m.position_rms,
                         "tip_max": m.position_max, "rcm_max": m.rcm_max,
                         "violations": m.violations_total})
    return rows


def markdown(rows: list[dict]) -> str:
    """The one-at-a-time table: a row per plant, a column per trajectory, cells tip RMS / RCM
    max in um (and the violations when there are any)."""
    names = list(dict.fromkeys(r["trajectory"] for r in rows))
    plants = list(dict.fromkeys(r["plant"] for r in rows))
    cell = {(r["plant"], r["trajectory"]): r for r in rows}
    lines = ["| plant | " + " | ".join(names) + " |", "|---" * (len(names) + 1) + "|"]
    for p in plants:
        cells = []
        for n in names:
            r = cell[(p, n)]
            text = f"{r['tip_rms'] * 1e6:.2f} / {r['rcm_max'] * 1e6:.2f}"
            cells.append(text + (f" ({r['violations']} viol.)" if r["violations"] else ""))
        lines.append(f"| {p} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(argv=None) -> int:
    from .. import Robot
    from ..sim.plant_params import from_robot_params
    from ..trajectories import STANDARD

    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--trajectories", nargs="+", default=list(STANDARD))
    p.add_argument("--json", action="store_true")
    p.add_argument("--markdown", action="store_true",
                   help="the table of docs/plant.md: tip RMS / RCM max (um) per trajectory")
    args = p.parse_args(argv)
    robot = Robot.reference()
    rows = ablation(robot, args.trajectories, from_robot_params(robot.params))
    if args.json:
        print(json.dumps(rows, indent=2))
        return 0
    if args.markdown:
        print(markdown(rows))
        return 0
    print(f"{'plant':<18} {'trajectory':<26} {'tip RMS um':>10} {'tip max um':>10} "
          f"{'RCM max um':>10} {'viol.':>5}")
    for r in rows:
        print(f"{r['plant']:<18} {r['trajectory']:<26} {r['tip_rms'] * 1e6:10.2f} "
              f"{r['tip_max'] * 1e6:10.2f} {r['rcm_max'] * 1e6:10.2f} {r['violations']:5d}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
