"""The realistic plant: parameters, command path, measurement path, and the ideal plant
untouched. Oracles: scipy.signal for the second-order loops, the true state for the encoders,
a frozen copy of the ideal step loop for bit-identity."""

from __future__ import annotations

import copy
import math
import tomllib

import mujoco
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import signal

from sheris.model import ParameterError
from sheris.model import params as model_params
from sheris.sim import SimOptions, Simulation
from sheris.sim import plant_params
from sheris.sim.plant import Plant, whole_steps
from sheris.sim.plant_params import COMPONENTS, PlantParams

DT = 1e-3


@pytest.fixture(scope="module")
def realistic(robot) -> PlantParams:
    return plant_params.from_robot_params(robot.params)


def section() -> dict:
    return tomllib.loads(model_params.reference_path().read_text())["plant"]


def test_the_shipped_file_sets_every_imperfection(realistic):
    assert realistic.latency > 0 and realistic.measurement_delay > 0
    assert realistic.hold_rate and realistic.noise_std
    for part in ("actuators", "friction", "encoders", "snake"):
        assert getattr(realistic, part) is not None, part
    assert realistic.snake.compensate


def test_only_switches_every_other_imperfection_off(realistic):
    for name in COMPONENTS:
        p = realistic.only(name)
        on = [k for k, v in vars(p).items() if v not in (None, 0.0)]
        assert len(on) == 1, (name, on)
    with pytest.raises(ParameterError, match="plant component"):
        realistic.only("gravity")


# ---- bad parameter files -----------------------------------------------------------------------
BAD = [
    (("latency",), -0.001, "plant.latency"),
    (("latency",), "2ms", "plant.latency"),
    (("hold_rate",), 0.0, "plant.hold_rate"),
    (("measurement_delay",), float("nan"), "plant.measurement_delay"),
    (("noise_std",), [0.0] * 6, "plant.noise_std"),
    (("noise_std",), [0.0] * 6 + [-1e-6], "plant.noise_std[6]"),
    (("actuators", "bandwidth"), [20.0] * 6 + [0.0], "plant.actuators.bandwidth[6]"),
    (("actuators", "damping"), [0.8] * 6 + [True], "plant.actuators.damping[6]"),
    (("actuators", "bandwith"), [20.0] * 7, "plant.actuators.bandwith"),
    (("friction", "coulomb"), [3e-6, 1e-6, 1e-6], "plant.friction.coulomb[0]"),
    (("friction", "viscous"), [0.02, 1.0, 0.02], "plant.friction.viscous[1]"),
    (("friction", "breakaway"), [2e-6, -2e-6, 2e-6], "plant.friction.breakaway[1]"),
    (("encoders", "resolution"), [1e-6, 0.0, 1e-6], "plant.encoders.resolution[1]"),
    (("encoders", "counts_per_revolution"), [1048576, 1.5, 65536, 65536],
     "plant.encoders.counts_per_revolution[1]"),
    (("encoders", "counts_per_revolution"), [0, 1, 2], "plant.encoders.counts_per_revolution"),
    (("snake", "backlash"), -0.001, "plant.snake.backlash"),
    (("snake", "linear_weight"), 0.0, "plant.snake.linear_weight"),
    (("snake", "thresholds"), [0.005, 0.005, 0.03], "plant.snake.thresholds[1]"),
    (("snake", "weights"), [0.05, 0.05], "plant.snake.weights"),
    (("snake", "weights"), [0.05, -0.05, 0.05], "plant.snake.weights[1]"),
    (("snake", "compensate"), "yes", "plant.snake.compensate"),
    (("gravity",), 9.81, "plant.gravity"),
]


@pytest.mark.parametrize("path, value, field", BAD, ids=[b[2] for b in BAD])
def test_a_bad_plant_field_is_named_with_its_value(path, value, field):
    data = section()
    table = data
    for key in path[:-1]:
        table = table[key]
    table[path[-1]] = value
    with pytest.raises(ParameterError) as err:
        plant_params.from_section(data)
    assert err.value.field.startswith(field), (err.value.field, field)
    assert str(err.value).startswith(field)


