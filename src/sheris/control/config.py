"""The controller's frozen configuration: gains, tolerances and clearances, validated.

Every number of the constrained velocity controller lives in :class:`ControllerConfig`; a bad
value fails at construction with :class:`~sheris.model.fields.ParameterError` naming the field,
the same way a bad robot parameter file does. A TOML table (``[control]`` in a file of its own,
or a dict) is read through :class:`~sheris.model.fields.Table`, so unknown keys are errors.

Units: m, rad, s; gains in 1/s. The retina margin is the eye's (``eye.retina_margin`` of the
robot parameter file) and is not repeated here.
"""

from __future__ import annotations

import dataclasses
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

from ..model.fields import ParameterError, Table, check_number

TASKS = ("pose", "position")
#: The QP solvers the controller can use (:mod:`.qp`).
SOLVERS = ("daqp", "proxqp", "quadprog")
#: The clocks a cycle's budget can be measured on.
CLOCKS = ("thread", "wall")
#: The string fields and their choices.
_CHOICES = {"task": TASKS, "solver": SOLVERS, "cycle_clock": CLOCKS}


@dataclass(frozen=True)
class ControllerConfig:
    """Gains and tolerances of the constrained velocity controller (SI units, gains in 1/s).

    Tracking (the QP's objective):
        task: ``"pose"`` tracks the tip position and pointing direction (5 DoF); ``"position"``
            tracks the position only (3 DoF) and spends the 2 spare DoF on a straight snake.
        position_gain, direction_gain: feedback gains on the tip position / direction error.
        max_tip_speed, max_tip_angular_speed: saturation of the commanded tip twist (m/s, rad/s);
            a far target is approached along a straight line at this speed.
        direction_length: the length (m) that turns a direction-rate error (rad/s) into a speed
            (m/s) so that both weigh alike in the objective.
        damping: weight of ``|qd / v_max|^2`` (joint speeds as fractions of their limits).
        posture_weight, posture_gain: position task only, pull the snake bend toward zero.
        rcm_weight, rcm_gain: the objective term ``rcm_weight * |de/dt + rcm_gain e|^2`` that drives
            the RCM error e back to zero.
    Constraints (hard, each a vector-field inequality ``approach speed <= eta * (distance left)``):
        rcm_tolerance: the shaft line passes within this distance of the trocar (m).
        rcm_eta, retina_eta, lens_eta, light_pipe_eta, joint_eta: the eta of each (1/s).
        lens_clearance, light_pipe_clearance: gap (m) kept between the tool's surface and the lens
            keep-out ellipsoid / the light pipe's surface.
        joint_margin: fraction of each joint's range kept clear of its position limits.
        speed_fraction: fraction of each joint's speed limit the controller may command.
    Infeasibility and the solver:
        slack_weight: linear penalty on the slack that relaxes a constraint group when no command
            meets every constraint (the robot then recovers at the best rate it can; reported).
        solver: the QP solver, one of :data:`SOLVERS`: ``"daqp"`` (dense dual active set, warm
            started from the previous cycle's active set; the default: fastest and bounded),
            ``"proxqp"`` (proxsuite's dense ProxQP, warm started from the previous solution),
            ``"quadprog"`` (Goldfarb-Idnani, cold every cycle); see docs/control.md.
        solver_tolerance: the QP solver's absolute tolerance, in the QP's normalised units.
        solver_max_iterations: the cap on the solver's work in one cycle: active-set changes
            (DAQP), outer and inner iterations each (ProxQP); a cycle that reaches it does not
            use the unfinished solution.
        timestep: the control period (s); each eta times it must stay below 1 so the discrete loop
            cannot step over a boundary.
    The cycle's deadline:
        cycle_budget: the time (s) one :meth:`Controller.step` may take on ``cycle_clock``; when
            it is spent before a solution is found, the cycle returns at once with status
            ``deadline`` and the last safe command scaled by ``deadline_scale`` (and into the
            current constraints and box; zero after a stop).
        cycle_clock: ``"thread"`` (this thread's CPU time: the controller's own work, the same
            on a loaded machine and in a simulation, which does not run in real time) or
            ``"wall"`` (the real deadline, for a robot whose loop runs with real-time priority).
        deadline_scale: factor in [0, 1) applied to the last safe command per deadline cycle.
    Saturation and tracking (reported, not errors):
        tracking_window: cycles in a row of a saturated command (a joint at its box) and a
            growing tip position error after which the output reports ``tracking_lag``.
        reference_fraction: the fraction of ``max_tip_speed``, ``max_tip_angular_speed`` and the
            box's joint speeds that a reference known in advance (a
            :class:`~sheris.trajectories.Trajectory`) may use; the rest is the feedback's. A
            trajectory beyond it is refused when it is built.
    """

    task: str = "pose"
    timestep: float = 1e-3
    position_gain: float = 40.0
    direction_gain: float = 40.0
    max_tip_speed: float = 5e-3
    max_tip_angular_speed: float = 1.0
    direction_length: float = 3e-3
    damping: float = 1e-6
    posture_weight: float = 1e-3
    posture_gain: float = 2.0
    rcm_weight: float = 100.0
    rcm_gain: float = 50.0
    rcm_tolerance: float = 20e-6
    rcm_eta: float = 100.0
    retina_eta: float = 10.0
    lens_eta: float = 10.0
    light_pipe_eta: float = 10.0
    lens_clearance: float = 0.3e-3
    light_pipe_clearance: float = 0.3e-3
    joint_margin: float = 0.01
    joint_eta: float = 10.0
    speed_fraction: float = 0.95
    slack_weight: float = 1e4
    solver: str = "daqp"
    solver_tolerance: float = 1e-9
    solver_max_iterations: int = 200
    cycle_budget: float = 0.5e-3
    cycle_clock: str = "thread"
    deadline_scale: float = 0.5
    tracking_window: int = 20
    reference_fraction: float = 0.8

    def __post_init__(self):
        _validate(dataclasses.asdict(self))

    def replace(self, **changes: Any) -> ControllerConfig:
        """A copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], path: str = "control") -> ControllerConfig:
        """A configuration from a parsed table; missing keys keep their defaults, unknown keys
        and bad values raise ``ParameterError`` naming ``path.key``."""
        table = Table(dict(data), path)
        values: dict[str, Any] = {}
        for f in dataclasses.fields(cls):
            if not table.has(f.name):
                continue
            if f.name in _CHOICES:
                values[f.name] = table.string(f.name, choices=_CHOICES[f.name])
            elif f.type == "int":
                values[f.name] = table.integer(f.name, minimum=1)
            else:
                values[f.name] = table.number(f.name)
        table.finish()
        merged = {f.name: getattr(_DEFAULT, f.name) for f in dataclasses.fields(cls)} | values
        _validate(merged, prefix=f"{path}.")  # errors name the field with its table path
        return cls(**values)

    @classmethod
    def loads(cls, text: str, source: str = "<string>") -> ControllerConfig:
        """A configuration from TOML text holding a ``[control]`` table."""
        try:
            data = tomllib.loads(text)
        except tomllib.TOMLDecodeError as exc:
            raise ParameterError("file", f"not valid TOML: {exc}", source) from None
        top = Table(data, "")
        config = cls.from_dict(top.raw("control"), "control")
        top.finish()
        return config

    @classmethod
    def load(cls, path: str | Path) -> ControllerConfig:
        """A configuration from a TOML file holding a ``[control]`` table."""
        path = Path(path)
        try:
            text = path.read_text(encoding="utf-8")
        except OSError as exc:
            raise ParameterError("file", f"cannot read: {exc.strerror}", str(path)) from None
        return cls.loads(text, str(path))


_POSITIVE = ("timestep", "position_gain", "direction_gain", "max_tip_speed",
             "max_tip_angular_speed", "direction_length", "damping", "rcm_weight", "rcm_gain",
             "rcm_tolerance", "rcm_eta", "retina_eta", "lens_eta", "light_pipe_eta", "joint_eta",
             "slack_weight", "solver_tolerance", "cycle_budget", "reference_fraction")
_NONNEGATIVE = ("posture_weight", "posture_gain", "lens_clearance", "light_pipe_clearance",
                "joint_margin", "deadline_scale")
_ETAS = ("rcm_eta", "retina_eta", "lens_eta", "light_pipe_eta", "joint_eta", "rcm_gain",
         "position_gain", "direction_gain")


def _validate(c: Mapping[str, Any], prefix: str = "") -> None:
    for name, choices in _CHOICES.items():
        if c[name] not in choices:
            raise ParameterError(prefix + name, f"must be one of {list(choices)}", c[name])
    for name in _POSITIVE:
        check_number(prefix + name, c[name], positive=True)
    for name in _NONNEGATIVE:
        check_number(prefix + name, c[name], nonnegative=True)
    check_number(prefix + "speed_fraction", c["speed_fraction"])
    for name in _ETAS:
        # A gain k with k * dt >= 1 lets one cycle overshoot the boundary it guards.
        if c[name] * c["timestep"] >= 1.0:
            raise ParameterError(prefix + name,
                                 f"times timestep ({c['timestep']!r} s) must be < 1", c[name])
    if not 0.0 < c["speed_fraction"] <= 1.0:
        raise ParameterError(prefix + "speed_fraction", "must lie in (0, 1]", c["speed_fraction"])
    if c["joint_margin"] >= 0.25:
        raise ParameterError(prefix + "joint_margin", "must be < 0.25 (of each joint's range)",
                             c["joint_margin"])
    if c["solver_tolerance"] > 1e-4:
        raise ParameterError(prefix + "solver_tolerance", "must be <= 1e-4",
                             c["solver_tolerance"])
    for name in ("solver_max_iterations", "tracking_window"):
        n = c[name]
        if isinstance(n, bool) or not isinstance(n, int) or n < 1:
            raise ParameterError(prefix + name, "expected an integer >= 1", n)
    if c["deadline_scale"] >= 1.0:
        raise ParameterError(prefix + "deadline_scale", "must lie in [0, 1)", c["deadline_scale"])
    if c["reference_fraction"] > 1.0:
        raise ParameterError(prefix + "reference_fraction", "must lie in (0, 1]",
                             c["reference_fraction"])
    if c["cycle_budget"] > 1.0:  # a budget of seconds is a mistyped unit, not a deadline
        raise ParameterError(prefix + "cycle_budget", "must be <= 1 s", c["cycle_budget"])


_DEFAULT = ControllerConfig()
