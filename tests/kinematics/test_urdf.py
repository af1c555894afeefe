"""The generated URDF: a valid tree, the mimic convention, limits, inertias, geometry; the
coupling matrix; variants of the snake checked against Pinocchio."""

from __future__ import annotations

import re
import shutil
import subprocess
import xml.etree.ElementTree as ET

import numpy as np
import pinocchio as pin
import pytest

from sheris import ParameterError, Robot
from sheris.description import (coupling_matrix, full_joint_names, pinocchio_joint_order,
                                to_urdf, virtual_joint_values, write_urdf)


@pytest.fixture(scope="module")
def urdf(robot):
    return ET.fromstring(to_urdf(robot.params))


def _joints(root):
    return {j.get("name"): j for j in root.iter("joint")}


def _links(root):
    return {link.get("name"): link for link in root.iter("link")}


def test_tree_is_well_formed(urdf):
    links, joints = _links(urdf), _joints(urdf)
    assert len(links) == len(list(urdf.iter("link"))), "duplicate link names"
    children = [j.find("child").get("link") for j in joints.values()]
    parents = [j.find("parent").get("link") for j in joints.values()]
    assert len(set(children)) == len(children), "a link with two parents"
    assert set(children) | set(parents) <= set(links)
    assert set(links) - set(children) == {"base"}, "exactly one root, base"
    assert not set(joints) & set(links), "joint and link names must not collide"


def test_joint_names_and_limits(robot, urdf):
    joints = _joints(urdf)
    movable = [n for n, j in joints.items() if j.get("type") != "fixed"]
    assert movable == list(full_joint_names(robot.params))
    assert movable[:7] == list(robot.joint_names)
    assert movable[7:] == list(robot.frame_names[7:-1])
    assert [n for n, j in joints.items() if j.get("type") == "fixed"] == \
        ["tool_mount", "shaft", "tip_mount"]
    for i, name in enumerate(robot.joint_names):
        limit = joints[name].find("limit")
        assert float(limit.get("lower")) == robot.lower[i]
        assert float(limit.get("upper")) == robot.upper[i]
        assert float(limit.get("velocity")) == robot.velocity_limit[i]
        assert float(limit.get("effort")) > 0
    for joint in robot.params.joints:
        el = joints[joint.name]
        assert el.get("type") == joint.type
        assert tuple(map(float, el.find("axis").get("xyz").split())) == joint.axis
        assert tuple(map(float, el.find("origin").get("xyz").split())) == joint.origin.xyz
        assert tuple(map(float, el.find("origin").get("rpy").split())) == joint.origin.rpy


def test_mimic_convention(robot, urdf):
    joints = _joints(urdf)
    snake = robot.params.snake
    n = snake.joint_count
    for k in range(1, n + 1):
        for half in "ab":
            kind = "yaw" if k % 2 else "pitch"
            el = joints[f"snake_{kind}_{k:02d}{half}"]
            mimic = el.find("mimic")
            assert mimic.get("joint") == (snake.yaw_name if k % 2 else snake.pitch_name)
            assert float(mimic.get("multiplier")) == 1.0 / n
            assert float(mimic.get("offset")) == 0.0
            axis = [float(a) for a in el.find("axis").get("xyz").split()]
            assert axis == ([0, 1, 0] if k % 2 else [1, 0, 0])
            # the translation before each virtual joint sits in its origin
            z = float(el.find("origin").get("xyz").split()[2])
            expected = 2 * snake.rolling_radius if half == "b" else \
                (0.0 if k == 1 else snake.link_length)
            assert z == expected
            limit = el.find("limit")
            master = snake.yaw if k % 2 else snake.pitch
            assert float(limit.get("upper")) == pytest.approx(master.upper / n, rel=1e-15)
    # the masters move only massless dummy links that carry nothing
    parents = {j.find("parent").get("link") for j in joints.values()}
    for name in (snake.yaw_name, snake.pitch_name):
        assert joints[name].find("mimic") is None
        assert joints[name].find("parent").get("link") == "snake_base"
        child = joints[name].find("child").get("link")
        assert child not in parents
        assert _links(urdf)[child].find("inertial") is None


