"""Cooperative (hands-on) control: the surgeon holds the handle, the robot moves by admittance.

Each cycle :class:`CooperativeMode` turns the handle sensor's wrench and the handle joystick
into a tip target for the constrained QP (:class:`~sheris.control.controller.Controller`),
so every fixture (RCM, retina, lens, light pipe, joint box) keeps its meaning, and it moves
the pivot the QP holds the shaft to when the sclera force estimate asks for it.

**Admittance at the pivot** (frame E, which has the base's orientation). The wrench measured
in the handle frame H is rotated into E and its moment taken about the pivot c (the trocar
plus the sclera term's offset): ``tau_c = tau + (h - c) x F``. It is low-passed (two first-order
stages at ``cutoff`` Hz: the tremor band lies well above it) and put through a dead band (a
shrink of each vector's length by the band, continuous, so no step at its edge). Then

    omega = torque_gain * (tau_c across the shaft)      pivoting about c (rad/s)
    v_c   = force_gain * (F . u) u                      along the shaft (m/s)

and the tool's tip twist is ``v_tip = v_c + omega x (p_tip - c)``, ``omega_tip = omega`` plus
the snake's: the joystick's two deflections in [-1, 1] times ``joystick_rate`` (rad/s) are the
yaw and pitch rates, mapped through the tip Jacobian's snake columns. The tip speed is capped
at ``max_tip_speed`` and the angular speed at ``max_angular_speed`` (scaled, never clipped
per axis). The part of the force across the shaft at the pivot (a hand that pushes the tool
sideways instead of pivoting it) would move the shaft out of the RCM: it is not commanded,
the RCM holds, and the status names ``rcm`` among the constraints resisting the hand.

The target's position and direction integrate the tip twist on a leash of
``reference_leash`` m and ``direction_leash`` rad to the measured tip, so when a constraint
holds the tool the reference does not wind up and the tool stops at once when the hand lets go.

**Adaptive sclera force.** From the FBG estimate (``sheris.force.ForceMonitor`` on the mean of
the last ``force_every`` samples), the sclera force on the shaft F_s (base frame) is low-passed
(``force_filter`` s); above the caution level (``caution_fraction`` of ``sclera_bound``) the
pivot moves along F_s, toward the port the sclera pulls to:

    d(offset)/dt = sclera_gain * (|F_s| - caution) * F_s / |F_s|

capped at ``max_pivot_speed`` and ``max_pivot_offset``. The tip target is untouched: the QP
keeps the tip where the surgeon holds it and turns the shaft about the tip. An estimate that is
flagged (a grating fault, saturation, inconsistency, the joints out of limits) or unobservable
(the sclera force unknown) is never acted on: the offset holds its last value and the status
says why. Warning levels: ``ok``, ``caution`` (>= caution_fraction), ``warning``
(>= warning_fraction), ``over`` (>= the bound); the cue level 0-3 is their index (an
audio-style cue for the UI).

**Where it runs.** The per-cycle arithmetic (the admittance with its filter, dead band, caps
and leashes, the joystick, the FBG samples' mean, the sclera term's pivot offset, which
constraint groups hold the tool) is one C++ call per step (``_core.CooperativeCore``,
cpp/src/cooperative.cpp; its arguments read in place), and the status is rebuilt only when
what it shows changed: the mode adds a few microseconds to the controller's cycle.
:class:`~sheris.control.cooperative_reference.ReferenceCore` is the same arithmetic in Python,
the oracle the tests pin the core to (``core="python"`` runs the mode on it).

Units SI (m, rad, s, N, N·m); the gains in m/s per N and rad/s per N·m.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any, Mapping, NamedTuple

import numpy as np

from .. import _core
from ..force.status import Status, format_status
from ..model.fields import ParameterError, Table, check_number
from .constraints import GROUPS
from .cooperative_reference import (AT_LIMIT, IDLE, NO_JOINTS, POSE_NOT_FINITE, RCM_PUSH,
                                    WRENCH_NOT_FINITE, ReferenceCore, _cross, twist)
from .modes import ControlLoop
from .target import TipTarget

#: Warning levels of the sclera force, in cue order.
LEVELS = ("ok", "caution", "warning", "over")
#: Estimate flags the sclera-force term never acts on.
REFUSED = (Status.NONFINITE | Status.SATURATED | Status.GRATING_FAULT | Status.OUT_OF_LIMITS
           | Status.SCLERA_UNKNOWN | Status.INCONSISTENT | Status.CONTACT_MISMATCH
           | Status.SEGMENT_I_OUTSIDE_EYE | Status.SEGMENT_II_INSIDE_EYE | Status.DRIFT
           | Status.DEAD_GRATING)
#: A constraint row counts as holding the tool when its rate is within this of its bound (m/s).
ACTIVE_TOLERANCE = 1e-7


@dataclass(frozen=True)
class CooperativeConfig:
    """Gains and limits of the cooperative mode (SI units; see the module doc).

    Admittance: force_gain (m/s per N, along the shaft), torque_gain (rad/s per N·m, pivoting),
    force_dead_band (N), torque_dead_band (N·m, about the pivot), cutoff (Hz, the wrench's
    low-pass), max_tip_speed (m/s), max_angular_speed (rad/s), joystick_rate (rad/s of bend at
    full deflection), reference_leash (m), direction_leash (rad), rcm_push_speed (m/s: the
    sideways speed at the pivot the hand asks for beyond which the status names ``rcm``),
    handle_timeout (s without a reading before the mode holds).
    Sclera force: adaptive (the term on or off), sclera_bound (N), caution_fraction and
    warning_fraction (of the bound), sclera_gain (m/s per N above the caution level),
    max_pivot_speed (m/s), max_pivot_offset (m), force_filter (s), force_every (cycles between
    estimates, each on the mean of that many FBG samples), timestep (s, the control period).
    """

    force_gain: float = 1.5e-3
    torque_gain: float = 0.8
    force_dead_band: float = 0.01
    torque_dead_band: float = 2e-4
    cutoff: float = 3.0
    max_tip_speed: float = 3e-3
    max_angular_speed: float = 0.3
    joystick_rate: float = 0.3
    reference_leash: float = 20e-6
    direction_leash: float = 0.02
    rcm_push_speed: float = 1e-4
    handle_timeout: float = 0.05
    adaptive: bool = True
    sclera_bound: float = 0.06
    caution_fraction: float = 0.5
    warning_fraction: float = 0.8
    sclera_gain: float = 0.05
    max_pivot_speed: float = 6e-4
    max_pivot_offset: float = 1.5e-3
    force_filter: float = 0.02
    force_every: int = 10
    timestep: float = 1e-3

    def __post_init__(self):
        c = dataclasses.asdict(self)
        for name in ("force_gain", "torque_gain", "cutoff", "max_tip_speed", "max_angular_speed",
                     "joystick_rate", "reference_leash", "direction_leash", "rcm_push_speed",
                     "handle_timeout", "sclera_bound", "caution_fraction", "warning_fraction",
                     "sclera_gain", "max_pivot_speed", "max_pivot_offset", "force_filter",
                     "timestep"):
            check_number(name, c[name], positive=True)
        for name in ("force_dead_band", "torque_dead_band"):
            check_number(name, c[name], nonnegative=True)
        if not isinstance(self.adaptive, bool):
            raise ParameterError("adaptive", "expected true or false", self.adaptive)
        n = self.force_every
        if isinstance(n, bool) or not isinstance(n, int) or n < 1:
            raise ParameterError("force_every", "expected an integer >= 1", n)
        if not self.caution_fraction < self.warning_fraction < 1.0:
            raise ParameterError("warning_fraction", f"must lie in (caution_fraction "
                                 f"({self.caution_fraction!r}), 1)", self.warning_fraction)
        if self.cutoff * self.timestep >= 0.5:
            raise ParameterError("cutoff", f"must be below the Nyquist rate "
                                 f"({0.5 / self.timestep!r} Hz)", self.cutoff)
        if self.max_pivot_offset > 2e-3:  # the simulated port's radius: beyond, out of the port
            raise ParameterError("max_pivot_offset", "must be <= 2e-3 m (the trocar's port)",
                                 self.max_pivot_offset)

    def replace(self, **changes: Any) -> CooperativeConfig:
        """A copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], path: str = "cooperative") -> CooperativeConfig:
        """From a parsed ``[cooperative]`` table: missing keys keep their defaults; unknown
        keys and bad values raise ``ParameterError`` naming ``path.key`` and the value."""
        t = Table(dict(data), path)
        values: dict[str, Any] = {}
        for f in dataclasses.fields(cls):
            if not t.has(f.name):
                continue
            if f.type == "bool":
                values[f.name] = t.raw(f.name)
            elif f.type == "int":
                values[f.name] = t.integer(f.name, minimum=1)
            else:
                values[f.name] = t.number(f.name)
        t.finish()
        try:
            return cls(**values)
        except ParameterError as exc:
            raise ParameterError(f"{path}.{exc.field}", str(exc).split(": ", 1)[1]
                                 .rsplit(" (got", 1)[0], exc.value) from None


