"""Where the tissue forces exist (issue 9, defect 5): only where the geometry makes contact.

The oracle is independent numpy geometry of the eye sphere and the trocar's port, on the tool's
centre line sampled densely (every 2 µm; no root finding, no projection formula): the shaft is
held when its point nearest the trocar lies inside the shaft and within the port radius; the
tool is in the eye when the first sample of its centre line inside the sphere lies within the
port radius of the trocar. The force values come from the kinematics core (RCM error vector,
tip position), as in test_tissue.py.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from sheris.sim import SimOptions, Simulation
from sheris.sim import contact
from sheris.sim.scripted import START_EYE, retina_contact_configuration

STEP = 2e-6  # m: the oracle's sampling of the centre line
MARGIN = 2e-5  # m: configurations this close to a decision's boundary are skipped


def centre_line(robot, q) -> np.ndarray:
    """S0, S, the virtual snake joints, the tip (m), from the core's frames."""
    frames = robot.link_frames(q)
    return frames[5:, :3, 3]  # tool S0, snake base S, the 24 joints, the tip


def dense(points: np.ndarray) -> np.ndarray:
    """The polyline sampled every STEP (end points included)."""
    out = []
    for a, b in zip(points[:-1], points[1:]):
        n = max(2, int(np.ceil(np.linalg.norm(b - a) / STEP)) + 1)
        out.append(a + np.linspace(0.0, 1.0, n)[:, None] * (b - a))
    return np.concatenate(out)


def oracle(robot, q, port_radius):
    """``(held, in_eye, depth)``, each decision None when within MARGIN of its boundary;
    depth: the tip's distance beyond the sphere (m, < 0 inside)."""
    points = centre_line(robot, q)
    trocar, centre, R = (robot.eye.instrument_trocar_in_base, robot.eye.centre_in_base,
                         robot.eye.radius)
    shaft = dense(points[:2])
    dist = np.linalg.norm(shaft - trocar, axis=1)
    i = int(np.argmin(dist))
    interior = 0 < i < len(shaft) - 1
    held = bool(interior and dist[i] <= port_radius)
    unsure = abs(dist[i] - port_radius) < MARGIN or min(i, len(shaft) - 1 - i) * STEP < MARGIN
    line = dense(points)
    r = np.linalg.norm(line - centre, axis=1)
    inside = np.flatnonzero(r < R)
    if held:
        in_eye = True
    elif len(inside) == 0 or inside[0] == 0:  # never enters, or starts inside
        in_eye = False
        unsure = unsure or (len(inside) == 0 and r.min() - R < MARGIN)
    else:
        entry = np.linalg.norm(line[inside[0]] - trocar)
        in_eye = bool(entry <= port_radius)
        unsure = unsure or abs(entry - port_radius) < MARGIN
    depth = float(np.linalg.norm(points[-1] - centre) - R)
    return (None, None, depth) if unsure else (held, in_eye, depth)


def expected_forces(robot, q, options, held, in_eye, depth):
    """(sclera, tip) forces at rest (N) from the oracle's decisions and the core's geometry."""
    sclera = -options.sclera_stiffness * robot.rcm_error_vector(q)[0] if held else np.zeros(3)
    tip = robot.forward(q)[:3, 3]
    n = (tip - robot.eye.centre_in_base) / np.linalg.norm(tip - robot.eye.centre_in_base)
    tip_force = np.zeros(3)
    if depth > 0 and in_eye:  # the retina pushes it back in
        tip_force = -options.retina_stiffness * depth * n
    elif depth < 0 and not in_eye:  # the outer wall pushes it back out
        tip_force = options.retina_stiffness * (-depth) * n
    return sclera, tip_force


@pytest.fixture(scope="module")
def sim(robot):
    return Simulation(robot)


def _offset_configuration(robot, dist, roll, pitch, bend, offset):
    q_eye = np.array([dist, roll, pitch, *bend])
    q = robot.from_eye(q_eye)
    q[:3] += offset
    return q


eye_configurations = st.builds(
    lambda dist, roll, pitch, yaw, bend, direction, size: (
        dist, roll, pitch, (yaw, bend), np.array(direction) / max(np.linalg.norm(direction), 1e-9)
        * size),
    st.floats(-0.012, 0.014), st.floats(0.25, 0.65), st.floats(-0.45, -0.05),
    st.floats(-0.6, 0.6), st.floats(-0.6, 0.6),
    st.tuples(*[st.floats(-1.0, 1.0)] * 3).filter(lambda v: np.linalg.norm(v) > 0.1),
    st.one_of(st.floats(0.0, 0.0015), st.floats(0.0015, 0.006), st.floats(0.02, 0.03)))


