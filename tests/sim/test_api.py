"""The stepping API: run with a controller, real-time pacing, and every bad input."""

from __future__ import annotations

import time

import numpy as np
import pytest

from sheris import ParameterError
from sheris.sim import SimOptions, SimState, Simulation
from sheris.sim.scripted import CircleController


@pytest.fixture()
def sim(robot, q_start):
    s = Simulation(robot)
    s.reset(q_start)
    return s


def test_state_is_frozen_and_read_only(sim):
    s = sim.state()
    assert isinstance(s, SimState) and s.t == 0.0
    with pytest.raises(AttributeError):
        s.t = 1.0
    for name in ("q", "qd", "q_cmd", "tip_pose", "tip_force_in_base", "sclera_force_in_base",
                 "fbg_shifts", "eye_rotation"):
        with pytest.raises(ValueError):
            getattr(s, name)[0] = 1.0
    assert s.q.shape == (7,) and s.tip_pose.shape == (4, 4) and s.fbg_shifts.shape == (9,)


def test_controller_is_called_at_the_control_rate(robot, q_start):
    sim = Simulation(robot, SimOptions(control_rate=200.0))
    sim.reset(q_start)
    times = []

    def controller(state):
        times.append(state.t)
        return np.zeros(7)

    rec = sim.run(0.1, controller)
    np.testing.assert_allclose(times, np.arange(20) * 0.005, atol=1e-12)
    assert len(rec) == 101 and rec.t[-1] == pytest.approx(0.1)
    assert sim.time == pytest.approx(0.1)


def test_scripted_circle_through_the_rcm(robot, q_start):
    """The demo controller: the tip follows its circle closely (within the speed limits:
    the stages move ~5x the tip's speed about the trocar), the shaft stays on the trocar,
    so the sclera barely pushes."""
    sim = Simulation(robot, SimOptions(control_rate=100.0))
    sim.reset(q_start)
    controller = CircleController(robot, robot.forward(q_start)[:3, 3], radius=0.001, period=4.0)
    rec = sim.run(4.0, controller)
    reference = np.array([controller.reference(t)[0] for t in rec.t])
    error = np.linalg.norm(rec.tip_pose[:, :3, 3] - reference, axis=1)
    assert error.max() < 1e-4 and np.sqrt(np.mean(error ** 2)) < 5e-5
    assert rec.rcm_error.max() < 1e-5
    assert np.linalg.norm(rec.sclera_force_in_base, axis=1).max() < 150.0 * 1e-5 + 1e-6
    travelled = np.linalg.norm(np.diff(rec.tip_pose[:, :3, 3], axis=0), axis=1).sum()
    assert travelled == pytest.approx(2 * np.pi * 0.001, rel=0.1)


def test_on_frame_is_called_at_the_frame_rate(sim):
    calls = []
    sim.run(0.2, on_frame=lambda s: calls.append(s.time), frame_rate=25.0, record=False)
    np.testing.assert_allclose(calls, np.arange(6) * 0.04, atol=1e-12)


def test_frames_keep_the_time_base_when_the_period_is_not_whole_steps(sim):
    """30 Hz on 1 ms steps: frame k at the step nearest k / 30 s, so a run of 1 s gives 31
    frames ending at 1 s (not frames every 33 ms, drifting 1 % behind the video's clock)."""
    calls = []
    sim.run(1.0, on_frame=lambda s: calls.append(s.time), frame_rate=30.0, record=False)
    assert len(calls) == 31
    assert np.abs(np.array(calls) - np.arange(31) / 30.0).max() <= 0.5e-3 + 1e-12
    assert calls[-1] == pytest.approx(1.0)


def test_realtime_pacing_follows_the_wall_clock(robot, q_start):
    sim = Simulation(robot, SimOptions(realtime=True))
    sim.reset(q_start)
    start = time.perf_counter()
    sim.run(0.2, record=False)
    assert time.perf_counter() - start >= 0.19


@pytest.mark.parametrize("q0, field", [
    ([0.0] * 6, "q0"), ([0.0] * 6 + [float("nan")], "q0"),
    ([0.06] + [0.0] * 6, r"q0\[0\] \(sher_x\)"),
    ([0.0] * 6 + [0.9], r"q0\[6\] \(snake_pitch\)"), ("abc", "q0")])
def test_reset_rejects_bad_joints(sim, q0, field):
    with pytest.raises(ValueError, match=field):
        sim.reset(q0)


def test_velocity_commands_are_checked_never_clamped(sim, robot):
    for qd, field in (([0.0] * 6 + [1.5], r"qd\[6\] \(snake_pitch\)"),
                      ([-0.011] + [0.0] * 6, r"qd\[0\] \(sher_x\)"),
                      ([0.0] * 3 + [float("inf")] + [0.0] * 3, "qd"), ([0.0] * 8, "qd")):
        with pytest.raises(ValueError, match=field):
            sim.command_velocity(qd)
    assert np.array_equal(sim.state().q_cmd, np.zeros(7))  # the bad commands left no trace
    sim.command_velocity(robot.velocity_limit)  # exactly at the limits is allowed
    assert np.array_equal(sim.data.ctrl, robot.velocity_limit)