class CooperativeStatus(NamedTuple):
    """What the cooperative mode did in the latest cycle.

    level, cue: the sclera force's warning level (:data:`LEVELS`) and its index 0-3.
    sclera_force: |F_s| filtered (N; NaN before the first usable estimate).
    insertion_depth: the estimate's insertion depth (m; NaN when unknown).
    action: ``"off"`` (the term disabled), ``"idle"`` (below the caution level), ``"yield"``
        (moving the pivot), ``"hold"`` (estimate refused: the offset holds).
    reason: why the term holds (the estimate's flags), or why the hand is not followed.
    pivot_offset: (3,) m, the pivot's offset from the trocar (base frame).
    resisting: constraint groups holding the tool against the hand this cycle (``rcm``,
        ``retina``, ``lens``, ``light_pipe``, ``joint_box``).
    handle: why the hand is not followed ("" when it is).
    """

    level: str
    cue: int
    sclera_force: float
    insertion_depth: float
    action: str
    reason: str
    pivot_offset: np.ndarray
    resisting: tuple
    handle: str

    def text(self) -> str:
        parts = [f"sclera {self.level}" + ("" if math.isnan(self.sclera_force)
                                           else f" {self.sclera_force * 1e3:.1f} mN"),
                 f"term {self.action}"]
        if self.reason:
            parts.append(self.reason)
        if self.resisting:
            parts.append("resisting: " + ", ".join(self.resisting))
        return "; ".join(parts)


