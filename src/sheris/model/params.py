"""The robot parameter file (TOML) loaded and validated into immutable parameters.

``RobotParams`` holds the numbers of SHER + I²RIS and the eye exactly as the file states them
(SI units). ``sheris.kinematics.Robot`` builds the C++ model from it; the URDF and MJCF
generators read it too, so there is one source of truth.

Top-level sections other than the robot's own (``force_sensor`` for instance) belong to other
areas of sheris, which validate them; they are kept here unparsed in ``RobotParams.sections``.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from types import MappingProxyType
from typing import Any, Mapping

from .fields import ParameterError, Table

FORMAT = "sheris.robot/1"

#: Top-level sections that other areas of sheris read and validate themselves.
EXTENSION_SECTIONS = ("force_sensor", "plant", "handle_sensor")


@dataclass(frozen=True)
class Origin:
    """A fixed transform, URDF style: translation ``xyz`` (m), then fixed-axis roll-pitch-yaw
    ``rpy`` (rad), i.e. ``R = Rz(yaw) Ry(pitch) Rx(roll)``."""

    xyz: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class JointLimits:
    """Position limits (m or rad), speed limit (m/s or rad/s), acceleration limit (m/s², rad/s²)."""

    lower: float
    upper: float
    velocity: float
    acceleration: float


@dataclass(frozen=True)
class Joint:
    """One of SHER's joints: ``type`` is ``"prismatic"`` or ``"revolute"``, ``axis`` a unit
    vector in the joint frame, ``origin`` the joint frame in the previous joint's frame."""

    name: str
    type: str
    axis: tuple[float, float, float]
    origin: Origin
    limits: JointLimits


@dataclass(frozen=True)
class Tool:
    """The rigid shaft: ``mount`` fixes the tool frame S0 after the last SHER joint; the snake
    base S lies ``shaft_length`` (m) along z of S0. ``shaft_radius`` in m."""

    mount: Origin
    shaft_length: float
    shaft_radius: float


@dataclass(frozen=True)
class Snake:
    """The I²RIS: ``joint_count`` rolling joints (even; odd k yaw, even k pitch), each a pair of
    virtual revolute joints ``2 * rolling_radius`` apart followed by ``link_length``; then the tip
    ``tip_length``. Lengths in m. ``yaw``/``pitch`` carry the two DoF's names and limits."""

    joint_count: int
    rolling_radius: float
    link_length: float
    tip_length: float
    radius: float
    yaw_name: str
    pitch_name: str
    yaw: JointLimits
    pitch: JointLimits

    @property
    def bending_length(self) -> float:
        """Length of the bending section (m), snake base to the last link's end."""
        return self.joint_count * (2.0 * self.rolling_radius + self.link_length)

    @property
    def length(self) -> float:
        """Snake base to tool tip along a straight snake (m)."""
        return self.bending_length + self.tip_length


@dataclass(frozen=True)
class TrocarDirection:
    """A sclerotomy on the eye sphere: polar angle from +z and azimuth from +x toward +y (rad)."""

    polar: float
    azimuth: float

    def unit(self) -> tuple[float, float, float]:
        s = math.sin(self.polar)
        return (s * math.cos(self.azimuth), s * math.sin(self.azimuth), math.cos(self.polar))


@dataclass(frozen=True)
class EyeParams:
    """The eye as the file states it (m, rad). Frame E: base orientation, origin at the centre."""

    radius: float
    limbus_radius: float
    retina_margin: float
    instrument_trocar_in_base: tuple[float, float, float]
    instrument_trocar: TrocarDirection
    light_pipe_trocar: TrocarDirection
    lens_centre: tuple[float, float, float]
    lens_semi_axes: tuple[float, float, float]
    light_pipe_radius: float
    light_pipe_insertion: float


@dataclass(frozen=True)
class RobotParams:
    """Everything in a robot parameter file, validated. Immutable."""

    name: str
    joints: tuple[Joint, ...]
    tool: Tool
    snake: Snake
    eye: EyeParams
    source: str = "<memory>"
    sections: Mapping[str, Any] = field(default_factory=lambda: MappingProxyType({}))

    @property
    def joint_names(self) -> tuple[str, ...]:
        """The 7 actuated joint names, SHER's five then the snake's yaw and pitch."""
        return tuple(j.name for j in self.joints) + (self.snake.yaw_name, self.snake.pitch_name)

    @property
    def limits(self) -> tuple[JointLimits, ...]:
        """Limits of the 7 actuated joints, in joint order."""
        return tuple(j.limits for j in self.joints) + (self.snake.yaw, self.snake.pitch)


def reference_path() -> Path:
    """Path of the nominal parameter file shipped with sheris."""
    return Path(str(resources.files("sheris") / "data" / "sher_iris.toml"))


def load(path: str | Path) -> RobotParams:
    """Load and validate a robot parameter file. Raises ``ParameterError`` naming the field."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise ParameterError("file", f"cannot read: {exc.strerror}", str(path)) from None
    return loads(text, source=str(path))


def loads(text: str, source: str = "<string>") -> RobotParams:
    """Parse and validate the TOML text of a robot parameter file."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ParameterError("file", f"not valid TOML: {exc}", source) from None
    return from_dict(data, source=source)


