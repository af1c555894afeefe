"""The cooperative mode: the admittance law against hand-computed twists, the fixtures under a
pushing hand (the status names the constraint), the sclera-force term's hold on a flagged
estimate, the joystick, the watchdog, and bad configuration values.

The closed-loop tests run on a kinematic plant (q += qd dt, tests/control/plant.py); the
simulated surgeon in MuJoCo is tests/sim/test_cooperative_sim.py.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from sheris.control import Controller
from sheris.control.bodies import TOOL_FRAME
from sheris.control.cooperative import (CooperativeConfig, CooperativeLoop, CooperativeMode,
                                        admittance_twist, dead_band)
from sheris.force import FbgSensor, ForceEstimator, ForceMonitor
from sheris.model.fields import ParameterError
from sheris.sim.handle import HandleReading
from sheris.teleop.session import start_configuration

from .plant import KinematicPlant


class _State:
    """What the loop reads of a state: t, q, qd, tip pose, and FBG shifts."""

    def __init__(self, t, q, tip_pose, fbg):
        self.t, self.q, self.tip_pose, self.fbg_shifts = t, q, tip_pose, fbg
        self.qd = np.zeros(7)


def _reading(t, force_in_handle=(0, 0, 0), torque_in_handle=(0, 0, 0)):
    return HandleReading(t, np.asarray(force_in_handle, float),
                         np.asarray(torque_in_handle, float))


def _wrench_in_handle(robot, q, force_in_eye, torque_in_eye):
    R = robot.link_frames(q)[TOOL_FRAME][:3, :3]
    return R.T @ np.asarray(force_in_eye, float), R.T @ np.asarray(torque_in_eye, float)


def test_admittance_law_equals_the_hand_computed_twist():
    c = CooperativeConfig(force_gain=2e-3, torque_gain=0.5)
    u = np.array([0.0, 0.6, -0.8])
    r = 0.04 * -u                      # the handle 40 mm above the pivot along the shaft
    f = np.array([0.3, 0.2, 0.1])
    tau = np.array([0.001, -0.002, 0.0005])
    v, omega, lateral = admittance_twist(c, f, tau, u, r)
    # by hand: v = g_t (f . u) u; omega = g_r (tau - (tau . u) u)
    fu = 0.3 * 0.0 + 0.2 * 0.6 + 0.1 * -0.8
    assert np.allclose(v, 2e-3 * fu * u, atol=1e-15)
    tu = 0.001 * 0.0 + -0.002 * 0.6 + 0.0005 * -0.8
    assert np.allclose(omega, 0.5 * (tau - tu * u), atol=1e-15)
    # a pure force at the handle pivots the tool: nothing is left to push the RCM sideways
    push = np.array([0.0, 0.8, 0.6]) * 0.25     # across the shaft
    _, omega, lateral = admittance_twist(c, push, np.cross(r, push), u, r)
    assert lateral == pytest.approx(0.0, abs=1e-15)
    assert np.linalg.norm(omega) == pytest.approx(0.5 * 0.25 * 0.04)  # |r x F| g_r
    # the same force with the moment that cancels it about the pivot: a sideways push
    _, omega, lateral = admittance_twist(c, push, np.zeros(3), u, r)
    assert lateral == pytest.approx(2e-3 * 0.25)
    assert np.allclose(omega, 0.0)
    # half and half: the moment explains half the force, the other half pushes sideways
    _, omega, lateral = admittance_twist(c, push, 0.5 * np.cross(r, push), u, r)
    assert lateral == pytest.approx(2e-3 * 0.125)


def test_dead_band_is_continuous_and_zero_inside():
    assert np.all(dead_band(np.array([0.006, 0.008, 0.0]), 0.01) == 0.0)   # |v| = 0.01
    out = dead_band(np.array([0.03, 0.04, 0.0]), 0.01)                      # |v| = 0.05
    assert np.allclose(out, [0.024, 0.032, 0.0])
    just = dead_band(np.array([0.0, 0.0, 0.0100001]), 0.01)
    assert 0.0 < just[2] < 1e-6


@pytest.mark.parametrize("field, value", [
    ("force_gain", -1e-3), ("torque_gain", 0.0), ("cutoff", float("nan")),
    ("cutoff", 600.0), ("sclera_bound", -0.06), ("max_pivot_offset", 5e-3),
    ("force_every", 0), ("adaptive", "yes"), ("force_dead_band", -0.1),
])
def test_bad_configuration_values_are_refused_naming_field_and_value(field, value):
    with pytest.raises(ParameterError) as info:
        CooperativeConfig(**{field: value})
    assert info.value.field == field
    assert repr(value) in str(info.value) or str(value) in str(info.value)


def test_bad_table_values_name_their_path():
    with pytest.raises(ParameterError, match=r"cooperative\.cutoff.*600"):
        CooperativeConfig.from_dict({"cutoff": 600.0})
    with pytest.raises(ParameterError, match=r"cooperative\.force_gian"):
        CooperativeConfig.from_dict({"force_gian": 1e-3})
    with pytest.raises(ParameterError, match="warning_fraction"):
        CooperativeConfig.from_dict({"caution_fraction": 0.9, "warning_fraction": 0.8})
    assert CooperativeConfig.from_dict({"sclera_bound": 0.1}).sclera_bound == 0.1


def _loop(robot, q0, config, monitor=None):
    mode = CooperativeMode(robot, config, monitor=monitor)
    return CooperativeLoop(Controller(robot), mode), mode, KinematicPlant(robot, q0)


def _run(robot, loop, mode, plant, cycles, wrench, joystick=(0.0, 0.0), fbg=None):
    """Drive the plant with a constant hand wrench (in E, torque about the tool frame's
    origin); returns the states' q and the statuses."""
    qs, statuses = [], []
    for _ in range(cycles):
        s = plant.state()
        f, tau = _wrench_in_handle(robot, s.q, *wrench)
        mode.set_inputs(_reading(s.t, f, tau), joystick)
        qd = loop(_State(s.t, s.q, s.tip_pose, np.zeros(9) if fbg is None else fbg))
        plant.step(qd)
        qs.append(plant.q.copy())
        statuses.append(mode.status)
    return np.array(qs), statuses