def dead_band(v: np.ndarray, band: float) -> np.ndarray:
    """``v`` shortened by ``band`` (zero inside it): continuous, so no step at its edge."""
    n = float(np.linalg.norm(v))
    return v * (1.0 - band / n) if n > band else np.zeros_like(v)


def admittance_twist(config: CooperativeConfig, force_in_eye, torque_about_pivot, shaft_axis,
                     handle_from_pivot) -> tuple[np.ndarray, np.ndarray, float]:
    """The admittance law on a (filtered, dead-banded) wrench, the force (N) and its moment
    about the pivot (N·m) in E: ``(v_pivot, omega, lateral_speed)``: the pivot point's speed
    along the shaft ``u`` (m/s), the tool's angular velocity across the shaft (rad/s), and the
    sideways speed at the pivot the force gain would give the part of the force across the
    shaft that its moment does not explain (m/s; not commanded: the RCM holds it). A hand that
    pivots the tool pushes the handle, at ``handle_from_pivot`` (m), with a force whose moment
    is ``r x F``: its sideways part is ``(tau x r) / |r|^2`` and the rest is zero; a hand that
    translates the tool sideways adds force without moment."""
    f, tau, u, r = (np.asarray(x, dtype=float).tolist() for x in (
        force_in_eye, torque_about_pivot, shaft_axis, handle_from_pivot))
    v, omega, lateral = twist(config.force_gain, config.torque_gain, f, tau, u, r)
    return np.array(v), np.array(omega), lateral


