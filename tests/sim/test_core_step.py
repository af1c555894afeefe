"""The simulation's per-step work in the C++ core (``_core.SimStepper``) against the old Python
path (``python_stepper.PythonSimulation``, the oracle): the same runs to 1e-12, over every scene
option, across the log's block boundaries, and its geometry functions against
``sheris.sim.contact``."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sheris import _core
from sheris.sim import SimOptions, Simulation
from sheris.sim import contact
from sheris.sim.recording import CHANNELS
from sheris.sim.scripted import retina_contact_configuration

from .python_stepper import PythonSimulation

TOL = 1e-12


def _scene(robot):
    """Bent snake 0.5 mm into the retina, the stages 0.3 mm off the RCM, moving slowly."""
    q = retina_contact_configuration(robot, 0.0005, bend=(-0.25, 0.35))
    q[0] += 0.0003
    q_eye, _ = robot.to_eye(q)
    qd = robot.from_eye_jacobian(q_eye) @ np.array([0.0004, 0.02, -0.02, 0.05, -0.05])
    return q, qd


def _run_both(robot, options, q0, qd, duration, read_fbg_every=0):
    out = []
    for cls in (Simulation, PythonSimulation):
        sim = cls(robot, options)
        sim.reset(q0)
        sim.command_velocity(qd)
        k = [0]

        def controller(state, sim=sim):
            k[0] += 1
            if read_fbg_every and k[0] % read_fbg_every == 0:
                assert state.fbg_shifts.shape == (9,)
            return qd * (1.0 if k[0] % 200 < 100 else -0.5)  # turning around now and then
        rec = sim.run(duration, controller)
        out.append((sim, rec))
    return out


def _assert_same(a, b):
    (sim_a, rec_a), (sim_b, rec_b) = a, b
    assert len(rec_a) == len(rec_b)
    for name in CHANNELS:
        np.testing.assert_allclose(getattr(rec_a, name), getattr(rec_b, name), rtol=0,
                                   atol=TOL * (1e-9 if name == "fbg" else 1.0), err_msg=name)
    np.testing.assert_allclose(sim_a.data.qfrc_applied, sim_b.data.qfrc_applied, rtol=0,
                               atol=TOL)
    np.testing.assert_allclose(sim_a.data.qpos, sim_b.data.qpos, rtol=0, atol=TOL)


@pytest.mark.parametrize("options", [
    SimOptions(),
    SimOptions(eye_rotation=True),
    SimOptions(snake_model="coupled"),
    SimOptions(retina_damping=2.0, sclera_damping=1.0, sensor_rate=500.0, control_rate=250.0),
    SimOptions(eye_rotation=True, snake_model="coupled", retina_damping=1.0),
], ids=["default", "eye-rotation", "coupled", "dampers-500Hz", "coupled-eye-rotation"])
def test_core_step_matches_the_python_path(robot, options):
    """The full scene (sclera and retina loaded, every joint moving, commands changing)."""
    q0, qd = _scene(robot)
    a, b = _run_both(robot, options, q0, qd, 0.3, read_fbg_every=7)
    _assert_same(a, b)
    rec = a[1]
    assert np.linalg.norm(rec.tip_force_in_base, axis=1).min() > 0.001
    assert np.linalg.norm(rec.sclera_force_in_base, axis=1).min() > 0.01
    if options.eye_rotation:
        assert np.abs(rec.eye_rotation).max() > 1e-4


def test_core_step_across_the_log_blocks(robot):
    """2.5 s at 1 kHz: the rows cross the 2048-row blocks; the FBG read at odd instants."""
    q0, qd = _scene(robot)
    a, b = _run_both(robot, SimOptions(), q0, qd * 0.2, 2.5, read_fbg_every=333)
    _assert_same(a, b)
    assert len(a[1]) == 2501


def test_core_step_through_insertion_poke_and_retraction(robot):
    """Entering along the trocar axis from outside, and a tool poking the sclera beside the
    trocar: every decision (held, in the eye, retina, outer wall) switches on and off."""
    q_touch = retina_contact_configuration(robot, 0.0003)
    q_eye, _ = robot.to_eye(q_touch)
    travel = q_eye[0] + 0.006
    q_eye[0] = -0.006
    v = np.array([0.01, 0, 0, 0, 0])
    for lateral in (0.0, 0.003):
        q0 = robot.from_eye(q_eye)
        u = robot.link_frames(q0)[5][:3, 2]
        side = np.cross(u, [0.0, 0.0, 1.0])
        q0[:3] += lateral * side / np.linalg.norm(side)
        qd = robot.from_eye_jacobian(q_eye) @ v
        recs = []
        for cls in (Simulation, PythonSimulation):
            sim = cls(robot)
            sim.reset(q0)
            sim.start_recording()
            sim.command_velocity(qd)
            sim.step(int(travel / 0.01 / 1e-3))
            sim.command_velocity(-qd)
            sim.step(int(travel / 0.01 / 1e-3))
            recs.append((sim, sim.stop_recording()))
        _assert_same(*recs)
        force = np.linalg.norm(recs[0][1].tip_force_in_base, axis=1)
        assert force[0] == force[-1] == 0.0 and force.max() > 0.005


@settings(max_examples=40, deadline=None)
@given(u=st.tuples(*[st.floats(0.0, 1.0)] * 7), offset=st.floats(-0.004, 0.004))
def test_core_update_matches_the_python_path_anywhere(robot, pair, u, offset):
    """At rest anywhere in the joint limits, and near the trocar: the same forces, state and
    generalised forces."""
    q_eye = np.array([-0.012 + 0.027 * u[0], 0.25 + 0.4 * u[1], -0.45 + 0.4 * u[2],
                      -0.6 + 1.2 * u[3], -0.6 + 1.2 * u[4]])
    near = robot.from_eye(q_eye)
    near[1] += offset
    anywhere = robot.lower + np.array(u) * (robot.upper - robot.lower)
    for q in (near, anywhere):
        if not robot.within_limits(q):
            continue
        states = []
        for sim in pair:
            sim.reset(q)
            states.append((sim.state(), sim.data.qfrc_applied.copy()))
        (a, fa), (b, fb) = states
        for name in ("tip_pose", "tip_force_in_base", "sclera_force_in_base"):
            np.testing.assert_allclose(getattr(a, name), getattr(b, name), rtol=0, atol=TOL)
        assert abs(a.rcm_error - b.rcm_error) <= TOL
        np.testing.assert_allclose(fa, fb, rtol=0, atol=TOL)


@pytest.fixture(scope="module")
def pair(robot):
    return Simulation(robot), PythonSimulation(robot)


# ---- the geometry functions against sheris.sim.contact ---------------------------------------

vectors = st.tuples(*[st.floats(-0.03, 0.03)] * 3)


@settings(max_examples=200, deadline=None)
@given(points=st.lists(vectors, min_size=2, max_size=6), centre=vectors,
       radius=st.floats(0.001, 0.02))
def test_sphere_entry_matches_the_python_reference(points, centre, radius):
    got = _core.sim_sphere_entry(np.array(points), np.array(centre), radius)
    ref = contact.sphere_entry(points, centre, radius)
    assert (got is None) == (ref is None)
    if ref is not None:
        np.testing.assert_allclose(got, ref, rtol=0, atol=1e-15)
        assert np.linalg.norm(got - np.array(centre)) == pytest.approx(radius, abs=1e-12)


@settings(max_examples=200, deadline=None)
@given(origin=vectors, axis=vectors, trocar=vectors, length=st.floats(0.0, 0.06),
       radius=st.floats(0.0, 0.005))
def test_shaft_in_port_matches_the_python_reference(origin, axis, trocar, length, radius):
    u = np.array(axis)
    if np.linalg.norm(u) < 1e-6:
        u = np.array([0.0, 0.0, 1.0])
    u = u / np.linalg.norm(u)
    assert _core.sim_shaft_in_port(np.array(origin), u, np.array(trocar), length, radius) == \
        contact.shaft_in_port(origin, u.tolist(), trocar, length, radius)


def test_the_eye_rotation_sample_is_mujocos_quat2vel(robot, q_start):
    """The core's axis-angle of the eye's quaternion (the recorded eye_rotation) is MuJoCo's
    mju_quat2Vel, turned far (beyond pi/2) by a large RCM offset on a soft orbit."""
    q = q_start.copy()
    q[0] += 0.0015
    sim = Simulation(robot, SimOptions(eye_rotation=True, eye_stiffness=0.0005))
    sim.reset(q)
    rec = sim.run(0.2)
    quat = sim.data.qpos[sim.model.jnt_qposadr[sim.model.joint("eye_orbit").id]:][:4]
    expected = np.zeros(3)
    mujoco.mju_quat2Vel(expected, quat, 1.0)
    np.testing.assert_allclose(rec.eye_rotation[-1], expected, rtol=0, atol=1e-15)
    assert np.linalg.norm(expected) > 0.01


def test_the_stepper_checks_its_indices(robot):
    """An index outside MuJoCo's arrays is a clear error, before any pointer is followed."""
    sim = Simulation(robot)
    d = sim.data
    views = {n: getattr(d, n) for n in ("qpos", "qvel", "ctrl", "xpos", "xmat", "site_xpos",
                                        "site_xmat", "cvel", "cdof", "subtree_com",
                                        "qfrc_applied")}
    options = {"timestep": 1e-3, "sensor_steps": 1, "sclera_stiffness": 1.0,
               "sclera_damping": 0.0, "retina_stiffness": 1.0, "retina_damping": 0.0,
               "trocar_radius": 0.002, "eye_rotation": False, "coupled": False}
    good = {"qadr": 0, "dadr": 0, "tool": 1, "tip_body": 1, "eye_body": 1, "tip_site": 0,
            "trocar_site": 0, "robot_root": 1, "eye_root": 1, "eye_qadr": -1,
            "snake_bodies": [], "tool_dofs": [0], "tip_dofs": [], "eye_dofs": []}
    _core.SimStepper(sim._core, options, views, good)
    for key, bad in (("tool", sim.model.nbody), ("tool_dofs", [sim.model.nv]),
                     ("trocar_site", -1), ("dadr", sim.model.nv - 3)):
        with pytest.raises(ValueError, match=key.split("_")[0]):
            _core.SimStepper(sim._core, options, views, {**good, key: bad})
    stepper = _core.SimStepper(sim._core, options, views, good)
    with pytest.raises(RuntimeError, match="block"):
        stepper.sample()  # no block yet