@pytest.fixture(scope="module")
def q0(robot):
    return start_configuration(robot)


def test_a_push_along_the_shaft_moves_the_tip_at_the_gain(robot, q0):
    c = CooperativeConfig(adaptive=False, force_dead_band=0.0, cutoff=20.0)
    loop, mode, plant = _loop(robot, q0, c)
    u = robot.link_frames(q0)[TOOL_FRAME][:3, 2]
    force = 0.5 * u  # 0.5 N along the shaft, toward the tip: 0.75 mm/s
    qs, _ = _run(robot, loop, mode, plant, 400, (force, np.zeros(3)))
    tips = robot.forward_batch(qs)[:, :3, 3]
    speed = np.linalg.norm(tips[-1] - tips[-101]) / 0.1
    assert speed == pytest.approx(c.force_gain * 0.5, rel=0.02)
    along = (tips[-1] - tips[-101]) @ u / np.linalg.norm(tips[-1] - tips[-101])
    assert along > 0.999


def test_a_sideways_push_is_held_by_the_rcm_and_named(robot, q0):
    """A hand translating the tool sideways (a force across the shaft with no moment about the
    port) would push the shaft out of the RCM: the RCM holds, the status says rcm."""
    c = CooperativeConfig(adaptive=False)
    loop, mode, plant = _loop(robot, q0, c)
    frames = robot.link_frames(q0)
    u, handle = frames[TOOL_FRAME][:3, 2], frames[TOOL_FRAME][:3, 3]
    side = np.cross(u, [0.0, 0.0, 1.0])
    side = 0.5 * side / np.linalg.norm(side)
    trocar = robot.eye.instrument_trocar_in_base
    torque = np.cross(trocar - handle, side)  # about the handle: no moment about the port
    qs, statuses = _run(robot, loop, mode, plant, 300, (side, torque))
    e = np.array([np.linalg.norm(robot.rcm_error_vector(q)[0]) for q in qs])
    assert e.max() <= Controller(robot).config.rcm_tolerance
    assert all("rcm" in s.resisting for s in statuses[50:])
    tips = robot.forward_batch(qs)[:, :3, 3]
    assert np.linalg.norm(tips[-1] - tips[0]) < 5e-6  # nothing to pivot: the tool stays