def core_params(robot, config: CooperativeConfig) -> dict:
    """The numbers the per-cycle core (C++ or :class:`ReferenceCore`) works with, from the
    robot's eye and ``config`` (SI units; the filter constants derived here)."""
    c = config
    return {
        "eye_centre": tuple(float(x) for x in robot.eye.centre_in_base),
        "trocar": tuple(float(x) for x in robot.eye.instrument_trocar_in_base),
        "force_gain": c.force_gain, "torque_gain": c.torque_gain,
        "force_dead_band": c.force_dead_band, "torque_dead_band": c.torque_dead_band,
        "filter_alpha": 1.0 - math.exp(-2.0 * math.pi * c.cutoff * c.timestep),
        "max_tip_speed": c.max_tip_speed, "max_angular_speed": c.max_angular_speed,
        "joystick_rate": c.joystick_rate, "reference_leash": c.reference_leash,
        "direction_leash": c.direction_leash, "rcm_push_speed": c.rcm_push_speed,
        "timestep": c.timestep, "caution": c.caution_fraction * c.sclera_bound,
        "sclera_gain": c.sclera_gain, "max_pivot_speed": c.max_pivot_speed,
        "max_pivot_offset": c.max_pivot_offset,
        "sclera_alpha": 1.0 - math.exp(-c.timestep * c.force_every / c.force_filter),
        "estimate_period": c.timestep * c.force_every,
    }


