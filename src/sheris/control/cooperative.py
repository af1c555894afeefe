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
from .bodies import TOOL_FRAME
from .constraints import GROUP_ROWS, GROUPS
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
_ROW_GROUP = np.repeat(np.arange(len(GROUPS)), GROUP_ROWS)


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


class _LowPass:
    """Two first-order stages in series (critically damped second order) on a 6-vector of
    floats."""

    def __init__(self, cutoff: float, dt: float, size: int):
        self.a = 1.0 - math.exp(-2.0 * math.pi * cutoff * dt)
        self.size = size
        self.reset()

    def __call__(self, x) -> list:
        a, s1, s2 = self.a, self.s1, self.s2
        for i in range(self.size):
            s1[i] += a * (x[i] - s1[i])
            s2[i] += a * (s1[i] - s2[i])
        return s2

    def reset(self) -> None:
        self.s1 = [0.0] * self.size
        self.s2 = [0.0] * self.size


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
    v, omega, lateral = _twist(config, f, tau, u, r)
    return np.array(v), np.array(omega), lateral


class CooperativeMode:
    """The cooperative mode of a robot (mutable): call :meth:`set_inputs` with the latest
    handle reading and joystick, then run it in a :class:`CooperativeLoop`.

    ``monitor``: a :class:`~sheris.force.ForceMonitor` for the sclera force (made from the
    robot when None and the term is on)."""

    name = "cooperative"

    def __init__(self, robot, config: CooperativeConfig | None = None, *, monitor=None):
        config = CooperativeConfig() if config is None else config
        if not isinstance(config, CooperativeConfig):
            raise ValueError(f"config: expected a CooperativeConfig (got {config!r})")
        self.robot = robot
        self._model = robot.model
        self.config = config
        self._centre_list = tuple(float(x) for x in robot.eye.centre_in_base)
        self._trocar_list = tuple(float(x) for x in robot.eye.instrument_trocar_in_base)
        if monitor is None and config.adaptive:
            from ..force import ForceEstimator, ForceMonitor

            monitor = ForceMonitor(ForceEstimator.from_robot(robot),
                                   sample_period=config.timestep * config.force_every)
        self.monitor = monitor
        self._filter = _LowPass(config.cutoff, config.timestep, 6)
        self.reset()

    def reset(self) -> None:
        """Forget the filters, the reference, the pivot offset and the inputs."""
        self._filter.reset()
        self.reading = None
        self.joystick = np.zeros(2)
        self.pivot_offset = np.zeros(3)
        self._ref: tuple[np.ndarray, np.ndarray] | None = None
        self._fbg: list[np.ndarray] = []
        self._sclera = np.full(3, np.nan)
        self._depth = float("nan")
        self._action, self._reason = ("yield" if self.config.adaptive else "off"), ""
        self._lateral = 0.0
        self._hand_note = ""
        self._q = None
        self.status = CooperativeStatus("ok", 0, float("nan"), float("nan"), self._action, "",
                                        self.pivot_offset, (), "")

    # ---- inputs -------------------------------------------------------------------------------
    def set_inputs(self, reading, joystick=(0.0, 0.0)) -> None:
        """The latest :class:`~sheris.sim.handle.HandleReading` (None: none yet) and the
        joystick's two deflections (yaw, pitch) in [-1, 1]. ``ValueError`` naming the field for
        a joystick that is not two finite numbers in [-1, 1]."""
        j = np.asarray(joystick, dtype=float)
        if j.shape != (2,) or not np.all(np.isfinite(j)) or np.any(np.abs(j) > 1.0):
            raise ValueError(f"joystick: expected two deflections in [-1, 1] (got {joystick!r})")
        self.reading = reading
        self.joystick = j

    def observe(self, state, data) -> None:
        """Before the controller's step: the FBG sample, the sclera-force term and the pivot
        offset into the controller's workspace."""
        q = np.asarray(state.q, dtype=float)
        # the kinematics are read without their checks in target(): a q that is not 7
        # finite numbers is none at all (the controller then refuses it, a safe stop)
        self._q = q if q.shape == (7,) and math.isfinite(float(q.sum())) else None
        c = self.config
        if c.adaptive:
            self._fbg.append(np.array(state.fbg_shifts))
            if len(self._fbg) >= c.force_every:
                self._sclera_term(np.mean(self._fbg, axis=0), self._q)
                self._fbg.clear()
        data.workspace.rcm_offset = self.pivot_offset

    def _sclera_term(self, shifts, q) -> None:
        c = self.config
        e = self.monitor.step(shifts, q, n_averaged=c.force_every)
        flags = int(e.status[0]) & int(REFUSED)
        f = np.asarray(e.sclera_force_in_base[0], dtype=float)
        if flags or not np.all(np.isfinite(f)):
            self._action = "hold"
            self._reason = ("estimate refused (" + format_status(flags or int(e.status[0]))
                            + "): pivot offset held")
            return
        self._depth = float(e.insertion_depth[0])
        dt = c.timestep * c.force_every
        if np.all(np.isfinite(self._sclera)):
            self._sclera += (1.0 - math.exp(-dt / c.force_filter)) * (f - self._sclera)
        else:
            self._sclera = f.copy()
        magnitude = float(np.linalg.norm(self._sclera))
        excess = magnitude - c.caution_fraction * c.sclera_bound
        self._reason = ""
        if excess <= 0.0:
            self._action = "idle"
            return
        self._action = "yield"
        speed = min(c.sclera_gain * excess, c.max_pivot_speed)
        offset = self.pivot_offset + speed * dt * self._sclera / magnitude
        n = float(np.linalg.norm(offset))
        if n > c.max_pivot_offset:
            offset *= c.max_pivot_offset / n
            self._reason = f"pivot offset at its limit {c.max_pivot_offset:.3g} m"
        self.pivot_offset = offset

    # ---- the mode -----------------------------------------------------------------------------
    def target(self, t: float, tip_pose_in_base) -> TipTarget:
        # on Python floats: a cycle's few dozen 3-vector operations cost far less than as
        # numpy calls (each ~1 us of overhead)
        c = self.config
        pose = np.asarray(tip_pose_in_base, dtype=float)
        tip, direction = pose[:3, 3].tolist(), pose[:3, 2].tolist()
        q = self._q
        reading = self.reading
        tip_in_eye = _sub(tip, self._centre_list)
        if self._ref is None:
            self._ref = (tip_in_eye, direction)
        note = ""
        if q is None:
            note = "no joint state yet"
        elif reading is None:
            note = "no handle reading"
        elif t - reading.t > c.handle_timeout:
            note = f"handle silent for {t - reading.t:.3g} s (> {c.handle_timeout:.3g} s)"
        elif reading.saturated:
            note = "handle reading saturated"
        self._hand_note = note
        if note:  # hold where the tool is, the filter restarts from rest
            self._filter.reset()
            self._lateral = 0.0
            self._ref = (tip_in_eye, direction)
            return TipTarget(tip_in_eye, direction)
        tool = _core.forward_frames(self._model, q)[TOOL_FRAME]  # q: checked in observe
        R = tool[:3, :3].tolist()
        handle = tool[:3, 3].tolist()
        u = (R[0][2], R[1][2], R[2][2])
        pivot = _add(self._trocar_list, self.pivot_offset.tolist())
        force = _rotate_by(R, reading.force_in_handle.tolist())
        r = _sub(handle, pivot)
        torque = _add(_rotate_by(R, reading.torque_in_handle.tolist()), _cross(r, force))
        w = self._filter(force + torque)
        force = _shrink(w[:3], c.force_dead_band)
        torque = _shrink(w[3:], c.torque_dead_band)
        v_pivot, omega, self._lateral = _twist(c, force, torque, u, r)
        # the pivot's foot on the shaft: where the tool turns about
        along = _dot(_sub(pivot, handle), u)
        foot = _add(handle, _scale(u, along))
        v = _add(v_pivot, _cross(omega, _sub(tip, foot)))
        if self.joystick.any():
            J = _core.jacobian(self._model, q)
            twist = (J[:, 5:7] @ (c.joystick_rate * self.joystick)).tolist()
            v, omega = _add(v, twist[:3]), _add(omega, twist[3:])
        v, omega = _cap(v, c.max_tip_speed), _cap(omega, c.max_angular_speed)
        p_ref, d_ref = self._ref
        p_ref = _leash(_add(p_ref, _scale(v, c.timestep)), tip_in_eye, c.reference_leash)
        d_ref = _leash_direction(_rotate(d_ref, _scale(omega, c.timestep)), direction,
                                 c.direction_leash)
        self._ref = (p_ref, d_ref)
        return TipTarget(p_ref, d_ref, v, omega)

    def conclude(self, output, data) -> CooperativeStatus:
        """After the controller's step: the status, with the constraints holding the tool."""
        c = self.config
        resisting = ()
        if output is not None and output.status in ("ok", "relaxed"):
            ws = data.workspace
            active = (ws.A @ output.qd) >= ws.b - ACTIVE_TOLERANCE
            if active.any() or output.relaxed:
                groups = set(_ROW_GROUP[active].tolist())
                groups.update(GROUPS.index(g) for g in output.relaxed)
                resisting = tuple(GROUPS[g] for g in sorted(groups))
            if output.saturated:
                resisting += ("joint_box",)
        if self._lateral > c.rcm_push_speed and "rcm" not in resisting:
            resisting = ("rcm",) + resisting
        s = self._sclera
        magnitude = math.sqrt(float(s @ s))  # NaN before the first estimate
        level = 0
        if magnitude == magnitude:
            bound = c.sclera_bound
            level = (3 if magnitude >= bound else 2 if magnitude >= c.warning_fraction * bound
                     else 1 if magnitude >= c.caution_fraction * bound else 0)
        reason = self._reason if not self._hand_note else (
            f"{self._reason}; {self._hand_note}" if self._reason else self._hand_note)
        self.status = CooperativeStatus(LEVELS[level], level, magnitude, self._depth,
                                        self._action if c.adaptive else "off", reason,
                                        self.pivot_offset, resisting, self._hand_note)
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
        try:
            self.mode.observe(state, self.data)
        except Exception as exc:  # a bad FBG sample must not stop the loop: the offset holds
            self.mode._action = "hold"
            self.mode._reason = f"exception in the sclera-force term: {type(exc).__name__}: {exc}"
        qd = super().__call__(state)
        status = self.mode.conclude(self.last, self.data)
        if self.keep_log:
            self.statuses.append(status)
        return qd


