"""The cooperative mode's per-cycle arithmetic in Python: the reference implementation.

:class:`ReferenceCore` has the interface of the C++ core's ``_core.CooperativeCore`` (which
the mode runs by default) and computes the same numbers the straightforward way, on Python
floats and numpy, so that the tests pin the fast path to it (1e-12) on random and adversarial
inputs; ``CooperativeMode(..., core="python")`` runs the mode on it. What the steps compute is
in :mod:`sheris.control.cooperative`'s module doc. Units SI (m, rad, s, N, N·m).
"""

from __future__ import annotations

import math

import numpy as np

from .. import _core
from .bodies import TOOL_FRAME
from .constraints import GROUP_ROWS, GROUPS

#: Bits of :meth:`ReferenceCore.target`'s code (the C++ core's kCoop* constants).
WRENCH_NOT_FINITE, RCM_PUSH, NO_JOINTS, POSE_NOT_FINITE = 1, 2, 4, 8
#: Codes of :meth:`ReferenceCore.sclera`.
IDLE, YIELD, AT_LIMIT = 0, 1, 2
_ROW_GROUP = np.repeat(np.arange(len(GROUPS)), GROUP_ROWS)


class ReferenceCore:
    """The reference arithmetic of the cooperative mode (mutable: the filters, the reference,
    the pivot offset, the FBG samples). ``params``: the dict of
    :func:`sheris.control.cooperative.core_params`."""

    def __init__(self, model, params: dict):
        self._model = model
        self.p = dict(params)
        self._centre = tuple(params["eye_centre"])
        self._trocar = tuple(params["trocar"])
        self.reset()

    def reset(self) -> None:
        self._s1 = [0.0] * 6
        self._s2 = [0.0] * 6
        self._fbg: list[np.ndarray] = []
        self.pivot_offset = np.zeros(3)
        self._sclera = np.full(3, np.nan)
        self._ref = None
        self._q = None
        self.lateral = 0.0

    # ---- the sclera-force term ----------------------------------------------------------------
    def observe(self, ws, q, fbg) -> int:
        q = np.asarray(q, dtype=float)
        self._q = q.copy() if q.shape == (7,) and np.all(np.isfinite(q)) else None
        if fbg is not None:
            f = np.array(fbg, dtype=float)
            if f.shape != (9,):
                ws.rcm_offset = self.pivot_offset
                raise ValueError(f"fbg_shifts: expected 9 numbers (got {f.size})")
            self._fbg.append(f)
        ws.rcm_offset = self.pivot_offset
        return len(self._fbg)

    def fbg_mean(self, out) -> None:
        if not self._fbg:
            raise ValueError("fbg_mean: no samples summed")
        out[:] = np.mean(self._fbg, axis=0)
        self._fbg.clear()

    def sclera(self, force_in_base) -> int:
        p = self.p
        f = np.asarray(force_in_base, dtype=float)
        if np.all(np.isfinite(self._sclera)):
            self._sclera = self._sclera + p["sclera_alpha"] * (f - self._sclera)
        else:
            self._sclera = f.copy()
        magnitude = float(np.linalg.norm(self._sclera))
        excess = magnitude - p["caution"]
        if excess <= 0.0:
            return IDLE
        speed = min(p["sclera_gain"] * excess, p["max_pivot_speed"])
        offset = self.pivot_offset + speed * p["estimate_period"] * self._sclera / magnitude
        n = float(np.linalg.norm(offset))
        code = YIELD
        if n > p["max_pivot_offset"]:
            offset = offset * (p["max_pivot_offset"] / n)
            code = AT_LIMIT
        self.pivot_offset = offset
        return code

    # ---- the admittance -----------------------------------------------------------------------
    def hold(self, tip_pose) -> None:
        pose = np.asarray(tip_pose, dtype=float)
        self._s1 = [0.0] * 6
        self._s2 = [0.0] * 6
        self.lateral = 0.0
        self._ref = (_sub(pose[:3, 3].tolist(), self._centre), tuple(pose[:3, 2].tolist()))

    def target(self, tip_pose, force_in_handle, torque_in_handle, joystick, out) -> int:
        p = self.p
        pose = np.asarray(tip_pose, dtype=float)
        if pose.shape != (4, 4) or not np.all(np.isfinite(pose)):
            return POSE_NOT_FINITE
        q = self._q
        if q is None:
            return NO_JOINTS
        f_h = np.asarray(force_in_handle, dtype=float)
        tau_h = np.asarray(torque_in_handle, dtype=float)
        if not (np.all(np.isfinite(f_h)) and np.all(np.isfinite(tau_h))):
            return WRENCH_NOT_FINITE
        tip, direction = pose[:3, 3].tolist(), tuple(pose[:3, 2].tolist())
        tip_in_eye = _sub(tip, self._centre)
        if self._ref is None:
            self._ref = (tip_in_eye, direction)
        tool = _core.forward_frames(self._model, q)[TOOL_FRAME]
        R = tool[:3, :3].tolist()
        handle = tool[:3, 3].tolist()
        u = (R[0][2], R[1][2], R[2][2])
        pivot = _add(self._trocar, self.pivot_offset.tolist())
        force = _rotate_by(R, f_h.tolist())
        r = _sub(handle, pivot)
        torque = _add(_rotate_by(R, tau_h.tolist()), _cross(r, force))
        a, s1, s2 = p["filter_alpha"], self._s1, self._s2
        w = force + torque
        for i in range(6):
            s1[i] += a * (w[i] - s1[i])
            s2[i] += a * (s1[i] - s2[i])
        force = _shrink(s2[:3], p["force_dead_band"])
        torque = _shrink(s2[3:], p["torque_dead_band"])
        v_pivot, omega, self.lateral = twist(p["force_gain"], p["torque_gain"], force, torque, u,
                                             r)
        along = _dot(_sub(pivot, handle), u)
        foot = _add(handle, _scale(u, along))
        v = _add(v_pivot, _cross(omega, _sub(tip, foot)))
        j = np.asarray(joystick, dtype=float)
        if j.any():
            J = _core.jacobian(self._model, q)
            extra = (J[:, 5:7] @ (p["joystick_rate"] * j)).tolist()
            v, omega = _add(v, extra[:3]), _add(omega, extra[3:])
        v, omega = _cap(v, p["max_tip_speed"]), _cap(omega, p["max_angular_speed"])
        p_ref, d_ref = self._ref
        dt = p["timestep"]
        p_ref = _leash(_add(p_ref, _scale(v, dt)), tip_in_eye, p["reference_leash"])
        d_ref = _leash_direction(_rotate(d_ref, _scale(omega, dt)), direction,
                                 p["direction_leash"])
        self._ref = (p_ref, d_ref)
        out[0:3] = p_ref
        out[3:6] = np.asarray(d_ref) / np.linalg.norm(d_ref)
        out[6:9] = v
        out[9:12] = omega
        return RCM_PUSH if self.lateral > p["rcm_push_speed"] else 0

    @staticmethod
    def active_groups(ws, qd, tolerance: float) -> int:
        active = (ws.A @ np.asarray(qd, dtype=float)) >= ws.b - tolerance
        return int(sum(1 << int(g) for g in set(_ROW_GROUP[active].tolist())))

    # ---- what the mode reads ------------------------------------------------------------------
    @property
    def q_valid(self) -> bool:
        return self._q is not None

    @property
    def sclera_force(self) -> np.ndarray:
        return self._sclera.copy()

    @property
    def has_reference(self) -> bool:
        return self._ref is not None

    @property
    def reference(self):
        return (np.array(self._ref[0]), np.array(self._ref[1])) if self._ref else \
            (np.zeros(3), np.zeros(3))

    @property
    def fbg_count(self) -> int:
        return len(self._fbg)


def twist(force_gain: float, torque_gain: float, f, tau, u, r):
    """The admittance law on float triples: ``(v_pivot, omega, lateral_speed)`` (see
    :func:`sheris.control.cooperative.admittance_twist`)."""
    axial = _dot(f, u)
    v = _scale(u, force_gain * axial)
    tu = _dot(tau, u)
    omega = _scale(_sub(tau, _scale(u, tu)), torque_gain)
    rr = _dot(r, r)
    explained = _scale(_cross(tau, r), 1.0 / rr) if rr > 0.0 else (0.0, 0.0, 0.0)
    explained = _sub(explained, _scale(u, _dot(explained, u)))
    sideways = _sub(_sub(f, _scale(u, axial)), explained)
    return v, omega, force_gain * _norm(sideways)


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