class CooperativeMode:
    """The cooperative mode of a robot (mutable): call :meth:`set_inputs` with the latest
    handle reading and joystick, then run it in a :class:`CooperativeLoop`.

    ``monitor``: a :class:`~sheris.force.ForceMonitor` for the sclera force (made from the
    robot when None and the term is on). ``core``: ``"cpp"`` (default) runs the per-cycle
    arithmetic in the C++ core (one call per step, no numpy work in Python), ``"python"`` on
    :class:`~sheris.control.cooperative_reference.ReferenceCore`, the reference the tests pin
    the C++ core to."""

    name = "cooperative"

    def __init__(self, robot, config: CooperativeConfig | None = None, *, monitor=None,
                 core: str = "cpp"):
        config = CooperativeConfig() if config is None else config
        if not isinstance(config, CooperativeConfig):
            raise ValueError(f"config: expected a CooperativeConfig (got {config!r})")
        if core not in ("cpp", "python"):
            raise ValueError(f"core: expected 'cpp' or 'python' (got {core!r})")
        self.robot = robot
        self.config = config
        self._centre = np.array(robot.eye.centre_in_base, dtype=float)
        kind = _core.CooperativeCore if core == "cpp" else ReferenceCore
        self._core = kind(robot.model, core_params(robot, config))
        if monitor is None and config.adaptive:
            from ..force import ForceEstimator, ForceMonitor

            monitor = ForceMonitor(ForceEstimator.from_robot(robot),
                                   sample_period=config.timestep * config.force_every)
        self.monitor = monitor
        self._timeout = config.handle_timeout
        self.reset()

    def reset(self) -> None:
        """Forget the filters, the reference, the pivot offset and the inputs."""
        self._core.reset()
        self.reading = None
        self.joystick = np.zeros(2)
        self._pivot = np.zeros(3)
        self._pivot.setflags(write=False)
        self._magnitude = float("nan")
        self._level = 0
        self._depth = float("nan")
        self._action, self._reason = ("yield" if self.config.adaptive else "off"), ""
        self._push = False
        self._hand_note = ""
        self._key = None  # what the status was made from (None: make it again)
        self.status = CooperativeStatus("ok", 0, float("nan"), float("nan"), self._action, "",
                                        self._pivot, (), "")

    @property
    def pivot_offset(self) -> np.ndarray:
        """(3,) m, the pivot's offset from the trocar (base frame), read-only."""
        return self._pivot

    # ---- inputs -------------------------------------------------------------------------------
    def set_inputs(self, reading, joystick=(0.0, 0.0)) -> None:
        """The latest :class:`~sheris.sim.handle.HandleReading` (None: none yet) and the
        joystick's two deflections (yaw, pitch) in [-1, 1]. ``ValueError`` naming the field for
        a joystick that is not two finite numbers in [-1, 1]."""
        j = np.array(joystick, dtype=float)
        if j.shape != (2,) or not np.all(np.isfinite(j)) or np.any(np.abs(j) > 1.0):
            raise ValueError(f"joystick: expected two deflections in [-1, 1] (got {joystick!r})")
        self.reading = reading
        self.joystick = j

    def observe(self, state, data) -> None:
        """Before the controller's step: the joints and the FBG sample into the core, the
        sclera-force term every ``force_every`` samples, the pivot offset into the controller's
        workspace."""
        c = self.config
        q = _vector(state.q)
        ws = data.workspace
        if not c.adaptive:
            self._core.observe(ws, q, None)
            return
        shifts = state.fbg_shifts
        try:
            count = self._core.observe(ws, q, shifts if type(shifts) is np.ndarray
                                       and shifts.dtype == _FLOAT and shifts.ndim == 1
                                       else _vector(shifts))
        except Exception:
            self._core.observe(ws, q, None)  # the joints still count; the sample does not
            raise
        if count >= c.force_every:
            mean = np.empty(9)
            self._core.fbg_mean(mean)
            self._sclera_term(mean, q if self._core.q_valid else None)
            ws.rcm_offset = self._pivot

    def refuse(self, reason: str) -> None:
        """The sclera-force term holds this cycle (``reason`` in the status)."""
        self._action, self._reason = "hold", reason
        self._key = None

    def _sclera_term(self, shifts, q) -> None:
        c = self.config
        self._key = None
        e = self.monitor.step(shifts, q, n_averaged=c.force_every)
        flags = int(e.status[0]) & int(REFUSED)
        f = np.asarray(e.sclera_force_in_base[0], dtype=float)
        if flags or not np.all(np.isfinite(f)):
            self.refuse("estimate refused (" + format_status(flags or int(e.status[0]))
                        + "): pivot offset held")
            return
        self._depth = float(e.insertion_depth[0])
        code = self._core.sclera(np.ascontiguousarray(f))
        s = self._core.sclera_force
        magnitude = math.sqrt(float(s @ s))
        bound = c.sclera_bound
        self._magnitude = magnitude
        self._level = (3 if magnitude >= bound else 2 if magnitude >= c.warning_fraction * bound
                       else 1 if magnitude >= c.caution_fraction * bound else 0)
        self._action = "idle" if code == IDLE else "yield"
        self._reason = (f"pivot offset at its limit {c.max_pivot_offset:.3g} m"
                        if code == AT_LIMIT else "")
        if code != IDLE:
            pivot = self._core.pivot_offset
            pivot.setflags(write=False)
            self._pivot = pivot

    # ---- the mode -----------------------------------------------------------------------------
    def target(self, t: float, tip_pose_in_base) -> TipTarget:
        core = self._core
        reading = self.reading
        if not core.q_valid:
            note = "no joint state yet"
        elif reading is None:
            note = "no handle reading"
        elif t - reading.t > self._timeout:
            note = f"handle silent for {t - reading.t:.3g} s (> {self._timeout:.3g} s)"
        elif reading.saturated:
            note = "handle reading saturated"
        else:
            out = np.empty(12)
            code = core.target(tip_pose_in_base, reading.force_in_handle,
                               reading.torque_in_handle, self.joystick, out)
            if not code & _FAILED:  # the target is in out (made without the checks: the core
                # made it from a finite pose, joints and reading, the direction normalised)
                self._push = code == RCM_PUSH
                if self._hand_note:
                    self._hand_note, self._key = "", None
                out.setflags(write=False)
                target = _new(TipTarget)
                target.__dict__.update(position_in_eye=out[0:3], direction_in_eye=out[3:6],
                                       velocity_in_eye=out[6:9],
                                       angular_velocity_in_eye=out[9:12])
                return target
            if code & POSE_NOT_FINITE:
                raise ValueError(f"tip_pose_in_base: expected a finite 4x4 pose (got "
                                 f"{tip_pose_in_base!r})")
            note = ("handle reading not finite" if code & WRENCH_NOT_FINITE
                    else "no joint state yet")
        if note != self._hand_note:
            self._hand_note, self._key = note, None
        self._push = False
        pose = np.asarray(tip_pose_in_base, dtype=float)
        target = TipTarget(pose[:3, 3] - self._centre, pose[:3, 2])  # checks the pose
        core.hold(pose)  # hold where the tool is, the filter restarts from rest
        return target

    def conclude(self, output, data) -> CooperativeStatus:
        """After the controller's step: the status, with the constraints holding the tool."""
        if output is not None and output.status in _SOLVED:
            key = (self._core.active_groups(data.workspace, output.qd, ACTIVE_TOLERANCE),
                   output.relaxed, bool(output.saturated), self._push)
        else:
            key = (0, (), False, self._push)
        if key == self._key:
            return self.status
        self._key = key
        self.status = CooperativeStatus(
            LEVELS[self._level], self._level, self._magnitude, self._depth,
            self._action if self.config.adaptive else "off",
            self._reason if not self._hand_note else (
                f"{self._reason}; {self._hand_note}" if self._reason else self._hand_note),
            self._pivot, _resisting(key), self._hand_note)
        return self.status


