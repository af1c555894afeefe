"""URDF of SHER + I²RIS generated from the parameter file (for ROS tools and Pinocchio).

Convention (docs/kinematics.md, "URDF"): ``base`` -> SHER's 5 joints (names, origins, axes and
limits from the file; child links ``<joint>_link``) -> fixed ``tool_mount`` -> ``tool`` (S0,
carries the shaft) -> fixed ``shaft`` (shaft_length along z) -> ``snake_base`` (S) -> the 2n
virtual revolute joints ``snake_yaw_01a, snake_yaw_01b, snake_pitch_02a, ...`` (child links
``<joint>_link``), each ``<mimic>`` of its snake DoF with multiplier 1/n -> fixed ``tip_mount``
-> ``tip`` (T). The two snake DoF are real revolute joints from ``snake_base`` to massless
dummy links (``<dof>_link``) on a side branch, so a joint state of the 7 actuated joints drives
the whole model in robot_state_publisher. The translations of the snake sit in the joint
origins, so every virtual joint's child frame is that joint's frame in ``Robot.link_frames``.

Masses, efforts and colours are not in the parameter file and are not used by the kinematics:
the snake and shaft masses follow from their cylinders at a nominal density, the rest are small
nominal values that keep the inertias valid.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from pathlib import Path

from ..model.fields import ParameterError
from ..model.params import Origin, RobotParams
from .coupling import virtual_joints
from .xmlfmt import num, vec

#: Nominal density of the shaft and snake (stainless steel / nitinol order), kg/m³.
DENSITY = 7900.0
#: Nominal mass (kg) and principal inertia (kg m²) of each SHER link (not in the parameter file).
SHER_LINK_MASS = 0.01
SHER_LINK_INERTIA = 1e-6
#: Nominal effort limits (URDF requires one): N for the stages, N m for the rotations.
EFFORT_PRISMATIC = 10.0
EFFORT_REVOLUTE = 1.0
EFFORT_SNAKE = 0.05

_MATERIALS = {"shaft": (0.6, 0.6, 0.65, 1.0), "snake": (0.85, 0.65, 0.2, 1.0),
              "tip": (0.8, 0.1, 0.1, 1.0)}


def _origin(parent: ET.Element, xyz=(0.0, 0.0, 0.0), rpy=(0.0, 0.0, 0.0)) -> None:
    ET.SubElement(parent, "origin", xyz=vec(xyz), rpy=vec(rpy))


def _inertial(link: ET.Element, mass: float, ixx: float, iyy: float, izz: float,
              z: float = 0.0) -> None:
    inertial = ET.SubElement(link, "inertial")
    _origin(inertial, (0.0, 0.0, z))
    ET.SubElement(inertial, "mass", value=num(mass))
    ET.SubElement(inertial, "inertia", ixx=num(ixx), ixy="0", ixz="0", iyy=num(iyy),
                  iyz="0", izz=num(izz))


def _sphere_inertial(link: ET.Element, radius: float) -> None:
    """The inertial of a solid sphere of ``radius`` (m) about the link origin."""
    mass = DENSITY * 4.0 / 3.0 * math.pi * radius ** 3
    i = 0.4 * mass * radius ** 2
    _inertial(link, mass, i, i, i)


def _cylinder_link(robot: ET.Element, name: str, radius: float, length: float,
                   material: str) -> None:
    """A link carrying a solid cylinder from its origin along +z (inertia about its centre)."""
    link = ET.SubElement(robot, "link", name=name)
    if length <= 0.0:  # a zero-length segment: no geometry, the inertia of a sphere of `radius`
        _sphere_inertial(link, radius)
        return
    mass = DENSITY * math.pi * radius ** 2 * length
    ixx = mass * (3.0 * radius ** 2 + length ** 2) / 12.0
    _inertial(link, mass, ixx, ixx, 0.5 * mass * radius ** 2, z=0.5 * length)
    for tag in ("visual", "collision"):
        el = ET.SubElement(link, tag)
        _origin(el, (0.0, 0.0, 0.5 * length))
        geometry = ET.SubElement(el, "geometry")
        ET.SubElement(geometry, "cylinder", radius=num(radius), length=num(length))
        if tag == "visual":
            ET.SubElement(el, "material", name=material)


def _joint(robot: ET.Element, name: str, jtype: str, parent: str, child: str,
           origin: Origin | None = None, xyz=(0.0, 0.0, 0.0), axis=None, limits=None,
           effort: float = 0.0, mimic: tuple[str, float] | None = None) -> None:
    joint = ET.SubElement(robot, "joint", name=name, type=jtype)
    ET.SubElement(joint, "parent", link=parent)
    ET.SubElement(joint, "child", link=child)
    if origin is not None:
        _origin(joint, origin.xyz, origin.rpy)
    else:
        _origin(joint, xyz)
    if axis is not None:
        ET.SubElement(joint, "axis", xyz=vec(axis))
    if limits is not None:
        lower, upper, velocity = limits
        ET.SubElement(joint, "limit", lower=num(lower), upper=num(upper), effort=num(effort),
                      velocity=num(velocity))
    if mimic is not None:
        ET.SubElement(joint, "mimic", joint=mimic[0], multiplier=num(mimic[1]), offset="0")


def _check_names(params: RobotParams) -> None:
    # Joint and link names share one namespace in Pinocchio's frames: no collisions allowed.
    fixed = {"base", "tool", "snake_base", "tip", "tool_mount", "shaft", "tip_mount"}
    joints = list(params.joint_names) + [v.name for v in virtual_joints(params)]
    taken = set(fixed)
    for name in joints:
        if name in taken or f"{name}_link" in taken:
            raise ParameterError("joints.name", "collides with a name of the generated URDF",
                                 name)
        taken |= {name, f"{name}_link"}


def to_urdf(params: RobotParams) -> str:
    """The URDF (XML text) of the robot described by ``params``. Units m, rad, kg."""
    _check_names(params)
    robot = ET.Element("robot", name=params.name)
    robot.append(ET.Comment(f" generated by sheris from {params.source}; do not edit "))
    for name, rgba in _MATERIALS.items():
        ET.SubElement(ET.SubElement(robot, "material", name=name), "color", rgba=vec(rgba))

    ET.SubElement(robot, "link", name="base")
    parent = "base"
    for joint in params.joints:
        child = f"{joint.name}_link"
        link = ET.SubElement(robot, "link", name=child)
        _inertial(link, SHER_LINK_MASS, SHER_LINK_INERTIA, SHER_LINK_INERTIA, SHER_LINK_INERTIA)
        lim = joint.limits
        effort = EFFORT_PRISMATIC if joint.type == "prismatic" else EFFORT_REVOLUTE
        _joint(robot, joint.name, joint.type, parent, child, origin=joint.origin, axis=joint.axis,
               limits=(lim.lower, lim.upper, lim.velocity), effort=effort)
        parent = child

    tool, snake = params.tool, params.snake
    _cylinder_link(robot, "tool", tool.shaft_radius, tool.shaft_length, "shaft")
    _joint(robot, "tool_mount", "fixed", parent, "tool", origin=tool.mount)
    _cylinder_link(robot, "snake_base", snake.radius, 0.0, "snake")  # a frame: sphere inertia
    _joint(robot, "shaft", "fixed", "tool", "snake_base", xyz=(0.0, 0.0, tool.shaft_length))

    # The two snake DoF: masters of the mimic joints, on a side branch that moves nothing.
    for name, axis, lim in ((snake.yaw_name, (0.0, 1.0, 0.0), snake.yaw),
                            (snake.pitch_name, (1.0, 0.0, 0.0), snake.pitch)):
        ET.SubElement(robot, "link", name=f"{name}_link")
        _joint(robot, name, "revolute", "snake_base", f"{name}_link", axis=axis,
               limits=(lim.lower, lim.upper, lim.velocity), effort=EFFORT_SNAKE)

    virtual = virtual_joints(params)
    master_limits = {snake.yaw_name: snake.yaw, snake.pitch_name: snake.pitch}
    parent = "snake_base"
    for i, v in enumerate(virtual):
        # Each link reaches to the next joint (or, for the last one, to the tip).
        length = virtual[i + 1].offset if i + 1 < len(virtual) else \
            snake.link_length + snake.tip_length
        child = f"{v.name}_link"
        _cylinder_link(robot, child, snake.radius, length, "snake")
        lim = master_limits[v.master]
        _joint(robot, v.name, "revolute", parent, child, xyz=(0.0, 0.0, v.offset), axis=v.axis,
               limits=(lim.lower * v.multiplier, lim.upper * v.multiplier,
                       lim.velocity * v.multiplier),
               effort=EFFORT_SNAKE, mimic=(v.master, v.multiplier))
        parent = child

    tip = ET.SubElement(robot, "link", name="tip")
    _sphere_inertial(tip, snake.radius)
    visual = ET.SubElement(tip, "visual")
    _origin(visual)
    ET.SubElement(ET.SubElement(visual, "geometry"), "sphere", radius=num(snake.radius))
    ET.SubElement(visual, "material", name="tip")
    _joint(robot, "tip_mount", "fixed", parent, "tip",
           xyz=(0.0, 0.0, snake.link_length + snake.tip_length))

    ET.indent(robot)
    return '<?xml version="1.0"?>\n' + ET.tostring(robot, encoding="unicode") + "\n"


def write_urdf(params: RobotParams, path: str | Path) -> Path:
    """Write :func:`to_urdf` to ``path``; returns the path."""
    path = Path(path)
    path.write_text(to_urdf(params), encoding="utf-8")
    return path
