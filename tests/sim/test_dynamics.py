"""Joint motion under velocity commands: the first-order lag of the velocity loops, joint
limits, the coupling of the virtual snake joints, the simulated tip pose."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sheris.sim import SimOptions, Simulation

LAG = 0.005


@pytest.fixture(scope="module")
def outside_q(robot):
    """The tool above the trocar (not in the eye): no tissue force loads the joints."""
    q = np.zeros(7)
    assert robot.forward(q)[2, 3] > robot.eye.instrument_trocar_in_base[2]
    return q


def _implicit_euler_lag(v, lag, h, n):
    """A first-order lag ``lag * dqd/dt = v - qd`` from rest, stepped by implicit Euler (as
    MuJoCo's implicitfast integrates a velocity actuator), position by ``q += h * qd``."""
    a = 1.0 / (1.0 + h / lag)
    k = np.arange(n + 1)[:, None]
    qd = v * (1.0 - a ** k)
    q = np.concatenate([np.zeros((1, len(v))), h * np.cumsum(qd[1:], axis=0)])
    return q, qd


@pytest.mark.parametrize("snake_model", ["kinematic", "coupled"])
def test_velocity_command_is_followed_within_the_actuator_lag(robot, outside_q, snake_model):
    """A command step v from rest: qd follows the first-order lag v (1 - exp(-t / lag)) (to
    the 1 ms step's discretisation), and q trails the commanded ramp by v * lag."""
    sim = Simulation(robot, SimOptions(actuator_lag=LAG, snake_model=snake_model))
    sim.reset(outside_q)
    v = 0.5 * robot.velocity_limit * np.array([1, -1, 1, -1, 1, -1, 1])
    sim.command_velocity(v)
    rec = sim.run(0.1)
    q_ie, qd_ie = _implicit_euler_lag(v, LAG, 1e-3, len(rec) - 1)
    # The link masses add < 0.1 % to the armature that sets the lag.
    np.testing.assert_allclose(rec.qd, qd_ie, rtol=1e-3, atol=1e-12)
    np.testing.assert_allclose(rec.q - outside_q, q_ie, rtol=1e-3, atol=1e-12)
    # The continuous lag: the discretisation (h / lag = 0.2) departs from it by < 5 % of v.
    t = rec.t[:, None]
    assert np.all(np.abs(rec.qd - v * (1.0 - np.exp(-t / LAG))) <= 0.05 * np.abs(v))
    np.testing.assert_allclose(rec.qd[-1], v, rtol=1e-6)
    late = rec.t > 10 * LAG
    np.testing.assert_allclose((rec.q - outside_q)[late], v * (t[late] - LAG), rtol=1e-3)
    np.testing.assert_array_equal(rec.q_cmd, np.broadcast_to(v, rec.q_cmd.shape))


def test_lag_option_sets_the_time_constant(robot, outside_q):
    """At t = lag the speed has covered 1 - 1/e of the step (to the discretisation: 1 ms
    steps on a 20 ms lag depart from it by < 1 %)."""
    lag = 0.02
    sim = Simulation(robot, SimOptions(actuator_lag=lag))
    sim.reset(outside_q)
    v = robot.velocity_limit * 0.5
    sim.command_velocity(v)
    sim.step(round(lag / 1e-3))
    np.testing.assert_allclose(sim.state().qd / v, 1.0 - math.exp(-1.0), atol=0.01)


@pytest.mark.parametrize("side", ["upper", "lower"])
def test_joint_limits_hold(robot, side):
    """Driven at full speed into its limits, every joint stops there: the stiff limit
    constraint lets it overshoot by at most its speed x 1.2 ms on impact and holds it within
    1e-6 of the limit (m or rad) afterwards."""
    sim = Simulation(robot)
    span = robot.upper - robot.lower
    sign = 1.0 if side == "upper" else -1.0
    limit = robot.upper if side == "upper" else robot.lower
    sim.reset(limit - sign * 0.01 * span)
    sim.command_velocity(sign * robot.velocity_limit)
    rec = sim.run(0.5)
    overshoot = sign * (rec.q - limit)
    assert np.all(overshoot.max(axis=0) <= 1.2e-3 * robot.velocity_limit)
    np.testing.assert_allclose(rec.q[-100:], np.broadcast_to(limit, (100, 7)), atol=1e-6)
    assert np.all(np.abs(rec.qd[-100:]) < 1e-6)


def _coupling_error(sim, q) -> float:
    expected = np.tile(np.repeat(q[5:7], 2), 6) / 12.0  # yaw, yaw, pitch, pitch, ...
    return float(np.abs(sim.virtual_joint_angles() - expected).max())


def test_virtual_joints_stay_coupled_during_fast_snake_motion(robot, q_start):
    """Default (kinematic) model: every virtual joint = its DoF / 12 to 1e-6 rad (in fact to
    rounding), measured from the simulated bodies, while yaw and pitch sweep at full speed."""
    sim = Simulation(robot)
    sim.reset(q_start)
    sim.command_velocity(np.array([0.002, 0, 0, 0.1, 0, 1.0, -1.0]))
    worst = 0.0
    for _ in range(30):
        sim.step(10)
        worst = max(worst, _coupling_error(sim, sim.state().q))
    assert worst <= 1e-6
    assert abs(sim.state().q[5]) > 0.25  # it did bend


def test_coupled_baseline_holds_its_virtual_joints_at_rest(robot, q_start):
    """Coupled (baseline) model: the equality constraints hold the 24 hinges within 1e-6 rad
    at rest and within 1e-5 rad at full snake speed (their softness: see docs)."""
    sim = Simulation(robot, SimOptions(snake_model="coupled"))
    q0 = q_start.copy()
    q0[5:7] = (0.3, -0.2)
    sim.reset(q0)
    rest = max(_coupling_error(sim, sim.state().q) for _ in range(50) if sim.step(2) is None)
    assert rest <= 1e-6
    sim.command_velocity(np.array([0, 0, 0, 0, 0, 1.0, -1.0]))
    moving = max(_coupling_error(sim, sim.state().q) for _ in range(40) if sim.step(5) is None)
    assert moving <= 1e-5


@pytest.mark.parametrize("snake_model", ["kinematic", "coupled"])
def test_simulated_tip_pose_equals_the_kinematics_core(robot, q_start, snake_model):
    """The tip pose in the state (MuJoCo's tip for the coupled model, the mocap tip body for
    the kinematic one) equals Robot.forward at the simulated joints while everything moves."""
    sim = Simulation(robot, SimOptions(snake_model=snake_model))
    sim.reset(q_start)
    sim.command_velocity(np.array([0.003, -0.002, 0.001, 0.1, -0.1, 0.5, 0.3]))
    m = sim.model
    # Exact for the kinematic model; the coupled chain's soft constraints lag in motion.
    tol_p, tol_R = (1e-12, 1e-12) if snake_model == "kinematic" else (1e-7, 1e-5)
    for _ in range(10):
        sim.step(20)
        s = sim.state()
        expected = robot.forward(s.q)
        np.testing.assert_allclose(s.tip_pose[:3, 3], expected[:3, 3], atol=tol_p)
        np.testing.assert_allclose(s.tip_pose[:3, :3], expected[:3, :3], atol=tol_R)
        d = sim.data  # the scene's tip body
        tip = m.body("tip").id
        np.testing.assert_allclose(d.xpos[tip], s.tip_pose[:3, 3], atol=1e-15)
        np.testing.assert_allclose(d.xmat[tip].reshape(3, 3), s.tip_pose[:3, :3], atol=1e-15)