def test_inertias_valid(robot, urdf):
    joints = _joints(urdf)
    dummies = {joints[n].find("child").get("link")
               for n in (robot.params.snake.yaw_name, robot.params.snake.pitch_name)}
    moving = {j.find("child").get("link") for j in joints.values()} - dummies
    for name, link in _links(urdf).items():
        inertial = link.find("inertial")
        if name not in moving:
            continue
        assert inertial is not None, name
        assert float(inertial.find("mass").get("value")) > 0
        i = inertial.find("inertia")
        I = np.array([[float(i.get("ixx")), float(i.get("ixy")), float(i.get("ixz"))],
                      [float(i.get("ixy")), float(i.get("iyy")), float(i.get("iyz"))],
                      [float(i.get("ixz")), float(i.get("iyz")), float(i.get("izz"))]])
        eig = np.linalg.eigvalsh(I)
        assert eig.min() > 0, name
        assert eig.sum() - 2 * eig.max() >= -1e-12 * eig.sum(), f"{name}: triangle inequality"


def test_geometry(robot, urdf):
    links = _links(urdf)
    tool, snake = robot.params.tool, robot.params.snake
    shaft = links["tool"].find("visual/geometry/cylinder")
    assert float(shaft.get("length")) == tool.shaft_length
    assert float(shaft.get("radius")) == tool.shaft_radius
    lengths = [float(links[f"{n}_link"].find("visual/geometry/cylinder").get("length"))
               for n in robot.frame_names[7:-1]]
    # the cylinders tile the snake from its base to the tip
    assert sum(lengths) == pytest.approx(snake.length, rel=1e-14)
    for n in robot.frame_names[7:-1]:
        cyl = links[f"{n}_link"].find("visual/geometry/cylinder")
        assert float(cyl.get("radius")) == snake.radius
    assert float(links["tip"].find("visual/geometry/sphere").get("radius")) == snake.radius


def test_pinocchio_reads_inertias(robot):
    model = pin.buildModelFromXML(to_urdf(robot.params))
    masses = {model.names[i]: model.inertias[i].mass for i in range(1, model.njoints)}
    snake = robot.params.snake
    for name, mass in masses.items():
        if name in (snake.yaw_name, snake.pitch_name):
            assert mass == 0.0
        else:
            assert mass > 0.0, name


def test_check_urdf_accepts_it(any_robot, tmp_path):
    """urdfdom's check_urdf (Debian liburdfdom-tools; .ci/run installs it) parses the file, the
    loader ROS tools use, and sees the tree of the convention."""
    binary = shutil.which("check_urdf")
    if binary is None:
        pytest.skip("check_urdf not installed (Debian package liburdfdom-tools)")
    path = write_urdf(any_robot.params, tmp_path / "robot.urdf")
    run = subprocess.run([binary, str(path)], capture_output=True, text=True, timeout=30)
    assert run.returncode == 0, run.stderr
    assert "Successfully Parsed XML" in run.stdout
    assert "root Link: base has 1 child(ren)" in run.stdout
    links = re.findall(r"child\(\d+\):\s+(\S+)", run.stdout)
    n = any_robot.params.snake.joint_count
    assert len(links) == 5 + 2 + 2 + 2 * n + 1  # SHER, tool + snake base, dummies, snake, tip
    assert links[-1] == "tip"


def test_write_urdf(robot, tmp_path):
    path = write_urdf(robot.params, tmp_path / "robot.urdf")
    assert path.read_text(encoding="utf-8") == to_urdf(robot.params)


def test_name_collision_is_a_parameter_error(reference_text, write_params):
    path = write_params(reference_text.replace('name = "sher_x"', 'name = "tip"'))
    with pytest.raises(ParameterError, match="tip") as info:
        to_urdf(Robot.from_file(path).params)
    assert info.value.field == "joints.name"


# ---- coupling ------------------------------------------------------------------------------

