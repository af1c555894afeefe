"""MJCF (MuJoCo XML) of SHER + I²RIS in the eye, generated from the robot's parameter file.

Two snake models, both with the 7 actuated joints velocity-controlled (``<velocity>`` actuators,
``ctrlrange`` = the speed limits, ``forcerange`` bounding the drive, joint ``range`` = the
position limits) and the two snake DoF as hinges at the snake base on a side branch (as in
the URDF), carrying their actuators and inertia:

- ``"kinematic"`` (default, the lean one): the 2n virtual joints are not integrated but placed
  exactly from the kinematics core (``Robot.link_frames``) as mocap bodies, so every virtual
  joint equals ``q / n`` to rounding and the tip is the core's tip.
- ``"coupled"`` (the baseline): the 2n virtual hinges are simulated, each tied to its DoF's
  hinge by a stiff joint equality constraint.

The eye is one body (fixed, or on a ball joint with a rotational spring when the eye may turn
in its orbit): sclera, retina cap, lens, light pipe, trocars. Contact with the tissue is not
MuJoCo collision: the sclera and retina forces are spring models applied each step by
``sheris.sim.Simulation`` (collisions are off). Gravity is off: SHER's controllers compensate it.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET

import mujoco
import numpy as np

from ..description.coupling import virtual_joints
from ..description.xmlfmt import num, vec
from ..geometry import origin_matrix
from ..geometry.meshes import sphere_cap
from ..kinematics.robot import Robot
from .options import SimOptions

#: Velocity-loop gains: N s/m (stages), N m s/rad (roll, tilt), N m s/rad (snake DoF). Stiff, as
#: SHER's lead-screw stages are not backdrivable; the tissue's mN forces barely load them.
KV_PRISMATIC = 2.0e4
KV_REVOLUTE = 200.0
KV_SNAKE = 1.0
#: The drive saturates at this multiple of kv * speed limit.
FORCE_MARGIN = 1.5
#: Nominal link mass (kg) and inertia (kg m²); the armature (kv * lag) dominates the dynamics.
LINK_MASS = 0.01
LINK_INERTIA = 1e-6
#: Virtual snake hinges of the coupled model: small nominal inertia (the real links weigh ~1 µg,
#: below what the solver can resolve) and the equality softness that keeps them within 1e-6 rad.
VIRTUAL_MASS = 1e-6
VIRTUAL_INERTIA = 1e-12
VIRTUAL_ARMATURE = 1e-6
EQUALITY_SOLREF = "0.002 1"
EQUALITY_SOLIMP = "0.999 0.9999 0.0001"
#: Joint-limit softness: time constant 2 ms (the stiffest MuJoCo allows at a 1 ms step), full
#: impedance. A joint hitting its limit at full speed overshoots by its speed x ~1 ms and
#: settles within 1e-7 of it.
LIMIT_SOLREF = "0.002 1"
LIMIT_SOLIMP = "0.9999 0.99999 0.0001"
#: Constraint solver tolerance of the coupled model: the default (1e-8) leaves the stiff
#: equality chain chattering at ~1e-6 rad at rest.
COUPLED_TOLERANCE = "1e-12"
#: Geom group of the see-through tissue (sclera, lens), so a view can hide it.
TRANSLUCENT_GROUP = 2
#: The eyeball (7.5 g sphere) turning about its centre.
EYE_MASS = 7.5e-3

COLOURS = {
    "shaft": (0.72, 0.72, 0.76, 1.0), "snake": (0.85, 0.65, 0.2, 1.0), "tip": (0.9, 0.1, 0.1, 1.0),
    "holder": (0.3, 0.3, 0.35, 1.0), "sclera": (0.95, 0.93, 0.88, 0.18),
    "retina": (0.85, 0.35, 0.22, 1.0), "lens": (0.6, 0.8, 1.0, 0.2),
    "light_pipe": (0.9, 0.9, 0.6, 1.0), "trocar": (0.2, 0.45, 0.9, 1.0),
}


def _quat(R) -> str:
    """MuJoCo quaternion (w, x, y, z) of a rotation matrix."""
    q = np.empty(4)
    mujoco.mju_mat2Quat(q, np.asarray(R, dtype=float).ravel())
    return vec(q)


def _inertial(body: ET.Element, mass: float, inertia: float) -> None:
    ET.SubElement(body, "inertial", pos="0 0 0", mass=num(mass), diaginertia=vec([inertia] * 3))


def _cylinder(body: ET.Element, name: str, radius: float, length: float, material: str) -> None:
    if length > 0.0:
        ET.SubElement(body, "geom", name=name, type="cylinder", size=num(radius),
                      fromto=vec([0, 0, 0, 0, 0, length]), material=material)


def _retina_mesh(asset: ET.Element, radius: float, polar_from: float) -> None:
    """A spherical cap (polar angle ``polar_from``..pi from +z) with inward-facing triangles, so
    the fundus is seen from inside the eye (from the microscope)."""
    verts, faces = sphere_cap(radius, polar_from, inward=True)
    ET.SubElement(asset, "mesh", name="retina", vertex=vec(verts),
                  face=" ".join(f"{a} {b} {c}" for a, b, c in faces), inertia="shell")


def _eye(world: ET.Element, asset: ET.Element, robot: Robot, options: SimOptions) -> None:
    eye = robot.eye
    centre = eye.centre_in_base
    body = ET.SubElement(world, "body", name="eye", pos=vec(centre))
    if options.eye_rotation:
        ET.SubElement(body, "joint", name="eye_orbit", type="ball",
                      stiffness=num(options.eye_stiffness), damping=num(options.eye_damping))
        _inertial(body, EYE_MASS, 0.4 * EYE_MASS * eye.radius ** 2)
    ET.SubElement(body, "site", name="eye_centre", pos="0 0 0", size="0.0002")
    ET.SubElement(body, "geom", name="sclera", type="sphere", size=num(eye.radius),
                  material="sclera", group=str(TRANSLUCENT_GROUP))
    # Retina: from just behind the trocars (the ora serrata) to the posterior pole.
    polar = math.acos(float(eye.to_eye(eye.instrument_trocar_in_base)[2]) / eye.radius)
    _retina_mesh(asset, 0.997 * eye.radius, polar + 0.15)
    ET.SubElement(body, "geom", name="retina", type="mesh", mesh="retina", material="retina")
    ET.SubElement(body, "geom", name="lens", type="ellipsoid", size=vec(eye.lens_semi_axes),
                  pos=vec(eye.lens_centre_in_base - centre), material="lens",
                  group=str(TRANSLUCENT_GROUP))
    pipe_trocar = eye.light_pipe_trocar_in_base - centre
    direction = eye.light_pipe_direction
    ET.SubElement(body, "geom", name="light_pipe", type="capsule", size=num(eye.light_pipe_radius),
                  fromto=vec(np.concatenate([pipe_trocar - 0.015 * direction,
                                             eye.light_pipe_tip_in_base - centre])),
                  material="light_pipe")
    for name, point in (("instrument_trocar", eye.instrument_trocar_in_base - centre),
                        ("light_pipe_trocar", pipe_trocar)):
        normal = point / np.linalg.norm(point)
        ET.SubElement(body, "site", name=name, pos=vec(point), size="0.0002")
        ET.SubElement(body, "geom", name=f"{name}_hub", type="cylinder", size="0.0011",
                      fromto=vec(np.concatenate([point - 0.0001 * normal,
                                                 point + 0.0004 * normal])),
                      material="trocar")


def _sher(world: ET.Element, robot: Robot, options: SimOptions) -> ET.Element:
    """SHER's 5 joints and the tool; returns the tool body (frame S0)."""
    p = robot.params
    parent = world
    for joint in p.joints:
        T = origin_matrix(joint.origin)
        body = ET.SubElement(parent, "body", name=f"{joint.name}_link", pos=vec(T[:3, 3]),
                             quat=_quat(T[:3, :3]))
        kv = KV_PRISMATIC if joint.type == "prismatic" else KV_REVOLUTE
        ET.SubElement(body, "joint", name=joint.name,
                      type="slide" if joint.type == "prismatic" else "hinge",
                      axis=vec(joint.axis), range=vec([joint.limits.lower, joint.limits.upper]),
                      armature=num(kv * options.actuator_lag))
        _inertial(body, LINK_MASS, LINK_INERTIA)
        parent = body
    T = origin_matrix(p.tool.mount)
    tool = ET.SubElement(parent, "body", name="tool", pos=vec(T[:3, 3]), quat=_quat(T[:3, :3]))
    _inertial(tool, LINK_MASS, LINK_INERTIA)
    # The tool holder: a short dark sleeve behind S0, so the shaft is seen to come from SHER.
    ET.SubElement(tool, "geom", name="holder", type="cylinder", size="0.003",
                  fromto="0 0 -0.012 0 0 0", material="holder")
    _cylinder(tool, "shaft", p.tool.shaft_radius, p.tool.shaft_length, "shaft")
    ET.SubElement(tool, "site", name="snake_base", pos=vec([0, 0, p.tool.shaft_length]),
                  size="0.0002")
    return tool