def _sub(a, b):
    return (a[0] - b[0], a[1] - b[1], a[2] - b[2])


def _add(a, b):
    return (a[0] + b[0], a[1] + b[1], a[2] + b[2])


def _scale(a, k):
    return (a[0] * k, a[1] * k, a[2] * k)


def _dot(a, b) -> float:
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _cross(a, b):
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def _norm(a) -> float:
    return math.sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2])


def _rotate_by(R, x):
    """R x for a 3x3 as nested lists."""
    return (R[0][0] * x[0] + R[0][1] * x[1] + R[0][2] * x[2],
            R[1][0] * x[0] + R[1][1] * x[1] + R[1][2] * x[2],
            R[2][0] * x[0] + R[2][1] * x[1] + R[2][2] * x[2])


def _shrink(v, band: float):
    n = _norm(v)
    return _scale(v, 1.0 - band / n) if n > band else (0.0, 0.0, 0.0)


def _twist(c, f, tau, u, r):
    """:func:`admittance_twist` on float triples."""
    axial = _dot(f, u)
    v = _scale(u, c.force_gain * axial)
    tu = _dot(tau, u)
    omega = _scale(_sub(tau, _scale(u, tu)), c.torque_gain)
    rr = _dot(r, r)
    explained = _scale(_cross(tau, r), 1.0 / rr) if rr > 0.0 else (0.0, 0.0, 0.0)
    explained = _sub(explained, _scale(u, _dot(explained, u)))
    sideways = _sub(_sub(f, _scale(u, axial)), explained)
    return v, omega, c.force_gain * _norm(sideways)