def test_coupling_matrix(robot):
    C = coupling_matrix(robot.params)
    n = robot.params.snake.joint_count
    assert C.shape == (7 + 2 * n, 7)
    np.testing.assert_array_equal(C[:7], np.eye(7))
    # the virtual joints of one DoF add up to it: each of the 2n/2 = n turns q/n
    names = full_joint_names(robot.params)
    yaw = [i for i, name in enumerate(names) if name.startswith("snake_yaw_")]
    pitch = [i for i, name in enumerate(names) if name.startswith("snake_pitch_")]
    assert len(yaw) == len(pitch) == n
    np.testing.assert_allclose(C[yaw].sum(axis=0), np.eye(7)[5], rtol=0, atol=1e-15)
    np.testing.assert_allclose(C[pitch].sum(axis=0), np.eye(7)[6], rtol=0, atol=1e-15)


def test_virtual_joint_values(robot):
    rng = np.random.default_rng(4)
    Q = rng.uniform(robot.lower, robot.upper, (5, 7))
    C = coupling_matrix(robot.params)
    np.testing.assert_allclose(virtual_joint_values(robot.params, Q), Q @ C.T, rtol=0, atol=0)
    np.testing.assert_allclose(virtual_joint_values(robot.params, Q[0]), C @ Q[0], atol=0)
    order = list(reversed(full_joint_names(robot.params)))
    np.testing.assert_allclose(virtual_joint_values(robot.params, Q[0], order),
                               (C @ Q[0])[::-1], atol=0)


@pytest.mark.parametrize("q, field", [(np.zeros(6), "q"), (np.full(7, np.nan), "q"),
                                      (np.zeros((2, 3, 7)), "q"), ("abcdefg", "q"),
                                      ([[0.0] * 7, [0.0] * 6], "q")])
def test_virtual_joint_values_errors(robot, q, field):
    with pytest.raises(ValueError, match=f"^{field}: "):
        virtual_joint_values(robot.params, q)


def test_coupling_unknown_joint(robot):
    with pytest.raises(ValueError, match="joint_order.*'elbow'"):
        coupling_matrix(robot.params, ["sher_x", "elbow"])


def test_pinocchio_joint_order_rejects_floating_base(robot):
    model = pin.buildModelFromXML(to_urdf(robot.params), pin.JointModelFreeFlyer())
    with pytest.raises(ValueError, match="coordinates"):
        pinocchio_joint_order(model)


@pytest.mark.parametrize("replace", [
    {"joint_count = 12": "joint_count = 4"},
    {"joint_count = 12": "joint_count = 8", "link_length = 0.00015": "link_length = 0.0",
     "tip_length = 0.0005": "tip_length = 0.0"},
    {"rolling_radius = 0.00005": "rolling_radius = 0.0002", "radius = 0.00045":
     "radius = 0.0006"},
], ids=["4-joints", "8-joints-no-links", "big-rolling-radius"])
def test_snake_variants_match_pinocchio(reference_text, write_params, replace):
    text = reference_text
    for old, new in replace.items():
        assert old in text
        text = text.replace(old, new)
    robot = Robot.from_file(write_params(text))
    model = pin.buildModelFromXML(to_urdf(robot.params))
    data = model.createData()
    C = coupling_matrix(robot.params, pinocchio_joint_order(model))
    tip = model.getFrameId("tip", pin.FrameType.BODY)
    assert model.nq == 7 + 2 * robot.params.snake.joint_count
    for q in np.random.default_rng(5).uniform(robot.lower, robot.upper, (20, 7)):
        pin.framesForwardKinematics(model, data, C @ q)
        np.testing.assert_allclose(data.oMf[tip].homogeneous, robot.forward(q), rtol=0,
                                   atol=1e-12)
        J = pin.computeFrameJacobian(model, data, C @ q, tip, pin.LOCAL_WORLD_ALIGNED) @ C
        np.testing.assert_allclose(J, robot.jacobian(q), rtol=0, atol=1e-11)