def test_the_lens_holds_against_a_hand_pushing_toward_it(robot):
    """The hand pivots the tool toward the lens: the lens rows stop it at their clearance,
    the status names lens, and no cycle enters the clearance."""
    from sheris.evaluation.metrics import keepout_series

    centre = robot.eye.centre_in_base
    start = np.array([0.0, 0.0, 0.001])        # 0.75 mm from the lens's clearance
    trocar = np.asarray(robot.eye.instrument_trocar_in_base) - centre
    q0 = start_configuration(robot, position_in_eye=start,
                             direction_in_eye=(start - trocar) / np.linalg.norm(start - trocar))
    c = CooperativeConfig(adaptive=False, max_tip_speed=3e-3)
    loop, mode, plant = _loop(robot, q0, c)
    lens = np.array(robot.eye.lens_centre_in_base)
    states = []
    for _ in range(1200):
        s = plant.state()
        frames = robot.link_frames(s.q)
        handle, u = frames[TOOL_FRAME][:3, 3], frames[TOOL_FRAME][:3, 2]
        trocar = robot.eye.instrument_trocar_in_base
        tip = s.tip_pose[:3, 3]
        toward = (lens - tip) / np.linalg.norm(lens - tip)
        # the moment about the port that turns the tip toward the lens, from a handle force
        omega = np.cross(tip - trocar, toward)
        tau_port = 0.1 * omega / np.linalg.norm(omega)
        r = handle - trocar
        force = np.cross(tau_port, r) / (r @ r)   # a pure handle force with that moment
        f, tau = _wrench_in_handle(robot, s.q, force, np.zeros(3))
        mode.set_inputs(_reading(s.t, f, tau))
        plant.step(loop(_State(s.t, s.q, s.tip_pose, np.zeros(9))))
        states.append((plant.q.copy(), mode.status))
    qs = np.array([q for q, _ in states])
    _, gap, _ = keepout_series(robot, qs)
    clearance = loop.controller.config.lens_clearance
    assert keepout_series(robot, q0[None])[1][0] > clearance + 0.4e-3   # it starts well clear
    assert gap.min() >= clearance - 1e-9
    assert gap.min() < clearance + 20e-6          # it did reach the lens
    assert "lens" in states[-1][1].resisting
    # it may slide along the lens (the hand's push has a tangential part), never into it


def test_joystick_turns_the_snake_at_its_rate(robot, q0):
    c = CooperativeConfig(adaptive=False, joystick_rate=0.2)
    loop, mode, plant = _loop(robot, q0, c)
    qs, _ = _run(robot, loop, mode, plant, 300, (np.zeros(3), np.zeros(3)), joystick=(1.0, -0.5))
    rates = (qs[-1, 5:7] - qs[-101, 5:7]) / 0.1
    assert rates == pytest.approx([0.2, -0.1], rel=0.05, abs=2e-3)


def test_a_silent_handle_holds_and_says_why(robot, q0):
    c = CooperativeConfig(adaptive=False)
    loop, mode, plant = _loop(robot, q0, c)
    u = robot.link_frames(q0)[TOOL_FRAME][:3, 2]
    _run(robot, loop, mode, plant, 100, (0.5 * u, np.zeros(3)))
    stale = mode.reading
    moved = []
    for _ in range(200):
        s = plant.state()
        mode.set_inputs(stale)         # the same old reading: the sensor went quiet
        qd = loop(_State(s.t, s.q, s.tip_pose, np.zeros(9)))
        plant.step(qd)
        moved.append(np.linalg.norm(qd[:3]))
    assert "handle silent" in mode.status.reason
    assert max(moved[-100:]) < 1e-6
    with pytest.raises(ValueError, match="joystick"):
        mode.set_inputs(stale, (2.0, 0.0))


def _sclera_shifts(robot, q, force_in_base, rng):
    sensor = FbgSensor.from_robot(robot)
    return sensor.wavelength_shifts(q, np.zeros(3), force_in_base, noise=True, rng=rng)