def _snake_dofs(tool: ET.Element, robot: Robot, options: SimOptions) -> None:
    """The two snake DoF as hinges at the snake base, on a side branch (as in the URDF)."""
    snake = robot.params.snake
    branch = ET.SubElement(tool, "body", name="snake_dofs",
                           pos=vec([0, 0, robot.params.tool.shaft_length]))
    for name, axis, lim in ((snake.yaw_name, (0, 1, 0), snake.yaw),
                            (snake.pitch_name, (1, 0, 0), snake.pitch)):
        body = ET.SubElement(branch, "body", name=f"{name}_dof")
        ET.SubElement(body, "joint", name=name, type="hinge", axis=vec(axis),
                      range=vec([lim.lower, lim.upper]),
                      armature=num(KV_SNAKE * options.actuator_lag))
        _inertial(body, VIRTUAL_MASS, VIRTUAL_INERTIA)


def _snake_links(robot: Robot) -> list[tuple[str, float]]:
    """(body name, geometry length) of each virtual joint's link: it reaches the next joint, or
    for the last one the tip (the URDF's convention)."""
    snake = robot.params.snake
    virtual = virtual_joints(robot.params)
    out = []
    for i, v in enumerate(virtual):
        last = i + 1 == len(virtual)
        length = snake.link_length + snake.tip_length if last else virtual[i + 1].offset
        out.append((f"{v.name}_link", length))
    return out