class CooperativeLoop(ControlLoop):
    """:class:`~sheris.control.modes.ControlLoop` for the cooperative mode: before each step
    the mode observes the state (the FBG sample, the pivot offset into the controller's
    workspace), after it the mode's status names the constraints that held the tool.
    :attr:`statuses` keeps each cycle's :class:`CooperativeStatus` when ``keep_log``."""

    def __init__(self, controller, mode: CooperativeMode, *, keep_log: bool = True):
        super().__init__(controller, mode, keep_log=keep_log)
        self.statuses: list[CooperativeStatus] = []

    def __call__(self, state) -> np.ndarray:
        mode = self.mode
        try:
            mode.observe(state, self.data)
        except Exception as exc:  # a bad FBG sample must not stop the loop: the offset holds
            mode.refuse(f"exception in the sclera-force term: {type(exc).__name__}: {exc}")
        qd = super().__call__(state)
        status = mode.conclude(self.last, self.data)
        if self.keep_log:
            self.statuses.append(status)
        return qd


_FLOAT = np.dtype(float)
_SOLVED = frozenset(("ok", "relaxed"))
_NO_NUMBERS = np.empty(0)


def _vector(x) -> np.ndarray:
    """``x`` as a 1-D float array for the core (empty when it is not one: the core then takes
    it for no joint state, or refuses the sample)."""
    if type(x) is np.ndarray and x.dtype == _FLOAT and x.ndim == 1:
        return x
    try:
        a = np.asarray(x, dtype=float)
    except (TypeError, ValueError):
        return _NO_NUMBERS
    return a if a.ndim == 1 else _NO_NUMBERS


_new = object.__new__
#: The core's codes that leave no target in its output.
_FAILED = WRENCH_NOT_FINITE | NO_JOINTS | POSE_NOT_FINITE


_RESISTING: dict = {}


def _resisting(key) -> tuple:
    """The constraint groups holding the tool for a status key (active-row mask, relaxed
    groups, saturated, the hand pushing sideways at the pivot), cached: a few keys recur."""
    names = _RESISTING.get(key)
    if names is None:
        mask, relaxed, saturated, push = key
        groups = {g for g in range(len(GROUPS)) if mask >> g & 1}
        groups.update(GROUPS.index(g) for g in relaxed)
        names = tuple(GROUPS[g] for g in sorted(groups))
        if saturated:
            names += ("joint_box",)
        if push and "rcm" not in names:
            names = ("rcm",) + names
        _RESISTING[key] = names
    return names


def cross(a, b) -> np.ndarray:
    """a x b of two 3-vectors as an array (np.cross costs ~20x more for one pair)."""
    return np.array(_cross(a, b))