def _cap(v, limit: float):
    n = _norm(v)
    return _scale(v, limit / n) if n > limit else v


def _leash(p, anchor, radius: float):
    d = _sub(p, anchor)
    n = _norm(d)
    return _add(anchor, _scale(d, radius / n)) if n > radius else p


def _rotate(d, rotation):
    """``d`` turned by the rotation vector ``rotation`` (Rodrigues), unit length."""
    angle = _norm(rotation)
    if angle == 0.0:
        return d
    k = _scale(rotation, 1.0 / angle)
    ca, sa = math.cos(angle), math.sin(angle)
    out = _add(_add(_scale(d, ca), _scale(_cross(k, d), sa)), _scale(k, _dot(k, d) * (1 - ca)))
    return _scale(out, 1.0 / _norm(out))


def _leash_direction(d, anchor, limit: float):
    angle = math.acos(max(-1.0, min(1.0, _dot(d, anchor))))
    if angle <= limit:
        return d
    axis = _cross(anchor, d)
    n = _norm(axis)
    return d if n == 0.0 else _rotate(anchor, _scale(axis, limit / n))


def cross(a, b) -> np.ndarray:
    """a x b of two 3-vectors as an array (np.cross costs ~20x more for one pair)."""
    return np.array(_cross(a, b))
