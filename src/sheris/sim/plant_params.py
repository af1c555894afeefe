"""``PlantParams``: the realistic plant's numbers, read and validated from the ``[plant]``
section of the robot parameter file (or from a plant file holding only that section).

Every imperfection is its own sub-table and is off when the sub-table is absent, so one
imperfection can be switched on at a time (:meth:`PlantParams.only`). Units SI: s, Hz, m, rad,
m/s; arrays are per joint in the robot's joint order (x, y, z, roll, tilt, yaw, pitch). The
numbers and their sources or assumptions are in ``docs/plant.md``.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from ..model.fields import ParameterError, Table

SECTION = "plant"
JOINTS = 7
STAGES = 3
#: The imperfections, in the order of the one-at-a-time table.
COMPONENTS = ("latency", "hold", "actuators", "friction", "encoders", "measurement_delay",
              "noise", "snake", "shaft", "eye_rotation")


@dataclass(frozen=True)
class ActuatorParams:
    """Per-joint second-order velocity loops: the joint speed follows the command as
    ``w² / (s² + 2 zeta w s + w²)``, ``w = 2 pi bandwidth`` (Hz), with the speed and the
    acceleration saturated at the joint limits of the robot file."""

    bandwidth: tuple[float, ...]
    damping: tuple[float, ...]


@dataclass(frozen=True)
class FrictionParams:
    """Friction on the three stages, in speed terms (the speed the stiff velocity loop loses
    to the friction force, F / k_v): a stage at rest sticks until the drive's speed exceeds
    ``breakaway`` (static friction); moving, it loses ``coulomb`` (m/s, <= breakaway) and the
    fraction ``viscous`` of its speed, and sticks again once the drive's speed falls below
    ``coulomb``: between the two speeds (the stick-slip band) the stage's state depends on its
    history."""

    breakaway: tuple[float, ...]
    coulomb: tuple[float, ...]
    viscous: tuple[float, ...]


@dataclass(frozen=True)
class EncoderParams:
    """Quantisation: ``resolution`` of the linear stages (m per count, 3) and
    ``counts_per_revolution`` of the rotary joints (roll, tilt, and the snake's two motors)."""

    resolution: tuple[float, ...]
    counts_per_revolution: tuple[int, ...]

    @property
    def steps(self) -> tuple[float, ...]:
        """One count per joint (m or rad), 7."""
        return self.resolution + tuple(2.0 * math.pi / c for c in self.counts_per_revolution)


@dataclass(frozen=True)
class SnakeActuation:
    """The cable-driven bend:
    ``bend = linear_weight * b + sum_i weights[i] * play(b, thresholds[i])``
    of ``b = play(motor, backlash)`` (a Prandtl–Ishlinskii operator after the cables' backlash,
    half-widths in rad), the same for yaw and pitch. ``compensate``: the controller's inverse
    model feedforward is on in the preset. ``stiffness`` (N m/rad, None: rigid): the tip-load
    dependence, the cables and the snake yield to the load torque on each bend joint
    (the tip force's moment about the joint's axis) by ``torque / stiffness``."""

    backlash: float
    linear_weight: float
    thresholds: tuple[float, ...]
    weights: tuple[float, ...]
    compensate: bool = False
    stiffness: float | None = None

    @property
    def compliance(self) -> float:
        """rad per N m of load torque (0.0 when rigid)."""
        return 0.0 if self.stiffness is None else 1.0 / self.stiffness


@dataclass(frozen=True)
class ShaftParams:
    """The tool's shaft as an elastic beam (:class:`sheris.force.beam.ShaftBeam`, clamped at
    the tool holder S0, the robot file's ``shaft_length`` to the snake base): a tube of
    ``outer_diameter`` and ``inner_diameter`` (m; 0 for a rod) of ``material`` with
    ``youngs_modulus`` (Pa, from ``source``)."""

    material: str
    outer_diameter: float
    inner_diameter: float
    youngs_modulus: float
    source: str

    def beam(self, length: float):
        """The :class:`~sheris.force.beam.ShaftBeam` of a shaft ``length`` m long."""
        from ..force.beam import ShaftBeam
        return ShaftBeam(length, self.outer_diameter, self.inner_diameter, self.youngs_modulus)


@dataclass(frozen=True)
class PlantParams:
    """The realistic plant; a component that is None is ideal (off)."""

    latency: float = 0.0               # s, command path
    hold_rate: float | None = None     # Hz, zero-order hold of the low-level controller
    measurement_delay: float = 0.0     # s
    actuators: ActuatorParams | None = None
    friction: FrictionParams | None = None
    encoders: EncoderParams | None = None
    noise_std: tuple[float, ...] | None = None  # measurement noise per joint (m, rad), 7
    snake: SnakeActuation | None = None
    shaft: ShaftParams | None = None   # None: a rigid shaft
    eye_rotation: bool = False         # the eye turns in its orbit under the sclera force

    def only(self, component: str) -> PlantParams:
        """These parameters with every imperfection but ``component`` switched off."""
        if component not in COMPONENTS:
            raise ParameterError("plant component", f"must be one of {list(COMPONENTS)}",
                                 component)
        keep = {"latency": ("latency",), "hold": ("hold_rate",), "actuators": ("actuators",),
                "friction": ("friction",), "encoders": ("encoders",),
                "measurement_delay": ("measurement_delay",), "noise": ("noise_std",),
                "snake": ("snake",), "shaft": ("shaft",),
                "eye_rotation": ("eye_rotation",)}[component]
        off = {"latency": 0.0, "hold_rate": None, "measurement_delay": 0.0, "actuators": None,
               "friction": None, "encoders": None, "noise_std": None, "snake": None,
               "shaft": None, "eye_rotation": False}
        return replace(self, **{k: v for k, v in off.items() if k not in keep})

    def to_dict(self) -> dict:
        """A JSON-serialisable dict (for recordings' metadata)."""
        def plain(x):
            if x is None or isinstance(x, (int, float, bool, str)):
                return x
            if isinstance(x, tuple):
                return [plain(v) for v in x]
            return {k: plain(v) for k, v in vars(x).items()}
        return {k: plain(v) for k, v in vars(self).items()}


def _per_joint(t: Table, key: str, n: int, *, positive=False, nonnegative=False):
    values = t.vector(key, n, positive=positive)
    if nonnegative:
        for i, v in enumerate(values):
            if v < 0.0:
                raise ParameterError(f"{t.path}.{key}[{i}]", "must be >= 0", v)
    return values


def _actuators(t: Table) -> ActuatorParams:
    out = ActuatorParams(bandwidth=_per_joint(t, "bandwidth", JOINTS, positive=True),
                         damping=_per_joint(t, "damping", JOINTS, positive=True))
    t.finish()
    return out


def _friction(t: Table) -> FrictionParams:
    out = FrictionParams(breakaway=_per_joint(t, "breakaway", STAGES, nonnegative=True),
                         coulomb=_per_joint(t, "coulomb", STAGES, nonnegative=True),
                         viscous=_per_joint(t, "viscous", STAGES, nonnegative=True))
    for i in range(STAGES):
        if out.coulomb[i] > out.breakaway[i]:
            raise ParameterError(f"{t.path}.coulomb[{i}]",
                                 f"must be <= breakaway[{i}] ({out.breakaway[i]!r})",
                                 out.coulomb[i])
        if out.viscous[i] >= 1.0:
            raise ParameterError(f"{t.path}.viscous[{i}]", "must be < 1 (a fraction of the "
                                 "speed lost)", out.viscous[i])
    t.finish()
    return out


def _encoders(t: Table) -> EncoderParams:
    resolution = _per_joint(t, "resolution", STAGES, positive=True)
    field = f"{t.path}.counts_per_revolution"
    counts = t.raw("counts_per_revolution")
    if not isinstance(counts, list) or len(counts) != JOINTS - STAGES:
        raise ParameterError(field, f"expected an array of {JOINTS - STAGES} integers", counts)
    for i, c in enumerate(counts):
        if isinstance(c, bool) or not isinstance(c, int) or c < 1:
            raise ParameterError(f"{field}[{i}]", "expected an integer >= 1", c)
    t.finish()
    return EncoderParams(resolution=resolution, counts_per_revolution=tuple(counts))


def _snake(t: Table) -> SnakeActuation:
    thresholds = t.raw("thresholds")
    weights = t.raw("weights")
    for key, value in (("thresholds", thresholds), ("weights", weights)):
        if not isinstance(value, list):
            raise ParameterError(f"{t.path}.{key}", "expected an array of numbers", value)
    if len(weights) != len(thresholds):
        raise ParameterError(f"{t.path}.weights", f"expected one weight per threshold "
                             f"({len(thresholds)})", weights)
    thresholds = _per_joint(t, "thresholds", len(thresholds), positive=True)
    weights = _per_joint(t, "weights", len(weights), nonnegative=True)
    for i in range(1, len(thresholds)):
        if thresholds[i] <= thresholds[i - 1]:
            raise ParameterError(f"{t.path}.thresholds[{i}]", f"must be > thresholds[{i - 1}] "
                                 f"({thresholds[i - 1]!r})", thresholds[i])
    compensate = t.raw("compensate", False)
    if not isinstance(compensate, bool):
        raise ParameterError(f"{t.path}.compensate", "expected true or false", compensate)
    stiffness = t.number("stiffness", None, positive=True) if t.has("stiffness") else None
    out = SnakeActuation(backlash=t.number("backlash", nonnegative=True),
                         linear_weight=t.number("linear_weight", positive=True),
                         thresholds=thresholds, weights=weights, compensate=compensate,
                         stiffness=stiffness)
    t.finish()
    return out


def _flag(t: Table, key: str) -> bool:
    value = t.raw(key, False)
    if not isinstance(value, bool):
        raise ParameterError(f"{t.path}.{key}", "expected true or false", value)
    return value


def _shaft(t: Table) -> ShaftParams:
    out = ShaftParams(material=t.string("material"),
                      outer_diameter=t.number("outer_diameter", positive=True),
                      inner_diameter=t.number("inner_diameter", 0.0, nonnegative=True),
                      youngs_modulus=t.number("youngs_modulus", positive=True),
                      source=t.string("source"))
    if out.inner_diameter >= out.outer_diameter:
        raise ParameterError(f"{t.path}.inner_diameter", f"must be < outer_diameter "
                             f"({out.outer_diameter!r})", out.inner_diameter)
    t.finish()
    return out


def from_section(data: Any, path: str = SECTION) -> PlantParams:
    """Validate a parsed ``[plant]`` table; ``ParameterError`` naming the field and value."""
    t = Table(data, path)
    hold = t.number("hold_rate", None, positive=True) if t.has("hold_rate") else None
    params = PlantParams(
        latency=t.number("latency", 0.0, nonnegative=True),
        hold_rate=hold,
        measurement_delay=t.number("measurement_delay", 0.0, nonnegative=True),
        actuators=_actuators(t.table("actuators")) if t.has("actuators") else None,
        friction=_friction(t.table("friction")) if t.has("friction") else None,
        encoders=_encoders(t.table("encoders")) if t.has("encoders") else None,
        noise_std=_per_joint(t, "noise_std", JOINTS, nonnegative=True)
        if t.has("noise_std") else None,
        snake=_snake(t.table("snake")) if t.has("snake") else None,
        shaft=_shaft(t.table("shaft")) if t.has("shaft") else None,
        eye_rotation=_flag(t, "eye_rotation"))
    t.finish()
    return params


def from_robot_params(robot_params) -> PlantParams | None:
    """The ``[plant]`` section of a robot's parameter file, validated (None without one)."""
    if SECTION not in robot_params.sections:
        return None
    return from_section(robot_params.sections[SECTION])


def load(path: str | Path) -> PlantParams:
    """A plant file: a TOML file with a ``[plant]`` table (a robot parameter file works too)."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise ParameterError("plant file", f"cannot read: {exc.strerror}", str(path)) from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ParameterError("plant file", f"not valid TOML: {exc}", str(path)) from None
    if SECTION not in data:
        raise ParameterError("plant file", "has no [plant] table", str(path))
    return from_section(data[SECTION])


def resolve(choice: str, robot_params) -> PlantParams | None:
    """``"ideal"`` (None: today's perfect plant), ``"realistic"`` (the robot file's
    ``[plant]`` section) or the path of a plant file."""
    if not isinstance(choice, str) or not choice:
        raise ParameterError("plant", "expected 'ideal', 'realistic' or a plant file", choice)
    if choice == "ideal":
        return None
    if choice == "realistic":
        params = from_robot_params(robot_params)
        if params is None:
            raise ParameterError("plant", f"the robot file {robot_params.source!r} has no "
                                 "[plant] section for the realistic preset", choice)
        return params
    return load(choice)
