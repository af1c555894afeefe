"""Gazebo-ready URDF: the robot's URDF (``to_urdf``) plus what Gazebo and ros2_control need.

Added to the kinematic URDF, nothing in it changed:

- a ``world`` link with the fixed joint ``world_to_base``, so Gazebo holds SHER's base;
- a tiny inertial on every link that has none (the snake DoF's dummy links; Gazebo drops
  massless links, and with them the joints of ``snake_yaw`` and ``snake_pitch``);
- ``<ros2_control>`` (``type="system"``, Gazebo Sim's ``gz_ros2_control/GazeboSimSystem``): a
  velocity command interface (min/max = the speed limits) and position and velocity state
  interfaces for the 7 actuated joints; the 2n virtual snake joints listed as mimic joints of
  their DoF (``mimic="true"`` and the ``mimic``/``multiplier`` parameters that older
  gz_ros2_control releases read);
- a force/torque sensor on the fixed joint ``tool_mount`` (SHER's tilt link to the tool, so it
  measures everything the tissue does to the instrument): ``<gazebo reference="tool_mount">``
  with ``<sensor type="force_torque">``, fixed-joint lumping disabled so the joint survives the
  URDF-to-SDF conversion;
- the ``gz_ros2_control`` system plugin with the controllers file (see :func:`controllers_yaml`).
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

from ..model.fields import ParameterError, check_number
from ..model.params import RobotParams
from .coupling import virtual_joints
from .urdf import to_urdf
from .xmlfmt import num

#: Inertial given to links that have none (kg, kg m²): negligible, but non-zero for Gazebo.
DUMMY_MASS = 1e-6
DUMMY_INERTIA = 1e-12
#: The F/T sensor's joint and rate (Hz).
FT_JOINT = "tool_mount"
FT_RATE = 1000.0
#: ros2_control hardware plugin of Gazebo Sim and its Gazebo system plugin.
HARDWARE_PLUGIN = "gz_ros2_control/GazeboSimSystem"
GAZEBO_PLUGIN = ("gz_ros2_control-system", "gz_ros2_control::GazeboSimROS2ControlPlugin")


def _param(parent: ET.Element, name: str, value) -> None:
    ET.SubElement(parent, "param", name=name).text = str(value)


def _add_world(robot: ET.Element) -> None:
    ET.SubElement(robot, "link", name="world")
    joint = ET.SubElement(robot, "joint", name="world_to_base", type="fixed")
    ET.SubElement(joint, "parent", link="world")
    ET.SubElement(joint, "child", link="base")
    ET.SubElement(joint, "origin", xyz="0 0 0", rpy="0 0 0")


def _add_missing_inertials(robot: ET.Element) -> None:
    # Links with a fixed joint to their parent are lumped by Gazebo; the movable joints' child
    # links must weigh something. ``world`` and ``base`` are fixed to the ground.
    for link in robot.findall("link"):
        if link.get("name") in ("world", "base") or link.find("inertial") is not None:
            continue
        inertial = ET.SubElement(link, "inertial")
        ET.SubElement(inertial, "origin", xyz="0 0 0", rpy="0 0 0")
        ET.SubElement(inertial, "mass", value=num(DUMMY_MASS))
        ET.SubElement(inertial, "inertia", ixx=num(DUMMY_INERTIA), ixy="0", ixz="0",
                      iyy=num(DUMMY_INERTIA), iyz="0", izz=num(DUMMY_INERTIA))


def _add_ros2_control(robot: ET.Element, params: RobotParams) -> None:
    control = ET.SubElement(robot, "ros2_control", name="SheIrisSystem", type="system")
    ET.SubElement(ET.SubElement(control, "hardware"), "plugin").text = HARDWARE_PLUGIN
    for name, lim in zip(params.joint_names, params.limits):
        joint = ET.SubElement(control, "joint", name=name)
        command = ET.SubElement(joint, "command_interface", name="velocity")
        _param(command, "min", num(-lim.velocity))
        _param(command, "max", num(lim.velocity))
        position = ET.SubElement(joint, "state_interface", name="position")
        _param(position, "initial_value", "0.0")
        ET.SubElement(joint, "state_interface", name="velocity")
    for v in virtual_joints(params):
        joint = ET.SubElement(control, "joint", name=v.name, mimic="true")
        _param(joint, "mimic", v.master)
        _param(joint, "multiplier", num(v.multiplier))
        ET.SubElement(joint, "state_interface", name="position")
        ET.SubElement(joint, "state_interface", name="velocity")


def _add_ft_sensor(robot: ET.Element) -> None:
    gazebo = ET.SubElement(robot, "gazebo", reference=FT_JOINT)
    ET.SubElement(gazebo, "disableFixedJointLumping").text = "true"
    ET.SubElement(gazebo, "preserveFixedJoint").text = "true"
    sensor = ET.SubElement(gazebo, "sensor", name="tool_force_torque", type="force_torque")
    ET.SubElement(sensor, "always_on").text = "true"
    ET.SubElement(sensor, "update_rate").text = num(FT_RATE)
    ET.SubElement(sensor, "visualize").text = "false"
    ET.SubElement(sensor, "topic").text = "tool/wrench"
    ft = ET.SubElement(sensor, "force_torque")
    ET.SubElement(ft, "frame").text = "child"
    ET.SubElement(ft, "measure_direction").text = "child_to_parent"


def _add_gazebo_plugin(robot: ET.Element, controllers: str) -> None:
    gazebo = ET.SubElement(robot, "gazebo")
    plugin = ET.SubElement(gazebo, "plugin", filename=GAZEBO_PLUGIN[0], name=GAZEBO_PLUGIN[1])
    ET.SubElement(plugin, "parameters").text = controllers


def to_gazebo_urdf(params: RobotParams, controllers: str = "controllers.yaml") -> str:
    """The Gazebo-ready URDF (XML text) of ``params``; ``controllers`` is the path (or
    ``$(find pkg)/...`` substitution) of the ros2_control controllers file."""
    if not isinstance(controllers, str) or not controllers.strip():
        raise ValueError(f"controllers: expected a path to the controllers YAML (got "
                         f"{controllers!r})")
    robot = ET.fromstring(to_urdf(params))
    robot.append(ET.Comment(" Gazebo (gz sim) and ros2_control additions: "
                            "sheris.description.gazebo "))
    _add_world(robot)
    _add_missing_inertials(robot)
    _add_ros2_control(robot, params)
    _add_ft_sensor(robot)
    _add_gazebo_plugin(robot, controllers)
    ET.indent(robot)
    return '<?xml version="1.0"?>\n' + ET.tostring(robot, encoding="unicode") + "\n"


def controllers_yaml(params: RobotParams, update_rate: float = 1000.0) -> str:
    """ros2_control controller manager configuration: a joint state broadcaster and a
    ``JointGroupVelocityController`` over the 7 joints (commands in m/s and rad/s), updated
    at ``update_rate`` (Hz, a whole number: the controller manager reads an integer)."""
    if not check_number("update_rate", update_rate, positive=True).is_integer():
        raise ParameterError("update_rate", "must be a whole number of Hz", update_rate)
    joints = "\n".join(f"      - {name}" for name in params.joint_names)
    return (f"controller_manager:\n  ros__parameters:\n    update_rate: {num(update_rate)}\n"
            "    joint_state_broadcaster:\n"
            "      type: joint_state_broadcaster/JointStateBroadcaster\n"
            "    velocity_controller:\n"
            "      type: velocity_controllers/JointGroupVelocityController\n\n"
            f"velocity_controller:\n  ros__parameters:\n    joints:\n{joints}\n")


def write_gazebo_urdf(params: RobotParams, path: str | Path,
                      controllers: str | None = None) -> Path:
    """Write the Gazebo URDF to ``path`` and the controllers file beside it
    (``<stem>_controllers.yaml``, referenced from the URDF by absolute path unless
    ``controllers`` names another). Returns the URDF's path."""
    path = Path(path)
    yaml_path = path.with_name(f"{path.stem}_controllers.yaml")
    if controllers is None:
        controllers = str(yaml_path.resolve())
        yaml_path.write_text(controllers_yaml(params), encoding="utf-8")
    path.write_text(to_gazebo_urdf(params, controllers), encoding="utf-8")
    return path