def _tip_geoms(body: ET.Element, robot: Robot) -> None:
    ET.SubElement(body, "geom", name="tip", type="sphere", size=num(robot.params.snake.radius),
                  material="tip")
    ET.SubElement(body, "site", name="tip", pos="0 0 0", size="0.0002")


def _coupled_snake(tool: ET.Element, equality: ET.Element, robot: Robot) -> None:
    p = robot.params
    snake_base = ET.SubElement(tool, "body", name="snake_base",
                               pos=vec([0, 0, p.tool.shaft_length]))
    _inertial(snake_base, VIRTUAL_MASS, VIRTUAL_INERTIA)
    parent = snake_base
    masters = {p.snake.yaw_name: p.snake.yaw, p.snake.pitch_name: p.snake.pitch}
    for v, (link, length) in zip(virtual_joints(p), _snake_links(robot)):
        body = ET.SubElement(parent, "body", name=link, pos=vec([0, 0, v.offset]))
        lim = masters[v.master]
        ET.SubElement(body, "joint", name=v.name, type="hinge", axis=vec(v.axis),
                      range=vec([lim.lower * v.multiplier, lim.upper * v.multiplier]),
                      armature=num(VIRTUAL_ARMATURE))
        _inertial(body, VIRTUAL_MASS, VIRTUAL_INERTIA)
        _cylinder(body, f"{link}_geom", p.snake.radius, length, "snake")
        ET.SubElement(equality, "joint", joint1=v.name, joint2=v.master,
                      polycoef=vec([0, v.multiplier, 0, 0, 0]), solref=EQUALITY_SOLREF,
                      solimp=EQUALITY_SOLIMP)
        parent = body
    tip = ET.SubElement(parent, "body", name="tip",
                        pos=vec([0, 0, p.snake.link_length + p.snake.tip_length]))
    _inertial(tip, VIRTUAL_MASS, VIRTUAL_INERTIA)
    _tip_geoms(tip, robot)


def _kinematic_snake(world: ET.Element, robot: Robot) -> None:
    """Mocap bodies for the virtual links and the tip; ``Simulation`` places them each step."""
    radius = robot.params.snake.radius
    for link, length in _snake_links(robot):
        body = ET.SubElement(world, "body", name=link, mocap="true")
        _cylinder(body, f"{link}_geom", radius, length, "snake")
    _tip_geoms(ET.SubElement(world, "body", name="tip", mocap="true"), robot)


