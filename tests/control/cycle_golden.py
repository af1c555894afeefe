"""Recorded controller cycles: the oracle of the fast cycle (``test_cycle_golden.py``).

``python -m tests.control.cycle_golden`` writes ``tests/control/data/cycle_golden.npz`` from
the controller as it is; it was run once before the cycle was sped up (the core's QP build
without repeated work, DAQP reading the core's buffers without copies, commit "control:
record the cycle's golden outputs"), so the file holds the former path's QP data and commands
on fixed-seed cycles: random jumping states, a plant following a moving target, a plant pushed
at infeasible targets, under three configurations.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from sheris.control import Controller, ControllerConfig, TipTarget
from sheris.control.cases import aimed, jumping_cycles
from sheris.control.controller import STATUSES

PATH = Path(__file__).parent / "data" / "cycle_golden.npz"
#: The configurations (the largest budget: a loaded machine's deadline stays out of them).
CONFIGS = {
    "default": ControllerConfig(cycle_budget=1.0),
    "position": ControllerConfig(task="position", cycle_budget=1.0),
    "tight": ControllerConfig(lens_clearance=1e-3, light_pipe_clearance=1e-3, speed_fraction=0.5,
                              rcm_tolerance=10e-6, cycle_budget=1.0),
}
#: The QP data is recorded every PROBLEM_STRIDE-th cycle (it is large).
PROBLEM_STRIDE = 8
QP_FIELDS = ("H", "g", "C", "u", "lower", "upper")


def _plant_cycles(robot, controller, q0, target_at, n):
    """(q, target) of n cycles of the controller driving a kinematic plant (q += qd dt)."""
    data = controller.new_data()
    q, out = np.array(q0, dtype=float), []
    for k in range(n):
        t = target_at(k)
        out.append((q.copy(), t))
        q = q + controller.step(data, q, t).qd * controller.config.timestep
    return out


def cycles(robot, config) -> list[tuple[np.ndarray, TipTarget]]:
    """The recorded cycles of a configuration, in order (one controller data for all)."""
    controller = Controller(robot, config)
    q0 = aimed(robot, np.array([0.0015, 0.001, -0.007]))
    p0 = robot.forward(q0)[:3, 3] - robot.eye.centre_in_base
    d0 = robot.forward(q0)[:3, 2]
    v = np.array([2e-3, -1e-3, 0.5e-3])
    moving = _plant_cycles(robot, controller, q0, lambda k: TipTarget.make(
        p0 + v * 1e-3 * k, d0 + np.array([0.3, 0.0, 0.0]) * k / 150.0, v), 150)
    far = TipTarget.make(robot.eye.lens_centre_in_base - robot.eye.centre_in_base)
    infeasible = _plant_cycles(robot, controller, q0, lambda k: far, 80)
    return jumping_cycles(robot, 80, seed=101) + moving + infeasible


def _target_row(t: TipTarget) -> np.ndarray:
    d = t.direction_in_eye
    return np.concatenate((t.position_in_eye, np.full(3, np.nan) if d is None else d,
                           t.velocity_in_eye, t.angular_velocity_in_eye))


def target_of(row) -> TipTarget:
    d = None if np.isnan(row[3]) else row[3:6]
    return TipTarget.make(row[:3], d, row[6:9], row[9:12])


def record(robot, config) -> dict:
    """The controller's outputs and (every PROBLEM_STRIDE-th cycle) QP data on the cycles."""
    controller = Controller(robot, config)
    data = controller.new_data()
    rec = {k: [] for k in ("q", "target", "qd", "slack", "clearances", "errors", "status",
                           "iterations") + QP_FIELDS}
    for k, (q, t) in enumerate(cycles(robot, config)):
        t = target_of(_target_row(t))  # as the test will rebuild it
        out = controller.step(data, q, t)
        rec["q"].append(q)
        rec["target"].append(_target_row(t))
        rec["qd"].append(out.qd)
        rec["slack"].append(out.slack)
        rec["clearances"].append(tuple(out.clearances))
        rec["errors"].append((out.position_error, out.direction_error))
        rec["status"].append(STATUSES.index(out.status))
        rec["iterations"].append(out.iterations)
        if k % PROBLEM_STRIDE == 0:
            for name, a in zip(QP_FIELDS, data.problem):
                rec[name].append(np.array(a))
    return {k: np.array(v) for k, v in rec.items()}


def main() -> None:
    from sheris import Robot

    robot = Robot.reference()
    arrays = {}
    for name, config in CONFIGS.items():
        for k, v in record(robot, config).items():
            arrays[f"{name}/{k}"] = v
    PATH.parent.mkdir(exist_ok=True)
    np.savez_compressed(PATH, **arrays)
    print(f"{PATH}: {sum(a.nbytes for a in arrays.values())} bytes of arrays")


if __name__ == "__main__":
    main()
