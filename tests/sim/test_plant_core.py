"""The plant's per-step work in the C++ core (``CorePlant``) against the Python plant (the
oracle, ``sheris.sim.plant.Plant``): bit for bit over fuzzed command streams (fixed seeds),
with every imperfection on, each alone, and with odd latencies, holds and delays; and a
realistic simulation through the core equal to one through the Python plant."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from sheris.sim import SimOptions, Simulation
from sheris.sim import plant_params
from sheris.sim import simulation as simulation_module
from sheris.sim.plant import Plant
from sheris.sim.plant_core import CorePlant
from sheris.sim.plant_params import COMPONENTS

DT = 1e-3


@pytest.fixture(scope="module")
def realistic(robot):
    return plant_params.from_robot_params(robot.params)


def fuzz(robot, params, seed: int, steps: int = 1500) -> None:
    """Drive both plants with one random stream: commands at random moments (several in one
    step, none for a while), true joints on a random walk, random snake loads; every output
    equal bit for bit."""
    rng = np.random.default_rng(seed)
    vmax = robot.velocity_limit
    q = np.clip(rng.uniform(robot.lower, robot.upper) * 0.5, robot.lower, robot.upper)
    oracle, core = Plant(params, robot, DT), CorePlant(params, robot, DT)
    oracle.reset(q, np.zeros(7), np.random.default_rng(seed + 1))
    core.reset(q, np.zeros(7), np.random.default_rng(seed + 1))
    qd = np.zeros(7)
    for k in range(steps):
        for _ in range(rng.choice([0, 0, 1, 1, 1, 2])):
            cmd = rng.uniform(-1.0, 1.0, 7) * vmax * rng.choice([1e-4, 0.01, 0.3, 1.0])
            oracle.command(cmd)
            core.command(cmd)
        load = rng.normal(0.0, 1e-4, 2) if rng.random() < 0.7 else np.zeros(2)
        a = oracle.drive(q, qd, load)
        b = core.drive(q, qd, load)
        assert a == b, (seed, k)
        assert oracle.gap == core.gap and oracle.motor.tolist() == core.motor.tolist(), (seed, k)
        # the robot moves roughly as commanded (any true motion will do for the comparison)
        qd = np.asarray(a) + rng.normal(0.0, 1e-6, 7)
        q = q + qd * DT
        if rng.random() < 0.5:
            (qa, qda), (qb, qdb) = oracle.measure(q, qd), core.measure(q, qd)
            assert qa.tolist() == qb.tolist() and qda.tolist() == qdb.tolist(), (seed, k)


def test_the_core_equals_the_python_plant_bit_for_bit(robot, realistic):
    loaded = replace(realistic, snake=replace(realistic.snake, stiffness=2e-3))
    for seed in range(3):
        fuzz(robot, loaded, seed)


@pytest.mark.parametrize("component", COMPONENTS)
def test_each_imperfection_alone_in_the_core_equals_python(robot, realistic, component):
    fuzz(robot, realistic.only(component), 10 + COMPONENTS.index(component), steps=400)


@pytest.mark.parametrize("latency, hold, delay", [(0.0, None, 0.0), (0.007, 250.0, 0.003),
                                                  (0.001, 1000.0, 0.010)])
def test_odd_timings_in_the_core_equal_python(robot, realistic, latency, hold, delay):
    p = replace(realistic, latency=latency, hold_rate=hold, measurement_delay=delay)
    fuzz(robot, p, 99, steps=600)


def test_a_realistic_simulation_through_the_core_equals_one_through_python(
        robot, q_start, realistic, monkeypatch):
    def run():
        sim = Simulation(robot, SimOptions(plant=realistic, control_rate=500.0))
        sim.reset(q_start)
        qd = np.zeros(7)
        qd[[0, 3, 5]] = [2e-4, 0.01, 0.05]
        return sim.run(0.3, lambda s: qd * np.sign(np.sin(40.0 * s.t)))

    a = run()

    class PythonPlant(Plant):  # the oracle in the simulation's place: no views, drive per step
        def bind(self, q, qd, load, ctrl):
            self._views = (q, qd, load, ctrl)

        def step(self):
            q, qd, load, ctrl = self._views
            ctrl[:] = self.drive(q, qd, load)

    monkeypatch.setattr(simulation_module, "CorePlant", PythonPlant)
    b = run()
    for name in ("q", "qd", "q_cmd", "tip_pose", "rcm_error", "tip_force_in_base", "fbg",
                 "eye_rotation"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
    assert np.array_equal(a.extra["snake_motor"], b.extra["snake_motor"])


def test_a_command_in_every_step_of_a_long_latency_fits(robot, realistic):
    p = replace(realistic, latency=0.02)
    core = CorePlant(p, robot, DT)
    core.reset(np.zeros(7), np.zeros(7), np.random.default_rng(0))
    for _ in range(100):
        for _ in range(3):  # several in one step: the last one of the step counts
            core.command(np.full(7, 1e-5))
        core.drive(np.zeros(7), np.zeros(7))