def _cameras(world: ET.Element, robot: Robot) -> None:
    c = robot.eye.centre_in_base
    r = robot.eye.radius
    # Microscope: straight above the eye looking down the visual axis (+z); image x = base x.
    ET.SubElement(world, "camera", name="microscope", pos=vec(c + [0, 0, 5.0 * r]),
                  xyaxes="1 0 0 0 1 0", fovy="30")
    # Side view from -y, level with the upper eye, framing the eye and the shaft above it.
    ET.SubElement(world, "camera", name="side", pos=vec(c + [0, -9.0 * r, 0.8 * r]),
                  xyaxes="1 0 0 0 0 1", fovy="24")
    ET.SubElement(world, "light", name="microscope_light", pos=vec(c + [0, 0, 6.0 * r]),
                  dir="0 0 -1", directional="false", diffuse="0.7 0.7 0.7", castshadow="false")
    ET.SubElement(world, "light", name="side_light", pos=vec(c + [0, -8.0 * r, 4.0 * r]),
                  dir="0 1 -0.4", directional="true", diffuse="0.4 0.4 0.4", castshadow="false")


def _actuators(root: ET.Element, robot: Robot) -> None:
    actuator = ET.SubElement(root, "actuator")
    kinds = ["prismatic" if j.type == "prismatic" else "revolute" for j in robot.params.joints]
    kinds += ["snake", "snake"]
    gains = {"prismatic": KV_PRISMATIC, "revolute": KV_REVOLUTE, "snake": KV_SNAKE}
    for name, kind, vmax in zip(robot.joint_names, kinds, robot.velocity_limit):
        kv = gains[kind]
        fmax = FORCE_MARGIN * kv * vmax
        ET.SubElement(actuator, "velocity", name=f"{name}_velocity", joint=name, kv=num(kv),
                      ctrlrange=vec([-vmax, vmax]), forcerange=vec([-fmax, fmax]))


def to_mjcf(robot: Robot, options: SimOptions | None = None) -> str:
    """The MJCF scene (XML text) of ``robot`` in its eye, for ``options`` (timestep, snake model,
    eye rotation, actuator lag). Units m, rad, kg, s."""
    options = SimOptions() if options is None else options
    root = ET.Element("mujoco", model=f"{robot.params.name}_eye")
    root.append(ET.Comment(f" generated by sheris from {robot.params.source}; do not edit "))
    ET.SubElement(root, "compiler", angle="radian", autolimits="true")
    opt = ET.SubElement(root, "option", timestep=num(options.timestep), gravity="0 0 0",
                        integrator="implicitfast")
    if options.snake_model == "coupled":
        opt.set("tolerance", COUPLED_TOLERANCE)
    ET.SubElement(opt, "flag", contact="disable")
    visual = ET.SubElement(root, "visual")
    ET.SubElement(visual, "global", offwidth="1280", offheight="960")
    ET.SubElement(visual, "map", znear="0.002", zfar="50")
    ET.SubElement(visual, "quality", shadowsize="0")
    ET.SubElement(visual, "headlight", ambient="0.35 0.35 0.35", diffuse="0.3 0.3 0.3")
    ET.SubElement(root, "statistic", center=vec(robot.eye.centre_in_base), extent="0.1")
    default = ET.SubElement(root, "default")
    ET.SubElement(default, "geom", contype="0", conaffinity="0")
    ET.SubElement(default, "joint", solreflimit=LIMIT_SOLREF, solimplimit=LIMIT_SOLIMP)
    asset = ET.SubElement(root, "asset")
    for name, rgba in COLOURS.items():
        ET.SubElement(asset, "material", name=name, rgba=vec(rgba), specular="0.3")
    world = ET.SubElement(root, "worldbody")
    _cameras(world, robot)
    tool = _sher(world, robot, options)
    equality = ET.Element("equality")
    _snake_dofs(tool, robot, options)
    if options.snake_model == "coupled":
        _coupled_snake(tool, equality, robot)
    else:
        _kinematic_snake(world, robot)
    _eye(world, asset, robot, options)
    if len(equality):
        root.append(equality)
    _actuators(root, robot)
    ET.indent(root)
    return ET.tostring(root, encoding="unicode") + "\n"