def test_fuzzed_plant_sections_fail_cleanly_or_load():
    """Fixed-seed fuzzing: every numeric leaf replaced by a random bad or odd value either
    loads into finite parameters or fails with a ParameterError naming a plant field."""
    rng = np.random.default_rng(15)
    odd = [-1.0, 0.0, float("inf"), float("nan"), "x", True, None, [], [1.0], 1e300, -0.0]
    base = section()
    leaves = []

    def walk(t, path):
        for k, v in t.items():
            if isinstance(v, dict):
                walk(v, path + (k,))
            else:
                leaves.append(path + (k,))
    walk(base, ())
    for _ in range(300):
        data = copy.deepcopy(base)
        path = leaves[rng.integers(len(leaves))]
        table = data
        for key in path[:-1]:
            table = table[key]
        old = table[path[-1]]
        bad = odd[rng.integers(len(odd))]
        if isinstance(old, list) and rng.random() < 0.5:
            old = list(old)
            old[rng.integers(len(old))] = bad
            bad = old
        if bad is None:
            del table[path[-1]]
        else:
            table[path[-1]] = bad
        try:
            p = plant_params.from_section(data)
        except ParameterError as exc:
            assert exc.field.startswith("plant"), exc
            continue
        assert isinstance(p, PlantParams)
        for v in (p.latency, p.measurement_delay):
            assert math.isfinite(v) and v >= 0


def test_times_must_be_whole_timesteps(robot, realistic):
    with pytest.raises(ParameterError, match=r"plant.latency: must be a whole number"):
        Plant(PlantParams(latency=0.0015), robot, DT)
    with pytest.raises(ParameterError, match=r"plant.hold_rate"):
        Plant(PlantParams(hold_rate=300.0), robot, DT)
    with pytest.raises(ParameterError, match=r"plant.hold_rate: must be <= 1/timestep"):
        Plant(PlantParams(hold_rate=4000.0), robot, DT)
    assert whole_steps("f", 0.002, DT) == 2


def test_plant_files_and_presets(tmp_path, robot, realistic):
    assert plant_params.resolve("ideal", robot.params) is None
    assert plant_params.resolve("realistic", robot.params) == realistic
    f = tmp_path / "p.toml"
    f.write_text("[plant]\nlatency = 0.003\n")
    assert plant_params.resolve(str(f), robot.params) == PlantParams(latency=0.003)
    f.write_text("latency = 0.003\n")
    with pytest.raises(ParameterError, match="has no \\[plant\\] table"):
        plant_params.resolve(str(f), robot.params)
    with pytest.raises(ParameterError, match="plant file: cannot read"):
        plant_params.resolve(str(tmp_path / "missing.toml"), robot.params)
    with pytest.raises(ParameterError, match="not valid TOML"):
        f.write_text("[plant\n")
        plant_params.resolve(str(f), robot.params)


# ---- command path ------------------------------------------------------------------------------
def drive_sequence(plant: Plant, commands: np.ndarray, every: int = 1) -> np.ndarray:
    """Plant outputs for a command per step (commanded every ``every`` steps)."""
    out = []
    for k, u in enumerate(commands):
        if k % every == 0:
            plant.command(u)
        out.append(plant.drive(np.zeros(7), np.zeros(7)))
    return np.array(out)


def test_second_order_loops_match_scipy(robot, realistic):
    """Unsaturated (a small step), every axis follows w²/(s² + 2 zeta w s + w²) exactly at
    the steps (the held input makes the discretisation exact)."""
    plant = Plant(realistic.only("actuators"), robot, DT)
    u = 0.02 * robot.velocity_limit  # small: no speed or acceleration saturation
    n = 200
    out = drive_sequence(plant, np.tile(u, (n, 1)))
    t = np.arange(n + 1) * DT
    a = realistic.actuators
    for i in range(5):  # the snake's channel reports the bend rate: checked below
        w = 2 * np.pi * a.bandwidth[i]
        sys = signal.lti([w * w], [1.0, 2 * a.damping[i] * w, w * w])
        _, y = signal.step(sys, T=t)
        np.testing.assert_allclose(out[:, i], u[i] * y[1:], rtol=1e-9, atol=1e-15)
    w = 2 * np.pi * a.bandwidth[5]
    _, y = signal.step(signal.lti([w * w], [1.0, 2 * a.damping[5] * w, w * w]), T=t)
    np.testing.assert_allclose(out[:, 5], u[5] * y[1:], rtol=1e-6, atol=1e-12)


@given(st.lists(st.floats(-1.0, 1.0), min_size=7, max_size=7))
@settings(max_examples=30, deadline=None)
def test_saturation_bounds_speed_and_acceleration(robot, realistic, fractions):
    plant = Plant(realistic.only("actuators"), robot, DT)
    u = np.array(fractions) * robot.velocity_limit
    out = drive_sequence(plant, np.vstack([np.tile(u, (150, 1)), np.tile(-u, (150, 1))]))
    amax = np.array([lim.acceleration for lim in robot.params.limits])
    v = out[:, :5]
    assert np.all(np.abs(v) <= robot.velocity_limit[:5] * (1 + 1e-12))
    dv = np.abs(np.diff(np.vstack([np.zeros(5), v]), axis=0))
    assert np.all(dv <= amax[:5] * DT * (1 + 1e-9))