def _check_against_oracle(robot, sim, q):
    assume(robot.within_limits(q))
    held, in_eye, depth = oracle(robot, q, sim.options.trocar_radius)
    assume(held is not None and abs(depth) > 1e-7)
    sim.reset(q)
    s = sim.state()
    sclera, tip = expected_forces(robot, q, sim.options, held, in_eye, depth)
    np.testing.assert_allclose(s.sclera_force_in_base, sclera, rtol=1e-9, atol=1e-13)
    np.testing.assert_allclose(s.tip_force_in_base, tip, rtol=1e-9, atol=1e-13)
    if not (held or tip.any()):
        np.testing.assert_array_equal(sim.data.qfrc_applied, 0.0)
    return held, in_eye, depth


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.filter_too_much])
@given(config=eye_configurations)
def test_forces_exist_only_where_the_geometry_makes_contact(robot, sim, config):
    """Around the trocar: in the port, beside it, far from it, poking the sclera elsewhere;
    the forces match the oracle's decisions."""
    _check_against_oracle(robot, sim, _offset_configuration(robot, *config))


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.filter_too_much])
@given(u=st.tuples(*[st.floats(0.0, 1.0)] * 7))
def test_anywhere_in_the_joint_limits(robot, sim, u):
    """Uniform over the joint limits: mostly a tool far outside the eye (the issue's 26-28 mm
    configurations that got 5 N), none of which may feel the tissue."""
    q = robot.lower + np.array(u) * (robot.upper - robot.lower)
    held, in_eye, depth = _check_against_oracle(robot, sim, q)
    if depth > 0.005 and not in_eye:
        s = sim.state()
        assert not s.sclera_force_in_base.any() and not s.tip_force_in_base.any()


def test_a_tool_far_outside_feels_nothing(robot, sim):
    """The issue's case: the shaft 33 mm beside the trocar, > 20 mm from the eye surface, with
    the trocar's foot on the shaft axis inside the shaft: the old axis-only check held it
    (150 N/m x 33 mm = 4.95 N). Nothing now."""
    q0 = robot.from_eye(np.array([0.004, *START_EYE[1:3], 0.0, 0.0]))
    u = _shaft(robot, q0)[1]
    away = np.cross(u, np.cross(u, [0.0, 0.0, 1.0]))
    q = q0.copy()
    q[:3] += 0.033 * away / np.linalg.norm(away)
    sim.reset(q)
    s = sim.state()
    gap = np.linalg.norm(centre_line(robot, q) - robot.eye.centre_in_base, axis=1).min()
    origin, axis = _shaft(robot, q)
    foot = axis @ (robot.eye.instrument_trocar_in_base - origin)
    assert gap - robot.eye.radius > 0.02 and 0.0 < foot < robot.params.tool.shaft_length
    assert 4.5 < 150.0 * s.rcm_error < 5.3  # what the old check applied
    np.testing.assert_array_equal(s.sclera_force_in_base, 0.0)
    np.testing.assert_array_equal(s.tip_force_in_base, 0.0)
    np.testing.assert_array_equal(sim.data.qfrc_applied, 0.0)
    assert not contact.shaft_in_port(origin, axis, robot.eye.instrument_trocar_in_base,
                                     robot.params.tool.shaft_length, 0.002)


def _shaft(robot, q):
    frame = robot.link_frames(q)[5]
    return frame[:3, 3], frame[:3, 2]


@pytest.mark.parametrize("offset", [0.0025, 0.004])
def test_a_tool_beside_the_trocar_is_not_held(robot, sim, offset):
    """The shaft parallel to the trocar axis, 2.5 or 4 mm beside it, its snake base just short
    of the eye: no sclera force, though the trocar's foot lies on the shaft."""
    q_eye = np.array([-0.0045, *START_EYE[1:3], 0.0, 0.0])
    u = _shaft(robot, robot.from_eye(q_eye))[1]
    side = np.cross(u, [0.0, 0.0, 1.0])
    q = _offset_configuration(robot, *q_eye[:3], (0.0, 0.0), offset * side / np.linalg.norm(side))
    sim.reset(q)
    s = sim.state()
    assert s.rcm_error == pytest.approx(offset, rel=1e-6)
    np.testing.assert_array_equal(s.sclera_force_in_base, 0.0)
    np.testing.assert_array_equal(s.tip_force_in_base, 0.0)
    np.testing.assert_array_equal(sim.data.qfrc_applied, 0.0)


