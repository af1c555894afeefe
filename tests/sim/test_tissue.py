"""The sclera and retina models: forces from the geometry (oracle: the kinematics core), their
application to the robot, the eye turning in its orbit."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from sheris.description.coupling import coupling_matrix
from sheris.sim import SimOptions, Simulation
from sheris.sim import contact
from sheris.sim.scripted import retina_contact_configuration


def _with_offset(q_start, dx=0.0, dy=0.0):
    q = q_start.copy()
    q[0] += dx
    q[1] += dy
    return q


@pytest.mark.parametrize("stiffness", [150.0, 400.0])
@pytest.mark.parametrize("offset", [(0.0002, 0.0), (0.0, -0.0005), (0.0004, 0.0003)])
def test_rcm_offset_produces_the_sclera_spring_force(robot, q_start, stiffness, offset):
    """At rest, the sclera's force on the shaft is -k e, e the core's RCM error vector (so
    |F| = k * offset), perpendicular to the shaft, and MuJoCo receives it as the generalised
    force J_e^T F of the contact point."""
    sim = Simulation(robot, SimOptions(sclera_stiffness=stiffness))
    q = _with_offset(q_start, *offset)
    sim.reset(q)
    s = sim.state()
    e, J_e = robot.rcm_error_vector(q)
    np.testing.assert_allclose(s.sclera_force_in_base, -stiffness * e, rtol=1e-9, atol=1e-15)
    assert s.rcm_error == pytest.approx(robot.to_eye(q)[1], rel=1e-9)
    assert np.linalg.norm(s.sclera_force_in_base) == pytest.approx(stiffness * s.rcm_error,
                                                                   rel=1e-9)
    u = robot.link_frames(q)[robot.frame_names.index("tool")][:3, 2]
    assert abs(u @ s.sclera_force_in_base) < 1e-12
    np.testing.assert_allclose(sim.data.qfrc_applied[:7], J_e.T @ s.sclera_force_in_base,
                               rtol=1e-8, atol=1e-15)
    np.testing.assert_array_equal(s.tip_force_in_base, np.zeros(3))


def test_sclera_damper_resists_the_lateral_speed(robot, q_start):
    """Moving the stages sideways: F = -k e - c v_lat, v_lat the lateral part of de/dt =
    J_e qd (the core's RCM Jacobian), at every sample once moving."""
    k, c = 150.0, 2.0
    sim = Simulation(robot, SimOptions(sclera_stiffness=k, sclera_damping=c))
    sim.reset(q_start)
    sim.command_velocity([0.004, -0.003, 0.0, 0.0, 0.0, 0.0, 0.0])
    rec = sim.run(0.1)
    for i in range(10, len(rec), 9):
        q, qd = rec.q[i], rec.qd[i]
        e, J_e = robot.rcm_error_vector(q)
        u = robot.link_frames(q)[robot.frame_names.index("tool")][:3, 2]
        de = J_e @ qd
        v_lat = de - (u @ de) * u
        np.testing.assert_allclose(rec.sclera_force_in_base[i], -k * e - c * v_lat, rtol=1e-7,
                                   atol=1e-12)
    assert np.linalg.norm(rec.sclera_force_in_base[-1]) > 0.05  # ~0.5 mm off the trocar


def test_no_tissue_force_outside_the_eye(robot):
    """With the tool above the trocar the sclera does not hold it, whatever the offset."""
    sim = Simulation(robot)
    q = np.zeros(7)
    q[0] = 0.003
    sim.reset(q)
    s = sim.state()
    assert s.rcm_error > 0.002
    np.testing.assert_array_equal(s.sclera_force_in_base, np.zeros(3))
    np.testing.assert_array_equal(sim.data.qfrc_applied, np.zeros(sim.model.nv))


def _actuated_generalised_force(sim) -> np.ndarray:
    """MuJoCo's applied generalised force seen by the 7 actuated joints: the coupled model's
    virtual hinges pass theirs to their DoF through the coupling matrix (q_full = C q)."""
    m = sim.model
    names = [m.joint(j).name for j in range(m.njnt) if m.joint(j).name != "eye_orbit"]
    C = coupling_matrix(sim.robot.params, names)
    dofs = [int(m.jnt_dofadr[m.joint(n).id]) for n in names]
    return C.T @ sim.data.qfrc_applied[dofs]


@pytest.mark.parametrize("bend", [(0.0, 0.0), (-0.25, 0.35)])
@pytest.mark.parametrize("depth", [-0.0005, 0.0, 0.001])
def test_retina_contact_configuration_reaches_the_depth(robot, bend, depth):
    """The scripted start: the tip `depth` beyond the sphere (the core's forward kinematics),
    on the RCM, the snake bent as asked, within the limits."""
    q = retina_contact_configuration(robot, depth, bend=bend)
    tip = robot.forward(q)[:3, 3]
    assert np.linalg.norm(tip - robot.eye.centre_in_base) - robot.eye.radius == pytest.approx(
        depth, abs=1e-12)
    q_eye, rcm_error = robot.to_eye(q)
    assert rcm_error < 1e-12 and robot.within_limits(q)
    np.testing.assert_allclose(q_eye[3:5], bend, atol=1e-12)


def test_retina_contact_configuration_rejects_what_it_cannot_reach(robot):
    for depth in (0.05, -0.05, float("nan"), "1"):
        with pytest.raises(ValueError, match="depth"):
            retina_contact_configuration(robot, depth)
    with pytest.raises(ValueError, match="bend"):
        retina_contact_configuration(robot, 0.0, bend=(0.1,))


@pytest.mark.parametrize("snake_model", ["kinematic", "coupled"])
@pytest.mark.parametrize("depth", [0.0002, 0.001])
def test_pressing_the_retina_produces_the_contact_force(robot, snake_model, depth):
    """Tip pressed `depth` into the retina at rest: F = -20 N/m * depth * n (n the outward
    normal), applied to the joints as J_v^T F (the core's tip Jacobian)."""
    sim = Simulation(robot, SimOptions(snake_model=snake_model))
    q = retina_contact_configuration(robot, depth)
    sim.reset(q)
    s = sim.state()
    tip = robot.forward(q)[:3, 3]
    r = tip - robot.eye.centre_in_base
    n = r / np.linalg.norm(r)
    np.testing.assert_allclose(s.tip_force_in_base, -20.0 * depth * n, rtol=1e-6)
    assert np.linalg.norm(s.sclera_force_in_base) < 1e-9  # still on the RCM
    J = robot.jacobian(q)[:3]
    np.testing.assert_allclose(_actuated_generalised_force(sim), J.T @ s.tip_force_in_base,
                               rtol=1e-6, atol=1e-12)
    # In the tip frame: the straight tip presses along its own axis.
    f_tip = s.tip_force_in_tip
    assert f_tip[2] < 0 and np.linalg.norm(f_tip[:2]) < 0.5 * abs(f_tip[2])


def test_inserting_into_the_retina_builds_the_force_with_the_depth(robot):
    """Inserting the tool at 1 mm/s from 0.5 mm inside the retina: the force is zero until the
    tip reaches it and then 20 N/m times the penetration (from the core's tip position)."""
    sim = Simulation(robot, SimOptions(retina_stiffness=20.0))
    sim.reset(retina_contact_configuration(robot, -0.0005))
    q_eye, _ = robot.to_eye(sim.state().q)
    qd = robot.from_eye_jacobian(q_eye) @ np.array([0.001, 0, 0, 0, 0])
    sim.command_velocity(qd)
    rec = sim.run(1.0)
    tips = robot.forward_batch(rec.q)[:, :3, 3]
    depth = np.linalg.norm(tips - robot.eye.centre_in_base, axis=1) - robot.eye.radius
    magnitude = np.linalg.norm(rec.tip_force_in_base, axis=1)
    np.testing.assert_allclose(magnitude, 20.0 * np.maximum(depth, 0.0), rtol=1e-6, atol=1e-12)
    assert magnitude[0] == 0.0 and depth[-1] > 0.0004 and magnitude[-1] > 0.008


def test_retina_damper_adds_to_the_spring_while_pressing(robot):
    k, c = 20.0, 5.0
    sim = Simulation(robot, SimOptions(retina_stiffness=k, retina_damping=c))
    sim.reset(retina_contact_configuration(robot, 0.0003))
    q_eye, _ = robot.to_eye(sim.state().q)
    sim.command_velocity(robot.from_eye_jacobian(q_eye) @ np.array([0.001, 0, 0, 0, 0]))
    sim.step(50)
    s = sim.state()
    tip = s.tip_pose[:3, 3]
    r = tip - robot.eye.centre_in_base
    n = r / np.linalg.norm(r)
    rate = n @ (robot.jacobian(s.q)[:3] @ s.qd)
    expected = -(k * (np.linalg.norm(r) - robot.eye.radius) + c * rate) * n
    np.testing.assert_allclose(s.tip_force_in_base, expected, rtol=1e-9)
    assert rate > 0.0009


def test_eye_turns_in_its_orbit_under_the_sclera_force(robot, q_start):
    """With the orbit's spring on, an RCM offset turns the eye until its spring balances the
    sclera's moment: k_eye * rotation = (trocar - centre) x (-F) (small angles); the trocar
    follows the shaft, so the RCM error and the force are smaller than with a fixed eye."""
    q = _with_offset(q_start, 0.0004, -0.0002)
    fixed = Simulation(robot)
    fixed.reset(q)
    fixed_state = fixed.state()
    assert np.array_equal(fixed_state.eye_rotation, np.zeros(3))
    options = SimOptions(eye_rotation=True, eye_stiffness=0.02, eye_damping=2e-4)
    sim = Simulation(robot, options)
    sim.reset(q)
    sim.run(0.5, record=False)
    s = sim.state()
    trocar = sim.data.site_xpos[sim.model.site("instrument_trocar").id]
    moment = np.cross(trocar - robot.eye.centre_in_base, -s.sclera_force_in_base)
    np.testing.assert_allclose(options.eye_stiffness * s.eye_rotation, moment, rtol=0.03,
                               atol=1e-7)
    angle = np.linalg.norm(s.eye_rotation)
    assert 0.005 < angle < 0.2
    assert s.rcm_error < 0.8 * fixed_state.rcm_error
    assert np.linalg.norm(s.sclera_force_in_base) < 0.8 * np.linalg.norm(
        fixed_state.sclera_force_in_base)
    # The trocar moved with the eye: rotated about the centre by the eye's rotation.
    axis = s.eye_rotation / angle
    t0 = robot.eye.instrument_trocar_in_base - robot.eye.centre_in_base
    rotated = (t0 * math.cos(angle) + np.cross(axis, t0) * math.sin(angle)
               + axis * (axis @ t0) * (1 - math.cos(angle)))
    np.testing.assert_allclose(trocar - robot.eye.centre_in_base, rotated, atol=1e-12)


# ---- the pure functions against numpy's vector algebra --------------------------------------

def test_sclera_force_function_matches_vector_algebra():
    rng = np.random.default_rng(3)
    for _ in range(20):
        trocar, origin, w, v, ref, vt = rng.normal(size=(6, 3))
        u = rng.normal(size=3)
        u /= np.linalg.norm(u)
        k, c = rng.uniform(1, 300, size=2)
        force, point, e = contact.sclera_force(trocar, vt, origin, u, (*w, *v), ref, k, c)
        p = origin + u * (u @ (trocar - origin))
        v_rel = v + np.cross(w, p - ref) - vt
        v_lat = v_rel - (u @ v_rel) * u
        np.testing.assert_allclose(point, p, atol=1e-12)
        np.testing.assert_allclose(e, p - trocar, atol=1e-12)
        np.testing.assert_allclose(force, -k * (p - trocar) - c * v_lat, atol=1e-9)
        assert abs(u @ np.array(e)) < 1e-12


def test_point_velocity_is_the_rigid_body_formula():
    """v + w x (point - reference), against numpy's cross product."""
    rng = np.random.default_rng(4)
    for _ in range(10):
        w, v, ref, point = rng.normal(size=(4, 3))
        np.testing.assert_allclose(contact.point_velocity((*w, *v), ref, point),
                                   v + np.cross(w, point - ref), atol=1e-12)


def test_point_velocity_of_a_simulated_body_is_mujocos(robot, q_start):
    """From MuJoCo's cvel about the tree's centre of mass, the velocity of a body's origin is
    what mj_objectVelocity gives (world frame), for the moving tool and tip."""
    sim = Simulation(robot, SimOptions(snake_model="coupled"))
    sim.reset(q_start)
    sim.command_velocity([0.004, -0.003, 0.002, 0.2, -0.3, 0.5, 0.4])
    sim.step(20)
    m, d = sim.model, sim.data
    for name in ("tool", "tip"):
        body = m.body(name).id
        expected = np.zeros(6)
        mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_BODY, body, expected, 0)
        got = contact.point_velocity(d.cvel[body], d.subtree_com[m.body_rootid[body]],
                                     d.xpos[body])
        np.testing.assert_allclose(got, expected[3:], rtol=1e-9, atol=1e-15)
        assert np.linalg.norm(expected[3:]) > 1e-4


