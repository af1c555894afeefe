"""The snake's cables: backlash + Prandtl–Ishlinskii hysteresis, its identification, and the
inverse-model compensator."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sheris.sim import SimOptions, Simulation
from sheris.sim import plant_params
from sheris.sim.plant_params import PlantParams, SnakeActuation
from sheris.sim.plant_snake import Hysteresis, SnakeCompensator, identify

MODEL = SnakeActuation(backlash=0.005, linear_weight=0.85, thresholds=(0.005, 0.015, 0.03),
                       weights=(0.05, 0.05, 0.05))
#: Identification tolerance (rad for the backlash, absolute for the weights), from 1e-4 rad
#: (0.006 deg) of bend noise on a 20 s excitation.
BACKLASH_TOL = 3e-4
WEIGHT_TOL = 0.01

paths = st.lists(st.floats(-0.7, 0.7), min_size=2, max_size=40)


@given(paths)
@settings(max_examples=80, deadline=None)
def test_the_bend_stays_in_the_models_band(motor):
    h = Hysteresis(MODEL, channels=1)
    gain = MODEL.linear_weight + sum(MODEL.weights)
    band = gain * MODEL.backlash + sum(w * r for w, r in zip(MODEL.weights, MODEL.thresholds))
    bend = h.run(np.array(motor)[:, None])[:, 0]
    assert np.all(np.abs(bend - gain * np.array(motor)) <= band + 1e-12)


@given(paths, st.integers(1, 6))
@settings(max_examples=60, deadline=None)
def test_the_loop_is_rate_independent(motor, refine):
    """The same path at any speed (samples in between, samples repeated) gives the same bend
    at the path's points."""
    motor = np.array(motor)
    fine = [motor[0]]
    for a, b in zip(motor[:-1], motor[1:]):
        fine += list(np.linspace(a, b, refine + 1)[1:]) + [b] * refine
    coarse = Hysteresis(MODEL, channels=1).run(motor[:, None])[:, 0]
    dense = Hysteresis(MODEL, channels=1).run(np.array(fine)[:, None])[:, 0]
    at_points = dense[[0] + [(2 * refine) * k for k in range(1, len(motor))]]
    np.testing.assert_allclose(at_points, coarse, atol=1e-12)


def test_backlash_is_a_dead_band():
    h = Hysteresis(SnakeActuation(backlash=0.01, linear_weight=1.0, thresholds=(0.1,),
                                  weights=(0.0,)), channels=1)
    out = h.run(np.array([[0.0], [0.009], [0.02], [0.011], [0.0], [-0.005], [-0.02]]))[:, 0]
    np.testing.assert_allclose(out, [0.0, 0.0, 0.01, 0.01, 0.01, 0.005, -0.01], atol=1e-15)


@given(paths, st.floats(-0.8, 0.8), st.floats(-0.8, 0.8))
@settings(max_examples=80, deadline=None)
def test_the_inverse_reaches_the_target_bend(motor, yaw, pitch):
    h = Hysteresis(MODEL)
    h.run(np.column_stack([motor, motor[::-1]]))
    now = np.array([motor[-1], motor[0]])
    target = np.array([yaw, pitch])
    m = h.inverse(target, now)
    np.testing.assert_allclose(h.update(m), target, atol=1e-12)


def excitation(seconds=20.0, rate=500.0, seed=0) -> np.ndarray:
    """A motor record (N, 2): decaying and growing sweeps in both DoF, with reversals at many
    amplitudes (what identifies every play operator)."""
    t = np.arange(0.0, seconds, 1.0 / rate)
    env = 0.05 + 0.35 * np.abs(np.sin(2 * np.pi * t / seconds))
    return np.column_stack([env * np.sin(2 * np.pi * 0.5 * t),
                            env * np.sin(2 * np.pi * 0.37 * t + 1.0)])


def test_identification_recovers_known_parameters():
    motor = excitation()
    bend = Hysteresis(MODEL).run(motor)
    noisy = bend + 1e-4 * np.random.default_rng(1).standard_normal(bend.shape)
    fit = identify(motor, noisy, MODEL.thresholds)
    assert abs(fit.backlash - MODEL.backlash) <= BACKLASH_TOL, fit
    assert abs(fit.linear_weight - MODEL.linear_weight) <= WEIGHT_TOL, fit
    np.testing.assert_allclose(fit.weights, MODEL.weights, atol=WEIGHT_TOL)
    refit = Hysteresis(fit).run(motor)
    assert np.sqrt(np.mean((refit - bend) ** 2)) < 1e-4


def test_identification_refuses_bad_records():
    with pytest.raises(ValueError, match="bend: expected"):
        identify(np.zeros((20, 2)), np.zeros((19, 2)), (0.01,))
    with pytest.raises(ValueError, match="must be finite"):
        identify(np.full((20, 2), np.nan), np.zeros((20, 2)), (0.01,))