def test_bad_run_and_step_arguments(sim):
    for bad in (-1, 1.5, True, "3"):
        with pytest.raises(ValueError, match="n:"):
            sim.step(bad)
    for bad in (-0.1, float("nan"), 0.0015, "1"):
        with pytest.raises(ValueError, match="duration"):
            sim.run(bad)
    with pytest.raises(ValueError, match="controller"):
        sim.run(0.01, controller=3)
    with pytest.raises(ValueError, match=r"qd\[0\]"):
        sim.run(0.01, controller=lambda s: np.full(7, 100.0))
    with pytest.raises(ValueError, match="frame_rate"):
        sim.run(0.01, on_frame=lambda s: None, frame_rate=0.0)
    with pytest.raises(ValueError, match="robot"):
        Simulation("robot")
    with pytest.raises(ValueError, match="options"):
        Simulation(sim.robot, {"timestep": 1e-3})


@pytest.mark.parametrize("kwargs, field", [
    ({"timestep": 0.0}, "SimOptions.timestep"), ({"timestep": 0.05}, "SimOptions.timestep"),
    ({"sclera_stiffness": -1.0}, "SimOptions.sclera_stiffness"),
    ({"retina_stiffness": float("nan")}, "SimOptions.retina_stiffness"),
    ({"sensor_rate": 300.0}, "SimOptions.sensor_rate"),
    ({"sensor_rate": 2000.0}, "SimOptions.sensor_rate"),
    ({"control_rate": 0.0}, "SimOptions.control_rate"),
    ({"control_rate": 700.0}, "SimOptions.control_rate"),
    ({"seed": -1}, "SimOptions.seed"), ({"seed": 1.5}, "SimOptions.seed"),
    ({"eye_rotation": 1}, "SimOptions.eye_rotation"),
    ({"snake_model": "rigid"}, "SimOptions.snake_model"),
    ({"actuator_lag": 0.0}, "SimOptions.actuator_lag"),
    ({"eye_stiffness": 0.0}, "SimOptions.eye_stiffness"),
    ({"trocar_radius": 0.0}, "SimOptions.trocar_radius"),
    ({"trocar_radius": float("inf")}, "SimOptions.trocar_radius"),
    ({"temperature_change": "hot"}, "SimOptions.temperature_change")])
def test_options_name_the_bad_field(kwargs, field):
    with pytest.raises(ParameterError, match=field.replace(".", r"\.")):
        SimOptions(**kwargs)


def test_circle_controller_checks_its_arguments(robot, q_start):
    tip = robot.forward(q_start)[:3, 3]
    for kwargs, field in (({"start_tip": tip[:2]}, "start_tip"),
                          ({"start_tip": [0.0, float("nan"), 0.0]}, "start_tip"),
                          ({"radius": -0.001}, "radius"), ({"period": True}, "period"),
                          ({"gain": float("inf")}, "gain"), ({"rcm_gain": 0.0}, "rcm_gain")):
        with pytest.raises(ValueError, match=field):
            CircleController(robot, **{"start_tip": tip, **kwargs})


def test_a_packed_state_is_the_state_built_field_by_field(sim):
    """``SimState.packed`` (one block, what ``state()`` makes every cycle) against the field by
    field constructor: the same values, read-only, and not changed by later steps."""
    sim.command_velocity(0.5 * sim.robot.velocity_limit)
    sim.step(3)
    s = sim.state()
    fields = ("q", "qd", "q_cmd", "tip_pose", "tip_force_in_base", "sclera_force_in_base",
              "eye_rotation")
    ref = SimState(s.t, *(np.array(getattr(s, k)) for k in fields[:4]), s.rcm_error,
                   *(np.array(getattr(s, k)) for k in fields[4:6]), np.array(s.fbg_shifts),
                   np.array(s.eye_rotation))
    kept = {k: np.array(getattr(s, k)) for k in fields}
    sim.step(5)
    for k in fields:
        a = getattr(s, k)
        assert np.array_equal(a, getattr(ref, k)) and np.array_equal(a, kept[k]), k
        assert a.dtype == np.float64 and not a.flags.writeable, k
        with pytest.raises(ValueError):
            a.setflags(write=True)  # a view of the read-only block cannot be made writable
    assert s.q_cmd.tolist() == (0.5 * sim.robot.velocity_limit).tolist()
    assert s.t == ref.t and s.rcm_error == ref.rcm_error
    now, st = sim.state(), sim._stepper  # the stepper's outputs read afresh: the same
    for name, fresh in (("tip_pose", st.tip_pose), ("tip_force_in_base", st.tip_force),
                        ("sclera_force_in_base", st.sclera_force)):
        assert np.array_equal(getattr(now, name), fresh), name
    assert not np.array_equal(now.tip_pose, s.tip_pose)  # it moved since s


def test_a_command_at_the_speed_limit_is_taken_beyond_it_refused(sim):
    vmax = sim.robot.velocity_limit
    sim.command_velocity(-vmax)
    for i in range(7):
        qd = np.zeros(7)
        qd[i] = vmax[i] * 1.001
        with pytest.raises(ValueError, match=rf"qd\[{i}\] \({sim.robot.joint_names[i]}\): "
                                             "beyond the speed limit"):
            sim.command_velocity(qd)
    assert sim.state().q_cmd.tolist() == (-vmax).tolist()