def test_retina_force_function_is_one_sided():
    centre = np.array([0.1, -0.2, 0.3])
    n = np.array([1.0, 2.0, -2.0]) / 3.0
    force, depth = contact.retina_force(centre + 0.0119 * n, n, centre, 0.012, 20.0, 1.0)
    assert force == (0.0, 0.0, 0.0) and depth == 0.0
    force, depth = contact.retina_force(centre + 0.0125 * n, 0.001 * n, centre, 0.012, 20.0, 1.0)
    assert depth == pytest.approx(0.0005)
    np.testing.assert_allclose(force, -(20.0 * 0.0005 + 1.0 * 0.001) * n, rtol=1e-9)
    # Withdrawing fast: the damper never pulls the tip in.
    force, _ = contact.retina_force(centre + 0.0121 * n, -1.0 * n, centre, 0.012, 20.0, 1.0)
    assert force == (0.0, 0.0, 0.0) or np.allclose(force, 0.0)


def test_sclera_takes_hold_when_the_shaft_reaches_the_trocar(robot, q_start):
    """Inserting off the RCM from dist = -1 mm (only the snake crosses the trocar): no sclera
    force until the rigid shaft reaches the trocar (dist >= 0), then -k e; the FBG readings
    stay valid across the transition."""
    q_eye, _ = robot.to_eye(q_start)
    q_eye[0] = -0.001
    q = robot.from_eye(q_eye)
    u = robot.link_frames(q)[robot.frame_names.index("tool")][:3, 2]
    lateral = np.cross(u, [0.0, 0.0, 1.0])
    q[:3] += 0.0003 * lateral / np.linalg.norm(lateral)  # off the RCM, across the shaft
    sim = Simulation(robot)
    sim.reset(q)
    sim.command_velocity(robot.from_eye_jacobian(q_eye) @ np.array([0.004, 0, 0, 0, 0]))
    rec = sim.run(0.5)
    dist = robot.to_eye_batch(rec.q)[0][:, 0]
    force = np.linalg.norm(rec.sclera_force_in_base, axis=1)
    assert dist[0] < -0.0009 and dist[-1] > 0.0009
    assert np.all(force[dist < -1e-9] == 0.0)
    held = dist > 1e-9
    np.testing.assert_allclose(force[held], 150.0 * rec.rcm_error[held], rtol=0.02)
    assert force[held].min() > 0.04
    assert np.all(np.isfinite(rec.fbg))
