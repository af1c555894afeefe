"""The Gazebo-ready URDF: parsed by urdfdom (Pinocchio's loader, and check_urdf when
installed), ros2_control velocity interfaces, the F/T sensor, kinematics unchanged."""

from __future__ import annotations

import shutil
import subprocess
import xml.etree.ElementTree as ET

import numpy as np
import pinocchio as pin
import pytest

from sheris.description import coupling_matrix, pinocchio_joint_order
from sheris.description.gazebo import (controllers_yaml, to_gazebo_urdf, write_gazebo_urdf)

from .conftest import random_configurations


@pytest.fixture(scope="module")
def urdf(robot) -> str:
    return to_gazebo_urdf(robot.params)


def test_urdfdom_parses_it_and_the_kinematics_are_the_cores(robot, urdf):
    """Pinocchio builds the model through urdfdom; its tip frame equals Robot.forward for
    random configurations (the Gazebo additions changed nothing of the chain)."""
    model = pin.buildModelFromXML(urdf)
    data = model.createData()
    C = coupling_matrix(robot.params, pinocchio_joint_order(model))
    tip = model.getFrameId("tip")
    for q in random_configurations(robot, 5):
        pin.framesForwardKinematics(model, data, C @ q)
        np.testing.assert_allclose(data.oMf[tip].homogeneous, robot.forward(q), atol=1e-12)
    # Every movable link weighs something (Gazebo drops massless ones and their joints).
    for i in range(1, model.njoints):
        assert model.inertias[i].mass > 0.0, model.names[i]


def test_check_urdf_accepts_it(robot, tmp_path):
    """Debian's urdfdom check_urdf (package liburdfdom-tools) parses the file."""
    binary = shutil.which("check_urdf")
    if binary is None:
        pytest.skip("check_urdf not installed (Debian package liburdfdom-tools)")
    path = write_gazebo_urdf(robot.params, tmp_path / "sher_iris_gazebo.urdf")
    out = subprocess.run([binary, str(path)], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert "Successfully Parsed XML" in out.stdout
    assert "root Link: world" in out.stdout


def test_ros2_control_velocity_interfaces_for_the_seven_joints(robot, urdf):
    root = ET.fromstring(urdf)
    (control,) = root.findall("ros2_control")
    assert control.get("type") == "system"
    assert control.find("hardware/plugin").text == "gz_ros2_control/GazeboSimSystem"
    joints = {j.get("name"): j for j in control.findall("joint")}
    urdf_joints = {j.get("name"): j for j in root.findall("joint")}
    for name, vmax in zip(robot.joint_names, robot.velocity_limit):
        j = joints[name]
        (command,) = j.findall("command_interface")
        assert command.get("name") == "velocity"
        params = {p.get("name"): float(p.text) for p in command.findall("param")}
        assert params == {"min": -vmax, "max": vmax}
        assert [s.get("name") for s in j.findall("state_interface")] == ["position", "velocity"]
        assert urdf_joints[name].get("type") in ("prismatic", "revolute")
    virtual = [n for n in joints if n not in robot.joint_names]
    assert len(virtual) == 24
    for name in virtual:
        j = joints[name]
        assert j.get("mimic") == "true" and not j.findall("command_interface")
        params = {p.get("name"): p.text for p in j.findall("param")}
        assert params["mimic"] in robot.joint_names[5:]
        assert float(params["multiplier"]) == pytest.approx(1 / 12)
        assert urdf_joints[name].find("mimic").get("joint") == params["mimic"]


def test_force_torque_sensor_on_the_tool_joint(urdf):
    root = ET.fromstring(urdf)
    joints = {j.get("name"): j for j in root.findall("joint")}
    refs = [g for g in root.findall("gazebo") if g.get("reference") == "tool_mount"]
    assert len(refs) == 1
    g = refs[0]
    assert joints["tool_mount"].get("type") == "fixed"
    assert joints["tool_mount"].find("child").get("link") == "tool"
    assert g.find("disableFixedJointLumping").text == "true"
    sensor = g.find("sensor")
    assert sensor.get("type") == "force_torque"
    assert float(sensor.find("update_rate").text) == 1000.0
    assert sensor.find("force_torque/frame").text == "child"
    plugins = [p for g in root.findall("gazebo") for p in g.findall("plugin")]
    assert [p.get("filename") for p in plugins] == ["gz_ros2_control-system"]
    assert plugins[0].find("parameters").text == "controllers.yaml"


def test_world_link_holds_the_base(urdf):
    root = ET.fromstring(urdf)
    joints = {j.get("name"): j for j in root.findall("joint")}
    assert joints["world_to_base"].get("type") == "fixed"
    assert joints["world_to_base"].find("parent").get("link") == "world"


def test_written_with_its_controllers_file(robot, tmp_path):
    path = write_gazebo_urdf(robot.params, tmp_path / "robot.urdf")
    yaml_path = tmp_path / "robot_controllers.yaml"
    text = yaml_path.read_text()
    assert text == controllers_yaml(robot.params)
    assert "velocity_controllers/JointGroupVelocityController" in text
    for name in robot.joint_names:
        assert f"      - {name}\n" in text
    root = ET.fromstring(path.read_text())
    plugin = root.find("gazebo/plugin")
    assert plugin.find("parameters").text == str(yaml_path.resolve())
    with pytest.raises(ValueError, match="controllers"):
        to_gazebo_urdf(robot.params, " ")


def test_controllers_update_rate(robot):
    assert "    update_rate: 500\n" in controllers_yaml(robot.params, 500)
    for bad in (0, -1000.0, float("nan"), 333.3, True, "1000"):
        with pytest.raises(ValueError, match="update_rate"):
            controllers_yaml(robot.params, bad)