def bend_errors(compensate: bool) -> np.ndarray:
    """Open loop: a desired bend path sent to the motors as is, or through the compensator's
    inverse; the real bend's error (rad) along it."""
    t = np.arange(0.0, 8.0, 1e-3)
    desired = np.column_stack([0.3 * np.sin(2 * np.pi * 0.4 * t) * np.minimum(t, 1.0),
                               0.2 * np.sin(2 * np.pi * 0.25 * t) * np.minimum(t, 1.0)])
    plant, model = Hysteresis(MODEL), Hysteresis(MODEL)
    motor, errors = np.zeros(2), []
    for b in desired:
        motor = model.inverse(b, motor) if compensate else b
        model.update(motor)
        errors.append(plant.update(motor) - b)
    return np.array(errors)


def test_compensation_cuts_the_bend_error():
    raw = np.sqrt(np.mean(bend_errors(False) ** 2))
    compensated = np.sqrt(np.mean(bend_errors(True) ** 2))
    assert raw > 0.004  # the cables' error is real: a few mrad
    assert raw / compensated > 1e6


def run_bend_hold(robot, q_start, compensate: bool) -> float:
    """Closed loop in the simulation: hold the tip's bend at 0.2 rad of yaw with a P law on
    the (seen) snake joint; the real bend's final error (rad)."""
    snake = plant_params.from_robot_params(robot.params).snake
    from dataclasses import replace
    plant = PlantParams(snake=replace(snake, compensate=compensate))
    sim = Simulation(robot, SimOptions(plant=plant, fbg_noise=False))
    sim.reset(q_start)

    def controller(state):
        qd = np.zeros(7)
        qd[5] = np.clip(20.0 * (0.2 - state.q[5]), -1.0, 1.0)
        return qd
    rec = sim.run(1.0, controller=controller)
    return abs(float(rec.q[-1, 5]) - 0.2)


def test_the_compensator_in_the_loop_reaches_the_real_bend(robot, q_start):
    raw = run_bend_hold(robot, q_start, False)
    compensated = run_bend_hold(robot, q_start, True)
    assert raw > 0.004
    assert compensated < raw / 20


def test_the_compensator_respects_the_motor_limits(robot):
    comp = SnakeCompensator(MODEL, robot, 1e-3)
    comp.bend(np.array([robot.upper[5], 0.0]))
    for _ in range(50):
        v = comp.motor_velocity(np.array([1.0, -1.0]), 1e-3)
        assert v[0] <= 1e-12  # at the upper limit: never further
        assert np.all(np.abs(v) <= robot.velocity_limit[5:7] + 1e-12)


def test_the_compensator_crosses_the_backlash_at_the_speed_limit(robot):
    """A reversal: the commanded motor path jumps the dead band (2 * backlash) at the motor's
    speed limit, then follows the bend rate through the model's slope."""
    comp = SnakeCompensator(MODEL, robot, 1e-3)
    comp.bend(np.zeros(2))
    v = [comp.motor_velocity(np.array([0.1, 0.0]), 1e-3)[0] for _ in range(400)]
    assert max(v) == pytest.approx(robot.velocity_limit[5])
    assert v[-1] == pytest.approx(0.1, rel=0.02)  # past every play: large-motion gain 1


#: From a simulated recording the tolerance is wider: MuJoCo's own velocity loop (5 ms lag)
#: delays the real bend behind the cables' model by 5 ms x the bend rate (here <= 0.2 rad/s).
RECORDING_BACKLASH_TOL = 1.5e-3
RECORDING_WEIGHT_TOL = 0.03


def test_identification_from_a_saved_recording(robot, q_start, tmp_path):
    """The issue's workflow: record a snake excitation on the plant, save the .npz, load it,
    fit the cables' model to its motor angles and real bends."""
    from dataclasses import replace as change

    from sheris.sim import Recording

    snake = plant_params.from_robot_params(robot.params).snake
    sim = Simulation(robot, SimOptions(plant=PlantParams(snake=change(snake, compensate=False)),
                                       fbg_noise=False))
    sim.reset(q_start)
    amplitudes = (0.04, 0.08, 0.02, 0.06)

    def controller(state):  # triangle waves of several amplitudes in yaw and pitch
        k = int(state.t / 0.4) % len(amplitudes)
        sign = 1.0 if int(state.t / 0.2) % 2 == 0 else -1.0
        qd = np.zeros(7)
        qd[5] = sign * amplitudes[k] / 0.2
        qd[6] = -sign * amplitudes[(k + 1) % 4] / 0.2
        return qd
    path = sim.run(3.2, controller=controller).save(tmp_path / "snake.npz")
    rec = Recording.load(path)
    assert rec.extra["snake_motor"].shape == (len(rec), 2)
    fit = identify(rec.extra["snake_motor"], rec.q[:, 5:7], snake.thresholds)
    assert abs(fit.backlash - snake.backlash) <= RECORDING_BACKLASH_TOL, fit
    assert abs(fit.linear_weight - snake.linear_weight) <= RECORDING_WEIGHT_TOL, fit
    np.testing.assert_allclose(fit.weights, snake.weights, atol=RECORDING_WEIGHT_TOL)
