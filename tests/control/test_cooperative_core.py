"""The C++ core of the cooperative mode against its Python reference (ReferenceCore), 1e-12.

Step by step on random and adversarial inputs (hypothesis, derandomised: a fixed seed): the
admittance's tip target and code, the hold, the FBG mean, the sclera term's pivot offset, the
active constraint groups; non-finite wrenches and poses, joints that are not 7 finite numbers,
dead-band edges, the joystick. Then the whole mode on both cores in the loop, fed the same
states, with flagged and unobservable estimates injected: the same targets (1e-12), commands
and statuses.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from sheris import _core
from sheris.control import Controller
from sheris.control.bodies import TOOL_FRAME
from sheris.control.cooperative import (CooperativeConfig, CooperativeLoop, CooperativeMode,
                                        core_params)
from sheris.control.cooperative_reference import ReferenceCore
from sheris.force import FbgSensor
from sheris.sim.handle import HandleReading
from sheris.teleop.session import start_configuration

from .plant import KinematicPlant

TOL = 1e-12
SETTINGS = settings(max_examples=60, deadline=None, derandomize=True,
                    suppress_health_check=[HealthCheck.too_slow])


class _State:
    def __init__(self, t, q, tip_pose, fbg):
        self.t, self.q, self.tip_pose, self.fbg_shifts = t, q, tip_pose, fbg
        self.qd = np.zeros(7)


@pytest.fixture(scope="module")
def q0(robot):
    return start_configuration(robot)


@pytest.fixture(scope="module")
def controller(robot):
    return Controller(robot)


def _pair(robot, **changes):
    params = core_params(robot, CooperativeConfig().replace(**changes) if changes
                         else CooperativeConfig())
    return _core.CooperativeCore(robot.model, params), ReferenceCore(robot.model, params)


finite = st.floats(-1.0, 1.0, allow_nan=False)
vec3 = st.tuples(finite, finite, finite)
# a wrench from zero through the dead bands (0.01 N, 2e-4 N·m) to well past the speed caps;
# special values: exactly zero, NaN, inf
scale = st.sampled_from([0.0, 1e-4, 1e-3, 0.01, 0.0100000001, 0.1, 1.0, 10.0])
special = st.sampled_from([math.nan, math.inf, -math.inf])


@st.composite
def wrench(draw):
    f = np.array(draw(vec3)) * draw(scale)
    tau = np.array(draw(vec3)) * draw(scale) * 0.02
    if draw(st.integers(0, 9)) == 0:  # one in ten not finite
        (f if draw(st.booleans()) else tau)[draw(st.integers(0, 2))] = draw(special)
    return f, tau


@st.composite
def step(draw):
    """One cycle's inputs: joints near the start (sometimes not finite or not 7), a wrench,
    the joystick (often zero, sometimes at its ends), an FBG sample, whether to hold."""
    dq = np.array(draw(st.lists(finite, min_size=7, max_size=7))) * draw(
        st.sampled_from([0.0, 1e-3, 0.05]))
    q_kind = draw(st.integers(0, 19))
    joy = draw(st.sampled_from([(0.0, 0.0), (1.0, -1.0), None]))
    if joy is None:
        joy = (draw(finite), draw(finite))
    return dict(dq=dq, q_kind=q_kind, wrench=draw(wrench()), joystick=np.array(joy),
                hold=draw(st.integers(0, 14)) == 0, fbg=np.array(draw(
                    st.lists(finite, min_size=9, max_size=9))) * 1e-10)


def _assert_same_state(fast, ref):
    np.testing.assert_allclose(fast.pivot_offset, ref.pivot_offset, rtol=0, atol=TOL)
    assert fast.q_valid == ref.q_valid and fast.has_reference == ref.has_reference
    assert fast.fbg_count == ref.fbg_count
    assert abs(fast.lateral - ref.lateral) <= TOL
    if ref.has_reference:
        for a, b in zip(fast.reference, ref.reference):
            np.testing.assert_allclose(a, b, rtol=0, atol=TOL)


@SETTINGS
@given(steps=st.lists(step(), min_size=1, max_size=25),
       config=st.sampled_from([{}, {"force_dead_band": 0.0, "torque_dead_band": 0.0},
                               {"cutoff": 400.0}, {"max_tip_speed": 1e-5,
                                                   "reference_leash": 1e-7,
                                                   "direction_leash": 1e-4}]))
def test_the_core_equals_the_reference_step_by_step(robot, q0, controller, steps, config):
    fast, ref = _pair(robot, **config)
    ws_fast, ws_ref = (controller.new_data().workspace for _ in range(2))
    for s in steps:
        q = q0 + s["dq"]
        if s["q_kind"] == 0:
            q = q.copy()
            q[3] = math.nan
        elif s["q_kind"] == 1:
            q = q[:6].copy()
        n_fast = fast.observe(ws_fast, q, s["fbg"])
        n_ref = ref.observe(ws_ref, q, s["fbg"])
        assert n_fast == n_ref
        np.testing.assert_array_equal(ws_fast.rcm_offset, ws_ref.rcm_offset)
        pose = robot.forward(q0 + s["dq"])
        if s["hold"]:
            fast.hold(pose)
            ref.hold(pose)
        else:
            f, tau = s["wrench"]
            out_fast, out_ref = np.full(12, 7.0), np.full(12, 7.0)
            code_fast = fast.target(pose, f, tau, s["joystick"], out_fast)
            code_ref = ref.target(pose, f, tau, s["joystick"], out_ref)
            assert code_fast == code_ref
            np.testing.assert_allclose(out_fast, out_ref, rtol=0, atol=TOL)
            if code_fast & 5:  # wrench not finite, no joints: nothing written
                assert np.all(out_fast == 7.0)
            else:
                assert np.isclose(np.linalg.norm(out_fast[3:6]), 1.0, rtol=0, atol=1e-15)
        if n_fast >= 10:
            m_fast, m_ref = np.empty(9), np.empty(9)
            fast.fbg_mean(m_fast)
            ref.fbg_mean(m_ref)
            np.testing.assert_allclose(m_fast, m_ref, rtol=0, atol=1e-24)
            force = s["fbg"][:3] * 1e9 * 0.1  # some sclera force, up to 0.1 N
            assert fast.sclera(force) == ref.sclera(force)
            np.testing.assert_allclose(fast.sclera_force, ref.sclera_force, rtol=0, atol=TOL)
        _assert_same_state(fast, ref)


def test_a_pose_that_is_not_finite_changes_nothing(robot, q0, controller):
    fast, ref = _pair(robot)
    ws = controller.new_data().workspace
    for core in (fast, ref):
        core.observe(ws, q0, None)
        pose = robot.forward(q0)
        pose[1, 3] = math.nan
        out = np.zeros(12)
        assert core.target(pose, np.ones(3), np.zeros(3), np.zeros(2), out) == 8
        assert not core.has_reference and not out.any()


def test_the_sclera_term_moves_the_pivot_to_its_limit_and_stops(robot):
    fast, ref = _pair(robot, max_pivot_offset=1e-4, sclera_gain=10.0, max_pivot_speed=1e-3)
    f = np.array([0.3, -0.1, 0.05])
    codes = [(fast.sclera(f), ref.sclera(f)) for _ in range(30)]
    assert all(a == b for a, b in codes)
    assert codes[0][0] == 1 and codes[-1][0] == 2
    np.testing.assert_allclose(np.linalg.norm(fast.pivot_offset), 1e-4, rtol=1e-12)
    np.testing.assert_allclose(fast.pivot_offset, ref.pivot_offset, rtol=0, atol=TOL)
    below = np.array([1e-3, 0.0, 0.0])  # far under the caution level: idle, offset kept
    fast2, ref2 = _pair(robot)
    assert fast2.sclera(below) == ref2.sclera(below) == 0
    assert not fast2.pivot_offset.any()


@SETTINGS
@given(qd=st.lists(st.floats(-0.01, 0.01, allow_nan=False), min_size=7, max_size=7),
       scale=st.sampled_from([0.0, 1.0, 50.0]))
def test_the_active_groups_equal_the_reference(robot, q0, controller, qd, scale):
    from sheris.control import TipTarget

    data = controller.new_data()
    pose = robot.forward(q0)
    controller.build(data, q0, TipTarget(pose[:3, 3] - robot.eye.centre_in_base, pose[:3, 2]))
    ws = data.workspace
    qd = np.array(qd) * scale
    got = _core.CooperativeCore.active_groups(ws, qd, 1e-7)
    assert got == ReferenceCore.active_groups(ws, qd, 1e-7)
    # an independent count: the rows whose rate reaches their bound, grouped by hand
    rows = ws.A @ qd >= ws.b - 1e-7
    bounds = np.cumsum([0, 8, 2, 4, 4])
    assert got == sum(1 << g for g in range(4) if rows[bounds[g]:bounds[g + 1]].any())


def test_bad_arguments_are_refused_naming_them(robot, q0, controller):
    fast, _ = _pair(robot)
    ws = controller.new_data().workspace
    with pytest.raises(ValueError, match="fbg_shifts: expected 9 numbers"):
        fast.observe(ws, q0, np.zeros(8))
    with pytest.raises(ValueError, match="out: expected 12"):
        fast.target(robot.forward(q0), np.zeros(3), np.zeros(3), np.zeros(2), np.zeros(11))
    with pytest.raises(ValueError, match="pivot_offset"):
        fast.pivot_offset = np.array([0.0, math.nan, 0.0])
    with pytest.raises(ValueError, match="fbg_mean: no samples"):
        fast.fbg_mean(np.empty(9))


# ---- the whole mode on both cores --------------------------------------------------------------
def _faulted(k, shifts):
    """Faults through the run: a NaN sample, a dead grating (flagged from then on)."""
    if k == 95:
        shifts = shifts.copy()
        shifts[2] = math.nan
    if k >= 300:
        shifts = shifts.copy()
        shifts[6] = 0.0
    return shifts


def test_the_mode_on_the_core_equals_the_mode_on_the_reference(robot, q0):
    """Both modes see the same states (the reference's plant), readings and FBG samples (a
    sclera load above the caution level, a NaN sample, then a dead grating: the term yields,
    then holds), a hand circling with the joystick, a silent spell, a NaN reading and a
    saturated one: the same targets (1e-12), commands (1e-9: the QP) and statuses."""
    config = CooperativeConfig(sclera_bound=0.05)
    fast = CooperativeMode(robot, config)
    ref = CooperativeMode(robot, config, core="python")
    loops = [CooperativeLoop(Controller(robot), m) for m in (fast, ref)]
    plant = KinematicPlant(robot, q0)
    sensor = FbgSensor.from_robot(robot)
    rng = np.random.default_rng(11)
    u = robot.link_frames(q0)[TOOL_FRAME][:3, 2]
    load = np.cross(u, [1.0, 0.0, 0.0])
    load = 0.04 * load / np.linalg.norm(load)
    for k in range(420):
        s = plant.state()
        a = 2 * np.pi * 2.0 * s.t
        force = 0.4 * np.array([math.cos(a), math.sin(a), 0.3])
        torque = 2e-3 * np.array([math.sin(a), 0.0, math.cos(a)])
        if k == 150:
            force[1] = math.nan
        reading = HandleReading(s.t if not 200 <= k < 260 else 0.19, force, torque,
                                saturated=k == 270)
        shifts = _faulted(k, sensor.wavelength_shifts(s.q, np.zeros(3), load, noise=True,
                                                      rng=rng))
        joystick = (0.5 * math.sin(a), 0.0) if k % 3 else (0.0, 0.0)
        qds = []
        for mode, loop in zip((fast, ref), loops):
            mode.set_inputs(reading, joystick)
            qds.append(loop(_State(s.t, s.q, s.tip_pose, shifts)))
        (ta, tb) = (loop.log[-1][3] for loop in loops)
        for name in ("position_in_eye", "direction_in_eye", "velocity_in_eye",
                     "angular_velocity_in_eye"):
            np.testing.assert_allclose(getattr(ta, name), getattr(tb, name), rtol=0, atol=TOL,
                                       err_msg=f"cycle {k}: {name}")
        np.testing.assert_allclose(qds[0], qds[1], rtol=0, atol=1e-9, err_msg=f"cycle {k}")
        sa, sb = fast.status, ref.status
        assert (sa.level, sa.cue, sa.action, sa.reason, sa.resisting, sa.handle) == \
            (sb.level, sb.cue, sb.action, sb.reason, sb.resisting, sb.handle), k
        np.testing.assert_allclose(sa.pivot_offset, sb.pivot_offset, rtol=0, atol=TOL)
        assert sa.sclera_force == pytest.approx(sb.sclera_force, abs=TOL, nan_ok=True)
        plant.step(qds[1])
    actions = [s.action for s in loops[0].statuses]
    notes = {s.handle for s in loops[0].statuses}
    assert "yield" in actions[:300] and actions[-1] == "hold"
    assert "estimate refused" in fast.status.reason
    assert {"handle reading not finite", "handle reading saturated"} <= notes
    assert any(n.startswith("handle silent") for n in notes)
    assert np.linalg.norm(fast.pivot_offset) > 0
