"""The generated MJCF: actuators, limits, coupling and geometry follow the parameter file, and
MuJoCo's kinematics of it equal the kinematics core's."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from sheris.description.coupling import virtual_joints
from sheris.sim import SimOptions, Simulation, to_mjcf
from sheris.sim import mjcf

from .conftest import random_configurations


def _model(robot, **options) -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_string(to_mjcf(robot, SimOptions(**options)))


@pytest.mark.parametrize("snake_model", ["kinematic", "coupled"])
@pytest.mark.parametrize("eye_rotation", [False, True])
def test_compiles_with_velocity_actuators_and_limits(robot, snake_model, eye_rotation):
    m = _model(robot, snake_model=snake_model, eye_rotation=eye_rotation, actuator_lag=0.004)
    assert m.nu == 7
    assert m.opt.timestep == 1e-3 and np.all(m.opt.gravity == 0.0)
    assert m.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_CONTACT
    for i, name in enumerate(robot.joint_names):
        j = m.joint(name)
        assert j.qposadr[0] == i and j.dofadr[0] == i  # the 7 joints first, in order
        assert j.range == pytest.approx([robot.lower[i], robot.upper[i]], abs=0)
        assert m.jnt_limited[j.id]
        a = m.actuator(f"{name}_velocity")
        assert a.trnid[0] == j.id
        vmax = robot.velocity_limit[i]
        assert a.ctrlrange == pytest.approx([-vmax, vmax], abs=0)
        kv = -a.biasprm[2]  # a velocity actuator: force = kv * (ctrl - qd)
        assert a.gainprm[0] == pytest.approx(kv) and kv > 0
        assert a.forcerange == pytest.approx([-mjcf.FORCE_MARGIN * kv * vmax,
                                              mjcf.FORCE_MARGIN * kv * vmax])
        # The velocity loop's time constant is the lag option: armature = kv * lag.
        assert m.dof_armature[j.dofadr[0]] == pytest.approx(kv * 0.004)
    assert (m.njnt == 7 + (24 if snake_model == "coupled" else 0) + (1 if eye_rotation else 0))


def test_coupled_model_ties_every_virtual_joint_to_its_dof(robot):
    m = _model(robot, snake_model="coupled")
    virtual = virtual_joints(robot.params)
    assert m.neq == len(virtual) == 2 * robot.params.snake.joint_count
    for k, v in enumerate(virtual):
        assert m.eq_type[k] == mujoco.mjtEq.mjEQ_JOINT
        assert m.joint(int(m.eq_obj1id[k])).name == v.name
        assert m.joint(int(m.eq_obj2id[k])).name == v.master
        assert m.eq_data[k, :5] == pytest.approx([0.0, 1.0 / 12, 0.0, 0.0, 0.0], abs=1e-15)


def test_kinematic_model_has_one_mocap_body_per_snake_link_and_the_tip(robot):
    m = _model(robot)
    assert m.nmocap == 2 * robot.params.snake.joint_count + 1
    assert m.nq == 7  # nothing but the 7 joints is integrated


def _mujoco_frames(sim: Simulation, q) -> dict:
    sim.reset(q)
    d, m = sim.data, sim.model
    frames = {}
    for name in sim.robot.frame_names:
        body = {"tool": "tool", "snake_base": None, "tip": "tip"}.get(name, f"{name}_link")
        if body is None:
            T = np.eye(4)
            T[:3, :3] = d.site_xmat[m.site("snake_base").id].reshape(3, 3)
            T[:3, 3] = d.site_xpos[m.site("snake_base").id]
        else:
            T = np.eye(4)
            T[:3, :3] = d.xmat[m.body(body).id].reshape(3, 3)
            T[:3, 3] = d.xpos[m.body(body).id]
        frames[name] = T
    return frames


@pytest.mark.parametrize("snake_model", ["kinematic", "coupled"])
@pytest.mark.parametrize("which", ["robot", "offset_robot"])
def test_every_frame_equals_the_kinematics_core(request, snake_model, which):
    """MuJoCo's bodies (SHER's links, tool, snake base, each virtual joint, tip) sit where
    Robot.link_frames puts them, for random configurations, with and without axis offsets."""
    robot = request.getfixturevalue(which)
    sim = Simulation(robot, SimOptions(snake_model=snake_model))
    for q in random_configurations(robot, 5):
        expected = robot.link_frames(q)
        got = _mujoco_frames(sim, q)
        for k, name in enumerate(robot.frame_names):
            np.testing.assert_allclose(got[name], expected[k], atol=1e-12, err_msg=name)


def test_scene_follows_the_eye_geometry(robot):
    m = _model(robot)
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    eye = robot.eye
    np.testing.assert_allclose(d.xpos[m.body("eye").id], eye.centre_in_base, atol=1e-15)
    np.testing.assert_allclose(d.site_xpos[m.site("instrument_trocar").id],
                               eye.instrument_trocar_in_base, atol=1e-15)
    np.testing.assert_allclose(d.site_xpos[m.site("light_pipe_trocar").id],
                               eye.light_pipe_trocar_in_base, atol=1e-15)
    assert m.geom("sclera").size[0] == eye.radius
    np.testing.assert_allclose(m.geom("lens").size, eye.lens_semi_axes)
    np.testing.assert_allclose(d.geom_xpos[m.geom("lens").id], eye.lens_centre_in_base, atol=1e-15)
    # The light pipe is a capsule ending at its inserted tip, along its direction.
    g = m.geom("light_pipe")
    axis = d.geom_xmat[g.id].reshape(3, 3)[:, 2]
    end = d.geom_xpos[g.id] + g.size[1] * axis * np.sign(axis @ eye.light_pipe_direction)
    np.testing.assert_allclose(end, eye.light_pipe_tip_in_base, atol=1e-12)
    assert g.size[0] == eye.light_pipe_radius
    # The retina cap lies just inside the sphere (MuJoCo re-centres mesh vertices on their
    # centroid; the geom's pose carries the offset) and covers the posterior pole.
    mesh = m.mesh("retina")
    g = m.geom("retina")
    verts = m.mesh_vert[mesh.vertadr[0]:mesh.vertadr[0] + mesh.vertnum[0]].astype(float)
    world = d.geom_xpos[g.id] + verts @ d.geom_xmat[g.id].reshape(3, 3).T
    radii = np.linalg.norm(world - eye.centre_in_base, axis=1)
    assert radii.min() > 0.99 * eye.radius and radii.max() < eye.radius
    assert (world[:, 2] - eye.centre_in_base[2]).min() == pytest.approx(-0.997 * eye.radius,
                                                                         rel=1e-6)


def test_shaft_and_snake_geometry_from_the_parameter_file(offset_robot):
    m = _model(offset_robot, snake_model="coupled")
    p = offset_robot.params
    shaft = m.geom("shaft")
    assert shaft.size[0] == p.tool.shaft_radius and 2 * shaft.size[1] == pytest.approx(
        p.tool.shaft_length)
    for name in ("snake_yaw_01a_link_geom", "snake_pitch_12b_link_geom"):
        assert m.geom(name).size[0] == p.snake.radius
    assert m.geom("tip").size[0] == p.snake.radius