@given(st.integers(0, 12), st.integers(1, 5), st.integers(0, 2**31))
@settings(max_examples=30, deadline=None)
def test_latency_shifts_the_command_by_exactly_the_delay(robot, delay, every, seed):
    rng = np.random.default_rng(seed)
    commands = rng.uniform(-1, 1, (60, 7)) * robot.velocity_limit
    free = drive_sequence(Plant(PlantParams(), robot, DT), commands, every)
    late = drive_sequence(Plant(PlantParams(latency=delay * DT), robot, DT), commands, every)
    np.testing.assert_array_equal(late[delay:, :5], free[:len(free) - delay, :5])
    assert np.all(late[:delay] == 0.0)
    np.testing.assert_allclose(late[delay:, 5:], free[:len(free) - delay, 5:], atol=1e-9)


def test_the_hold_samples_at_its_rate(robot):
    plant = Plant(PlantParams(hold_rate=250.0), robot, DT)  # every 4 steps
    commands = np.outer(np.arange(1, 21), robot.velocity_limit) / 40
    out = drive_sequence(plant, commands)
    for k in range(20):
        np.testing.assert_array_equal(out[k, :5], commands[4 * (k // 4), :5])


def test_friction_sticks_slips_and_loses_speed(robot):
    f = plant_params.FrictionParams(breakaway=(2e-6,) * 3, coulomb=(1e-6,) * 3,
                                    viscous=(0.1,) * 3)
    plant = Plant(PlantParams(friction=f), robot, DT)
    speeds = [1.5e-6, 2.0e-6, 2.5e-6, 1.5e-6, 1.2e-6, 0.9e-6, 1.5e-6, 5e-6, -5e-6]
    out = drive_sequence(plant, np.array([[s, s, s, 0, 0, 0, 0] for s in speeds]))[:, 0]
    expected = [0.0, 0.0, 1.5e-6 * 0.9, 0.5e-6 * 0.9, 0.2e-6 * 0.9, 0.0, 0.0, 4e-6 * 0.9,
                -4e-6 * 0.9]
    np.testing.assert_allclose(out, expected, rtol=1e-12, atol=1e-18)


# ---- measurement path --------------------------------------------------------------------------
@given(st.lists(st.floats(-0.7, 0.7), min_size=7, max_size=7))
@settings(max_examples=60, deadline=None)
def test_encoders_are_within_half_a_count_of_the_truth(robot, realistic, fractions):
    plant = Plant(realistic.only("encoders"), robot, DT)
    q = np.array(fractions) * robot.upper
    plant.reset(q, np.zeros(7), np.random.default_rng(0))
    measured, _ = plant.measure(q, np.zeros(7))
    count = np.array(realistic.encoders.steps)
    assert np.all(np.abs(measured - q) <= 0.5 * count * (1 + 1e-9))
    np.testing.assert_allclose(measured / count, np.round(measured / count), atol=1e-6)


def test_the_shipped_counts(realistic):
    steps = realistic.encoders.steps
    assert steps[:3] == (1e-6,) * 3
    assert steps[3] == pytest.approx(2 * np.pi / 2**20)


def test_noise_has_its_std_and_a_seed_repeats_it(robot):
    std = np.array([1e-6] * 3 + [1e-5] * 4)
    plant = Plant(PlantParams(noise_std=tuple(std)), robot, DT)
    plant.reset(np.zeros(7), np.zeros(7), np.random.default_rng(3))
    a = np.array([plant.measure(np.zeros(7), np.zeros(7))[0] for _ in range(4000)])
    np.testing.assert_allclose(a.std(axis=0), std, rtol=0.06)
    plant.reset(np.zeros(7), np.zeros(7), np.random.default_rng(3))
    np.testing.assert_array_equal(plant.measure(np.zeros(7), np.zeros(7))[0], a[0])


# ---- in the simulation -------------------------------------------------------------------------
def frozen_ideal_recording(robot, q0, qd, steps) -> dict:
    """The ideal simulation's step loop as it was before the plant (mj_step2, mj_step1, the
    stepper's advance; the command straight into MuJoCo's ctrl): the bit-identity oracle."""
    sim = Simulation(robot, SimOptions())
    sim.reset(q0)
    sim._cmd = qd
    sim._data.ctrl[:] = qd
    sim._log.set_latest_command(qd)
    sim.start_recording()
    m, d = sim.model, sim._data
    for _ in range(steps):
        mujoco.mj_step2(m, d)
        mujoco.mj_step1(m, d)
        if sim._stepper.advance():
            sim._log.retire()
    return sim.stop_recording()


def test_the_ideal_plant_is_bit_identical_to_the_plain_loop(robot, q_start):
    qd = np.array([2e-4, -1e-4, 3e-4, 0.01, -0.02, 0.05, -0.03])
    oracle = frozen_ideal_recording(robot, q_start, qd, 2500)  # crosses a log block
    sim = Simulation(robot, SimOptions(plant=None))
    sim.reset(q_start)
    sim.command_velocity(qd)
    rec = sim.run(2.5)
    for name in ("t", "q", "qd", "q_cmd", "tip_pose", "rcm_error", "tip_force_in_base",
                 "sclera_force_in_base", "fbg", "eye_rotation"):
        assert getattr(rec, name).tobytes() == getattr(oracle, name).tobytes(), name
    assert "plant" not in rec.meta["options"]


def step_response(robot, q0, params, seconds=0.1):
    sim = Simulation(robot, SimOptions(plant=params, fbg_noise=False))
    sim.reset(q0)
    sim.command_velocity(np.array([1e-3, 0, 0, 0, 0, 0.2, 0]))
    return sim.run(seconds)


def test_latency_delays_the_simulated_step_response_by_exactly_the_delay(robot, q_start):
    free = step_response(robot, q_start, PlantParams())
    late = step_response(robot, q_start, PlantParams(latency=0.004))
    np.testing.assert_allclose(late.q[4:, :5], free.q[:-4, :5], rtol=0, atol=1e-12)
    np.testing.assert_allclose(late.q[:5, 0], q_start[0], rtol=0, atol=1e-15)
    np.testing.assert_allclose(late.q[4:, 5], free.q[:-4, 5], rtol=0, atol=1e-9)
    np.testing.assert_array_equal(late.q_cmd, free.q_cmd)  # the log shows the command


def test_the_state_is_measured_late_quantised_and_at_the_motors(robot, q_start, realistic):
    from dataclasses import replace
    params = PlantParams(measurement_delay=0.003, encoders=realistic.encoders,
                         snake=replace(realistic.snake, compensate=False))
    sim = Simulation(robot, SimOptions(plant=params, fbg_noise=False))
    sim.reset(q_start)
    sim.command_velocity(np.array([1e-3, 0, 0, 0, 0, 0.3, 0]))
    rec = sim.run(0.05)
    s = sim.state()
    count = np.array(realistic.encoders.steps)
    assert np.all(np.abs(s.q[:5] - rec.q[-4, :5]) <= 0.5 * count[:5] * (1 + 1e-9))
    # the snake's motor ran ahead of its bend: backlash and hysteresis
    assert s.q[5] - rec.q[-4, 5] > 0.5 * realistic.snake.backlash
    np.testing.assert_allclose(s.tip_pose, robot.forward(s.q), atol=1e-15)


def test_a_realistic_run_is_finite_and_repeatable(robot, q_start, realistic):
    def run():
        sim = Simulation(robot, SimOptions(plant=realistic))
        sim.reset(q_start)
        qd = np.array([2e-4, -1e-4, 3e-4, 0.01, -0.02, 0.05, -0.03])
        return sim.run(0.3, controller=lambda s: qd)
    a, b = run(), run()
    assert np.all(np.isfinite(a.q))
    assert a.q.tobytes() == b.q.tobytes()
    assert a.meta["options"]["plant"]["latency"] == realistic.latency


def test_a_plant_with_everything_off_shows_the_controller_the_ideal_state(robot, q_start):
    """Pass-through: the same recording and the same state as the ideal plant (to round-off
    in the snake's rate), so every difference in the one-at-a-time table is the imperfection."""
    def controller(s):
        return np.array([2e-4, -1e-4, 3e-4, 0.01, -0.02, 0.05, -0.03]) * np.cos(5 * s.t)
    states, recs = [], []
    for plant in (None, PlantParams()):
        sim = Simulation(robot, SimOptions(plant=plant, control_rate=1000.0))
        sim.reset(q_start)
        recs.append(sim.run(0.3, controller=controller))
        states.append(sim.state())
    np.testing.assert_allclose(recs[1].q, recs[0].q, rtol=0, atol=1e-15)
    np.testing.assert_allclose(states[1].q, states[0].q, rtol=0, atol=1e-15)
    np.testing.assert_allclose(states[1].tip_pose, states[0].tip_pose, rtol=0, atol=1e-15)