def from_dict(data: Mapping[str, Any], source: str = "<dict>") -> RobotParams:
    """Validate an already parsed parameter table."""
    top = Table(dict(data), "")
    fmt = top.string("format")
    if fmt != FORMAT:
        raise ParameterError("format", f"unsupported format, expected {FORMAT!r}", fmt)
    name = top.string("name")
    joints = tuple(_joint(t) for t in top.array_of_tables("joints"))
    _check_sher_structure(joints)
    tool = _tool(top.table("tool"))
    snake = _snake(top.table("snake"))
    eye = _eye(top.table("eye"))
    sections = {key: top.raw(key) for key in EXTENSION_SECTIONS if top.has(key)}
    top.finish()
    names = [j.name for j in joints] + [snake.yaw_name, snake.pitch_name]
    for i, n in enumerate(names):
        if names.index(n) != i:
            raise ParameterError("joints.name", "duplicate joint name", n)
    return RobotParams(name=name, joints=joints, tool=tool, snake=snake, eye=eye, source=source,
                       sections=MappingProxyType(sections))


def _origin(t: Table) -> Origin:
    origin = Origin(xyz=t.vector("xyz", 3, (0.0, 0.0, 0.0)), rpy=t.vector("rpy", 3, (0.0, 0.0, 0.0)))
    t.finish()
    return origin


def _limits(t: Table) -> JointLimits:
    lower = t.number("lower")
    upper = t.number("upper")
    if lower > upper:
        raise ParameterError(f"{t.path}.lower", f"must be <= upper ({upper!r})", lower)
    return JointLimits(lower=lower, upper=upper, velocity=t.number("velocity", positive=True),
                       acceleration=t.number("acceleration", positive=True))


def _joint(t: Table) -> Joint:
    name = t.string("name")
    jtype = t.string("type", choices=("prismatic", "revolute"))
    axis = t.vector("axis", 3)
    norm = math.sqrt(sum(a * a for a in axis))
    if abs(norm - 1.0) > 1e-9:
        raise ParameterError(f"{t.path}.axis", "must be a unit vector", list(axis))
    origin = _origin(t.table("origin")) if t.has("origin") else Origin()
    limits = _limits(t)
    t.finish()
    return Joint(name=name, type=jtype, axis=axis, origin=origin, limits=limits)


def _check_sher_structure(joints: tuple[Joint, ...]) -> None:
    # The closed-form eye <-> joint map relies on SHER's layout: 3 stages, then roll and tilt.
    expected = ("prismatic",) * 3 + ("revolute",) * 2
    if len(joints) != len(expected):
        raise ParameterError("joints", "SHER has exactly 5 joints (3 prismatic, 2 revolute)",
                             len(joints))
    for i, (joint, kind) in enumerate(zip(joints, expected)):
        if joint.type != kind:
            raise ParameterError(f"joints[{i}].type", f"joint {i + 1} of SHER must be {kind}",
                                 joint.type)


def _tool(t: Table) -> Tool:
    tool = Tool(mount=_origin(t.table("mount")),
                shaft_length=t.number("shaft_length", positive=True),
                shaft_radius=t.number("shaft_radius", positive=True))
    t.finish()
    return tool


def _snake(t: Table) -> Snake:
    count = t.integer("joint_count", minimum=2)
    if count % 2:
        raise ParameterError(f"{t.path}.joint_count", "must be even (yaw and pitch alternate)",
                             count)
    dof = {}
    for key in ("yaw", "pitch"):
        sub = t.table(key)
        name = sub.string("name")
        dof[key] = (name, _limits(sub))
        sub.finish()
    snake = Snake(joint_count=count,
                  rolling_radius=t.number("rolling_radius", positive=True),
                  link_length=t.number("link_length", nonnegative=True),
                  tip_length=t.number("tip_length", nonnegative=True),
                  radius=t.number("radius", positive=True),
                  yaw_name=dof["yaw"][0], pitch_name=dof["pitch"][0],
                  yaw=dof["yaw"][1], pitch=dof["pitch"][1])
    t.finish()
    return snake


def _trocar(t: Table) -> TrocarDirection:
    polar = t.number("polar")
    if not 0.0 < polar < math.pi:
        raise ParameterError(f"{t.path}.polar", "must lie in (0, pi)", polar)
    trocar = TrocarDirection(polar=polar, azimuth=t.number("azimuth"))
    t.finish()
    return trocar


def _eye(t: Table) -> EyeParams:
    radius = t.number("radius", positive=True)
    limbus = t.number("limbus_radius", positive=True)
    if limbus >= radius:
        raise ParameterError(f"{t.path}.limbus_radius", f"must be < radius ({radius!r})", limbus)
    margin = t.number("retina_margin", nonnegative=True)
    if margin >= radius:
        raise ParameterError(f"{t.path}.retina_margin", f"must be < radius ({radius!r})", margin)
    lens = t.table("lens")
    pipe = t.table("light_pipe")
    eye = EyeParams(radius=radius, limbus_radius=limbus, retina_margin=margin,
                    instrument_trocar_in_base=t.vector("instrument_trocar_in_base", 3),
                    instrument_trocar=_trocar(t.table("instrument_trocar")),
                    light_pipe_trocar=_trocar(t.table("light_pipe_trocar")),
                    lens_centre=lens.vector("centre", 3),
                    lens_semi_axes=lens.vector("semi_axes", 3, positive=True),
                    light_pipe_radius=pipe.number("radius", positive=True),
                    light_pipe_insertion=pipe.number("insertion", positive=True))
    lens.finish()
    pipe.finish()
    t.finish()
    return eye