def test_a_tip_poking_the_sclera_away_from_the_trocar_is_pushed_out(robot):
    """Decided behaviour: a tool that enters the eye anywhere but the port meets the outer
    wall, a one-sided spring (the retina's stiffness) on the tip's depth inside the sphere,
    pushing it back out; the sclera does not hold the shaft. Pressing in along the shaft 4 mm
    beside the trocar, the wall's force grows from zero with the depth, continuously."""
    sim = Simulation(robot)
    q_eye = np.array([-0.0042, *START_EYE[1:3], 0.0, 0.0])
    q = robot.from_eye(q_eye)
    u = _shaft(robot, q)[1]
    side = np.cross(u, [0.0, 0.0, 1.0])
    q[:3] += 0.004 * side / np.linalg.norm(side)
    sim.reset(q)
    sim.command_velocity(robot.from_eye_jacobian(q_eye) @ np.array([0.004, 0, 0, 0, 0]))
    rec = sim.run(0.5)
    tips = robot.forward_batch(rec.q)[:, :3, 3]
    r = tips - robot.eye.centre_in_base
    dist = np.linalg.norm(r, axis=1)
    depth_inside = robot.eye.radius - dist
    expected = 20.0 * np.maximum(depth_inside, 0.0)[:, None] * r / dist[:, None]
    np.testing.assert_allclose(rec.tip_force_in_base, expected, rtol=1e-9, atol=1e-13)
    np.testing.assert_array_equal(rec.sclera_force_in_base, 0.0)
    assert depth_inside[0] < 0 and depth_inside[-1] > 0.0004 and not rec.tip_force_in_base[0].any()
    step = np.abs(np.diff(np.linalg.norm(rec.tip_force_in_base, axis=1)))
    assert step.max() <= 20.0 * 0.004 * 1e-3 * 1.01  # k * speed * dt: no jump


def test_insertion_and_retraction_through_the_trocar(robot):
    """A tool entering from outside along the trocar axis, down to 0.5 mm into the retina, and
    leaving again: zero force while outside, the sclera holding only once the shaft is in the
    port, the retina force 20 N/m x the penetration, every force continuous in time."""
    options = SimOptions()
    sim = Simulation(robot, options)
    q_touch = retina_contact_configuration(robot, 0.0005)
    q_eye_touch, _ = robot.to_eye(q_touch)
    q_eye = q_eye_touch.copy()
    q_eye[0] = -0.006  # the tip 2.5 mm outside the trocar
    q_out = robot.from_eye(q_eye)
    speed = 0.01  # m/s along the shaft
    travel = q_eye_touch[0] - q_eye[0]
    steps = int(round(travel / speed / options.timestep))
    qd = robot.from_eye_jacobian(q_eye) @ np.array([speed, 0, 0, 0, 0])
    sim.reset(q_out)
    sim.start_recording()
    sim.command_velocity(qd)
    sim.step(steps)
    sim.command_velocity(-qd)
    sim.step(steps)
    rec = sim.stop_recording()
    points = robot.link_frames_batch(rec.q)[:, 5:, :3, 3]
    r = np.linalg.norm(points - robot.eye.centre_in_base, axis=2)
    outside = (r > robot.eye.radius).all(axis=1)  # the whole tool outside the sphere
    assert outside[0] and outside[-1] and not outside.all()
    assert (outside[:steps].sum(), outside[steps:].sum()) > (100, 100)
    tip_force = np.linalg.norm(rec.tip_force_in_base, axis=1)
    sclera_force = np.linalg.norm(rec.sclera_force_in_base, axis=1)
    assert not tip_force[outside].any() and not sclera_force[outside].any()
    depth = r[:, -1] - robot.eye.radius
    np.testing.assert_allclose(tip_force, np.where(outside, 0.0, 20.0 * np.clip(depth, 0.0, None)),
                               rtol=1e-9, atol=1e-13)
    assert depth[0] > 0.0  # outside the sphere, beyond it: the retina must not act there
    assert 0.009 < tip_force.max() < 0.011
    dist = robot.to_eye_batch(rec.q)[0][:, 0]
    assert not sclera_force[dist < -1e-9].any()  # only the snake in the port
    assert sclera_force.max() < 1e-3  # on the axis: the shaft barely bends the tissue
    for f in (tip_force, sclera_force):
        assert np.abs(np.diff(f)).max() < 20.0 * speed * options.timestep * 1.05
