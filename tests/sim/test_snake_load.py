"""The snake's tip-load dependence (``[plant.snake] stiffness``): the bend yields to the tip
load's torque on each bend joint by torque / stiffness, in the Python plant, in the core and in
the simulated contact with the retina."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from sheris.model import ParameterError
from sheris.sim import SimOptions, Simulation
from sheris.sim import plant_params
from sheris.sim.plant import Plant
from sheris.sim.plant_core import CorePlant
from sheris.sim.plant_snake import Hysteresis
from sheris.sim.scripted import retina_contact_configuration

DT = 1e-3


@pytest.fixture(scope="module")
def snake(robot):
    return plant_params.from_robot_params(robot.params).snake


@pytest.mark.parametrize("cls", [Plant, CorePlant])
def test_the_bend_yields_by_the_load_over_the_stiffness(robot, snake, cls):
    """Random motor moves under random loads, each load then held: the real bend settles at
    the hysteresis model's bend plus load / stiffness, reached at most at the joint's speed
    limit (MuJoCo's ctrlrange), none of it lost."""
    k = 2e-3
    plant = cls(plant_params.PlantParams(snake=replace(snake, stiffness=k)), robot, DT)
    q = np.zeros(7)
    q[5:7] = [0.1, -0.2]
    plant.reset(q, np.zeros(7), np.random.default_rng(0))
    model = Hysteresis(snake)
    model.reset(q[5:7])
    rng = np.random.default_rng(1)
    motor = q[5:7].copy()
    vmax = robot.velocity_limit[5:7]
    bend_before = q[5:7].copy()
    for _ in range(20):
        qd = np.zeros(7)
        qd[5:7] = rng.uniform(-0.3, 0.3, 2)
        load = rng.normal(0.0, 5e-5, 2)
        for step in range(120):
            plant.command(qd if step < 20 else np.zeros(7))
            out = plant.drive(q, np.zeros(7), load)
            if step < 20:
                motor = motor + qd[5:7] * DT
                free = model.update(motor)
            bend = np.array(plant.motor) - np.array(plant.gap)  # what MuJoCo is handed
            assert np.all(np.abs(np.array(out[5:7])) <= vmax)
            assert np.all(np.abs(bend - bend_before) <= vmax * DT * (1 + 1e-12))
            bend_before = bend
        assert np.allclose(bend, free + load / k, rtol=0, atol=1e-12)


def test_without_a_stiffness_the_load_changes_nothing(robot, snake):
    rigid = replace(snake, stiffness=None)
    a, b = (Plant(plant_params.PlantParams(snake=rigid), robot, DT) for _ in range(2))
    for p in (a, b):
        p.reset(np.zeros(7), np.zeros(7), np.random.default_rng(0))
        p.command(np.r_[np.zeros(5), 0.2, -0.1])
    for _ in range(50):
        assert a.drive(np.zeros(7), np.zeros(7), np.array([1e-3, -1e-3])) == \
            b.drive(np.zeros(7), np.zeros(7))


def test_a_bad_stiffness_is_named(robot):
    import tomllib

    from sheris.model import params as model_params

    section = tomllib.loads(model_params.reference_path().read_text())["plant"]
    section["snake"]["stiffness"] = 0.0
    with pytest.raises(ParameterError, match=r"plant\.snake\.stiffness"):
        plant_params.from_section(section)


def test_pressing_the_retina_bends_the_snake_back(robot, snake):
    """The tip pressed 0.5 mm into the retina: with a soft snake the real bend gives way along
    the contact torque (the load the stepper applies to the bend joints), by torque /
    stiffness; the motors (what the encoders see) do not move."""
    q0 = retina_contact_configuration(robot, 0.0005, bend=(-0.25, 0.35))
    k = 1e-3
    bends = {}
    for stiffness in (None, k):
        plant = plant_params.PlantParams(snake=replace(snake, stiffness=stiffness))
        sim = Simulation(robot, SimOptions(plant=plant, fbg_noise=False))
        sim.reset(q0)
        rec = sim.run(0.05)
        bends[stiffness] = rec.q[-1, 5:7]
        torque = sim._data.qfrc_applied[sim._dadr[0] + 5:sim._dadr[0] + 7].copy()
        motor = rec.extra["snake_motor"][-1]
    assert np.linalg.norm(rec.tip_force_in_base[-1]) > 1e-3  # in contact
    moved = bends[k] - bends[None]
    assert np.linalg.norm(moved) > 1e-3  # mrad-class give at this load
    assert moved @ torque > 0.0  # along the load's torque
    assert np.allclose(moved, torque / k, rtol=0.3)
    assert np.allclose(motor, q0[5:7], atol=1e-9)