def test_the_sclera_term_moves_the_pivot_along_the_force_then_holds_on_a_fault(robot, q0):
    """Above the caution level the pivot follows the sclera force; a grating that dies is
    flagged by the monitor, and from then on the offset holds and the status says why."""
    c = CooperativeConfig(adaptive=True, sclera_bound=0.06)
    monitor = ForceMonitor(ForceEstimator.from_robot(robot), sample_period=0.01)
    mode = CooperativeMode(robot, c, monitor=monitor)
    loop = CooperativeLoop(Controller(robot), mode)
    plant = KinematicPlant(robot, q0)
    rng = np.random.default_rng(3)
    u = robot.link_frames(q0)[TOOL_FRAME][:3, 2]
    f = np.cross(u, [1.0, 0.0, 0.0])
    f = 0.07 * f / np.linalg.norm(f)        # 70 mN across the shaft: above the bound
    offsets, actions = [], []
    for k in range(1200):
        s = plant.state()
        shifts = _sclera_shifts(robot, s.q, f, rng)
        if k >= 600:
            shifts = shifts.copy()
            shifts[4] = 0.0                  # grating 4 dies
        mode.set_inputs(_reading(s.t))
        plant.step(loop(_State(s.t, s.q, s.tip_pose, shifts)))
        offsets.append(mode.pivot_offset.copy())
        actions.append(mode.status.action)
    offsets = np.array(offsets)
    assert actions[550] == "yield"
    moved = offsets[590] - offsets[100]
    assert np.linalg.norm(moved) > 1e-5
    assert moved @ f / (np.linalg.norm(moved) * 0.07) > 0.99     # along the force
    assert actions[-1] == "hold"
    assert np.array_equal(offsets[-1], offsets[700])             # held from the flag on
    assert "GRATING_FAULT" in mode.status.reason or "DEAD" in mode.status.reason
    assert mode.status.level == "over" and mode.status.cue == 3


def test_warning_levels_follow_the_bound(robot, q0):
    c = CooperativeConfig(sclera_bound=0.1, force_filter=0.05)
    levels = {}
    for force in (0.02, 0.06, 0.09, 0.12):
        monitor = ForceMonitor(ForceEstimator.from_robot(robot), sample_period=0.01)
        mode = CooperativeMode(robot, c, monitor=monitor)
        loop = CooperativeLoop(Controller(robot), mode)
        plant = KinematicPlant(robot, q0)
        u = robot.link_frames(q0)[TOOL_FRAME][:3, 2]
        f = np.cross(u, [0.0, 1.0, 0.0])
        f = force * f / np.linalg.norm(f)
        sensor = FbgSensor.from_robot(robot)
        rng = np.random.default_rng(5)
        for _ in range(150):
            s = plant.state()
            mode.set_inputs(_reading(s.t))
            shifts = sensor.wavelength_shifts(s.q, np.zeros(3), f, noise=True, rng=rng)
            plant.step(loop(_State(s.t, s.q, s.tip_pose, shifts)))
        levels[force] = (mode.status.level, mode.status.cue)
        assert mode.status.sclera_force == pytest.approx(force, rel=0.05)
    assert levels == {0.02: ("ok", 0), 0.06: ("caution", 1), 0.09: ("warning", 2),
                      0.12: ("over", 3)}
    assert math.isfinite(levels[0.02][1])


def test_the_core_pivot_offset_equals_a_robot_whose_trocar_is_moved(robot, reference_text):
    """The RCM rows with ``rcm_offset`` d equal those of a robot whose trocar (and so its eye)
    is moved by d: an oracle that does not use the offset code."""
    from sheris import Robot
    from sheris.control import TipTarget
    from sheris.model.params import loads

    d = np.array([3e-4, -2e-4, 1e-4])
    old = "instrument_trocar_in_base = [0.0, 0.0, -0.065]"
    assert old in reference_text
    moved = Robot(loads(reference_text.replace(
        old, f"instrument_trocar_in_base = [{float(d[0])!r}, {float(d[1])!r}, {float(-0.065 + d[2])!r}]")))
    rng = np.random.default_rng(11)
    a, b = Controller(robot), Controller(moved)
    da, db = a.new_data(), b.new_data()
    da.workspace.rcm_offset = d
    q0 = start_configuration(robot)
    for _ in range(20):
        q = q0 + rng.normal(0, [2e-4, 2e-4, 2e-4, 0.01, 0.01, 0.1, 0.1])
        target = TipTarget.make(robot.forward(q)[:3, 3] - robot.eye.centre_in_base)
        _, ca, _, _ = a.build(da, q, target)
        _, cb, _, _ = b.build(db, q, target)
        assert ca.rcm_error == pytest.approx(cb.rcm_error, abs=1e-15)
        assert np.allclose(da.workspace.A[:8], db.workspace.A[:8], atol=1e-12)
        assert np.allclose(da.workspace.b[:8], db.workspace.b[:8], atol=1e-12)
