"""The FBG instrument's forward model: forces in, 9 wavelength shifts out (m).

Physics: the shaft section at segment j carries the bending moment of every force distal to it,
``M_j = sum_i (p_i - p_j) x F_i``: the tip force at the tool tip, and the sclera force at the
trocar point on the shaft for the sections proximal to it (``a_j > dist``). Three fibres at 120°
see the two lateral components of ``M_j`` in S (not torsion, not axial force). Shifts:
``K_j load_j + bias + c_T ΔT + noise``, where segment I's load is the lateral force that gives
``M_I`` at the nominal lever arm ``L_I`` (segment I to the tip of the straight snake),
``(M_y, -M_x) / L_I``, and segments II, III's load is ``(M_x, M_y)`` itself. Out-of-band shifts
read as the band edge (``±saturation``), as an interrogator's peak would.

The sclera force acts at the point of the shaft line nearest the trocar, ``dist`` proximal of
S. When the instrument is barely inserted (``dist <= a_I``) it loads segment I too, and for
``dist < 0`` that point lies past the snake base (the contact is then on the snake, taken as
on its straight base): the physics still holds, and the estimator flags such samples.
"""

from __future__ import annotations

import math

import numpy as np

from .. import _core
from ..kinematics import checks
from .beam import section_moment
from .geometry import Columns, ShaftGeometry, ShaftKinematics
from .ops import columns, matmul3, matTvec3, matvec3
from .params import GRATINGS, SEGMENT_GRATINGS, Calibration, SensorParams, from_robot_params


def _rows(name: str, value, n: int, width: int) -> np.ndarray:
    """(n, width) finite array from (width,) (broadcast) or (n, width)."""
    a = checks.array(name, value, "numbers")
    if a.shape == (width,):
        a = np.broadcast_to(checks.vector(name, a, width), (n, width))
    else:
        a = checks.batch(name, a, width)
        if len(a) != n:
            raise ValueError(f"{name}: expected {n} rows (got {len(a)})")
    return a


def _per_segment(name: str, value, n: int) -> np.ndarray:
    """Temperature change (K): scalar, (N,) or (N, 3) per segment → (N, 3)."""
    a = checks.array(name, value, "a number or one per segment")
    if a.ndim == 0:
        a = np.full((n, 3), float(a))
    elif a.shape == (n,):
        a = np.repeat(a[:, None], 3, axis=1)
    elif a.shape != (n, 3):
        raise ValueError(f"{name}: expected a number, ({n},) or ({n}, 3) (got shape {a.shape})")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name}: must be finite (got {a.tolist()!r})")
    return a


def _one_row(name: str, value, width: int) -> list:
    """:func:`_rows` for a batch of one, as floats ((width,) or (1, width); same checks)."""
    a = checks.array(name, value, "numbers")
    if a.shape == (width,):
        return checks.vector(name, a, width).tolist()
    if a.shape == (1, width) and math.isfinite(sum(a[0].tolist())):
        return a[0].tolist()
    return _rows(name, a, 1, width)[0].tolist()  # the other shapes, or raises naming the row


def _one_temperature(name: str, value) -> list:
    """:func:`_per_segment` for a batch of one, as floats (a number, (1,) or (1, 3))."""
    a = checks.array(name, value, "a number or one per segment")
    if a.ndim == 0 and math.isfinite(a):
        return [float(a)] * 3
    return _per_segment(name, a, 1)[0].tolist()


def _one_per_segment(name: str, value) -> list:
    """Temperature change (K) of one sample: a number, (1,), or one per segment (3,) or
    (1, 3) → 3 floats."""
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        t = [float(value)] * 3
    else:
        a = checks.array(name, value, "a number or one per segment")
        if a.size == 1 and a.ndim <= 1:
            t = [float(a.reshape(()))] * 3
        elif a.shape in ((3,), (1, 3)):
            t = a.reshape(3).tolist()
        else:
            raise ValueError(f"{name}: expected a number or one per segment, (3,) "
                             f"(got shape {a.shape})")
    if not all(map(math.isfinite, t)):
        raise ValueError(f"{name}: must be finite (got {t!r})")
    return t


def load_columns(a, lever_I: float, c: Columns, f_tip_in_tip, f_sclera_in_base):
    """What each segment's fibres sense, ``[(l0, l1)] * 3`` (numbers of :mod:`.ops`): segment
    I's lateral force at the nominal lever arm (N), segments II and III's lateral moment in S
    (N·m), for segments ``a`` (m proximal of S)."""
    R_bs, s, dist = c.R_bs, c.s, c.dist
    z0, z1, z2 = R_bs[0][2], R_bs[1][2], R_bs[2][2]  # the shaft axis in B
    f = matvec3(matmul3(R_bs, c.R_st), f_tip_in_tip)  # the tip force in B
    Rp = matvec3(R_bs, c.p)
    tip = (s[0] + Rp[0], s[1] + Rp[1], s[2] + Rp[2])
    contact = (s[0] - dist * z0, s[1] - dist * z1, s[2] - dist * z2)
    out = []
    for j, a_j in enumerate(a):
        section = (s[0] - a_j * z0, s[1] - a_j * z1, s[2] - a_j * z2)
        # the shaft beam's moment (the one its bending integrates, sheris.force.beam); the
        # sclera force only loads sections proximal to it
        m = section_moment(section, tip, f, contact, f_sclera_in_base, a_j > dist)
        m_x, m_y, _ = matTvec3(R_bs, m)  # in S
        out.append((m_y / lever_I, -m_x / lever_I) if j == 0 else (m_x, m_y))
    return out


def segment_loads(params: SensorParams, lever_I: float, geometry: ShaftGeometry,
                  tip_force_in_tip, sclera_force_in_base) -> np.ndarray:
    """(N, 3, 2) what each segment's fibres sense: segment I's lateral force at the nominal
    lever arm (N), segments II and III's lateral moment in S (N·m)."""
    f_tip = columns(np.atleast_2d(np.asarray(tip_force_in_tip, dtype=float)))
    f_sclera = columns(np.atleast_2d(np.asarray(sclera_force_in_base, dtype=float)))
    loads = load_columns(params.segment_positions.tolist(), lever_I, Columns.of(geometry),
                         f_tip, f_sclera)
    n = max(f_tip.shape[-1], f_sclera.shape[-1], len(geometry))
    out = np.empty((n, 3, 2))
    for j in range(3):
        for k in range(2):
            out[:, j, k] = loads[j][k]
    return out


class FbgSensor:
    """The instrument's 9 FBGs on a robot. Immutable; build with :meth:`from_robot`.

    Attributes:
        params: the sensor parameters (``[force_sensor]`` of the robot's file).
        calibration: the matrices and bias the gratings actually have (default: the file's).
        lever_I: segment I's nominal lever arm (m): segment I to the tip of the straight snake.
    """

    def __init__(self, robot, params: SensorParams, calibration: Calibration | None = None):
        self.robot = robot
        self.params = params
        self.calibration = calibration or params.calibration
        self.lever_I = params.nominal_lever_I(robot.params.snake.length)
        self.kinematics = ShaftKinematics(robot)
        # the parameters as floats, read once (the math runs on floats for one sample)
        self._a = params.segment_positions.tolist()
        self._K = [K.tolist() for K in self.calibration.matrices]
        self._bias = self.calibration.bias.tolist()
        self._c_T = float(params.temperature_coefficient)
        k = self.kinematics  # the same numbers for the C++ core's one-sample path
        self._core = _core.FbgSensorCore(
            robot.model, np.array(k._R0_t), np.array(k._p0), np.array(k._trocar),
            np.array(self._a), self.lever_I, [np.array(K) for K in self._K],
            np.array(self._bias), self._c_T, float(params.saturation))

    @classmethod
    def from_robot(cls, robot, calibration: Calibration | None = None) -> FbgSensor:
        """The sensor of ``robot.params.sections["force_sensor"]``; ``ParameterError`` names
        any bad field. ``calibration`` replaces the file's matrices and bias."""
        return cls(robot, from_robot_params(robot.params), calibration)

    # ---- forward model -------------------------------------------------------------------
    def wavelength_shifts(self, q, tip_force_in_tip, sclera_force_in_base, *,
                          temperature_change=0.0, noise=False, rng=None,
                          n_averaged: int = 1) -> np.ndarray:
        """The 9 shifts (m, interrogator order) at joints q (7,) for the force on the tool tip
        (3,) N in the tip frame T and the sclera force (3,) N in the base frame at the trocar
        point on the shaft (its component along the shaft is not sensed). ``temperature_change``
        (K): a number or one per segment (3,). ``noise``: add white noise of ``noise_std``
        (divided by ``sqrt(n_averaged)``, for the mean of that many samples) from ``rng``.

        One call into the C++ core (~15x faster than on Python floats); the same numbers as a row of
        :meth:`wavelength_shifts_batch`, bit for bit."""
        out = np.empty(GRATINGS)
        t = temperature_change
        if type(t) is float and t - t == 0.0 and type(n_averaged) is int and n_averaged >= 1:
            try:  # arrays of 7, 3 and 3 finite numbers straight to the core
                done = _core.fbg_shifts(self._core, out, q, tip_force_in_tip,
                                        sclera_force_in_base, t, t, t, not noise)
            except TypeError:  # not such arrays: the checks below name the field
                done = False
            if done:
                if noise:
                    self._finish(out, noise, rng, self.params.averaged_noise_std(n_averaged))
                return out
        # the checks (in this order) name the bad field; then the same call on checked arrays
        q = checks.vector("q", q, 7)
        f_tip = checks.vector("tip_force_in_tip", tip_force_in_tip, 3)
        f_sclera = checks.vector("sclera_force_in_base", sclera_force_in_base, 3)
        dT = _one_per_segment("temperature_change", temperature_change)
        sigma = self.params.averaged_noise_std(n_averaged)
        _core.fbg_shifts(self._core, out, q, f_tip, f_sclera, *dT, not noise)
        return self._finish(out, noise, rng, sigma) if noise else out

    def wavelength_shifts_floats(self, q, tip_force_in_tip, sclera_force_in_base, *,
                                 temperature_change=0.0, noise=False, rng=None,
                                 n_averaged: int = 1) -> np.ndarray:
        """:meth:`wavelength_shifts` on Python floats (:mod:`.ops`), the path before the C++
        core: the same numbers; kept as an oracle and as the benchmark's baseline."""
        q = checks.vector("q", q, 7)
        f_tip = checks.vector("tip_force_in_tip", tip_force_in_tip, 3).tolist()
        f_sclera = checks.vector("sclera_force_in_base", sclera_force_in_base, 3).tolist()
        dT = _one_per_segment("temperature_change", temperature_change)
        sigma = self.params.averaged_noise_std(n_averaged)
        shifts = self._one(self.kinematics.columns_one(q), f_tip, f_sclera, dT)
        return self._finish(shifts, noise, rng, sigma)

    def wavelength_shifts_batch(self, q, tip_force_in_tip, sclera_force_in_base, *,
                                temperature_change=0.0, noise=False, rng=None,
                                n_averaged: int = 1) -> np.ndarray:
        """(N, 9) shifts for q (N, 7), tip forces (N, 3) in T and sclera forces (N, 3) in B
        (each may also be a single (3,) for all); temperature change a number, (N,) or (N, 3)."""
        q = checks.batch("q", q, 7)
        k = self.kinematics
        return self._shifts_batch(k.columns_one(q[0]) if len(q) == 1 else k.columns(q), len(q),
                                  tip_force_in_tip, sclera_force_in_base, temperature_change,
                                  noise, rng, n_averaged)

    def shifts_from_geometry(self, geometry: ShaftGeometry, tip_force_in_tip,
                             sclera_force_in_base, *, temperature_change=0.0, noise=False,
                             rng=None, n_averaged: int = 1) -> np.ndarray:
        """:meth:`wavelength_shifts_batch` for a given :class:`ShaftGeometry`."""
        return self._shifts_batch(Columns.of(geometry), len(geometry), tip_force_in_tip,
                                  sclera_force_in_base, temperature_change, noise, rng,
                                  n_averaged)

    def _shifts_batch(self, c: Columns, n: int, tip_force_in_tip, sclera_force_in_base,
                      temperature_change, noise, rng, n_averaged) -> np.ndarray:
        """``c``: float columns when n = 1 (one sample on floats), else arrays."""
        sigma = self.params.averaged_noise_std(n_averaged)
        if n == 1:
            shifts = self._one(c, _one_row("tip_force_in_tip", tip_force_in_tip, 3),
                               _one_row("sclera_force_in_base", sclera_force_in_base, 3),
                               _one_temperature("temperature_change", temperature_change))[None]
        else:
            f_tip = _rows("tip_force_in_tip", tip_force_in_tip, n, 3)
            f_sclera = _rows("sclera_force_in_base", sclera_force_in_base, n, 3)
            dT = _per_segment("temperature_change", temperature_change, n)
            shifts = np.empty((n, 9))
            for k, column in enumerate(self._shift_columns(c.arrays(), columns(f_tip),
                                                           columns(f_sclera), columns(dT))):
                shifts[:, k] = column
        return self._finish(shifts, noise, rng, sigma)

    def _one(self, c: Columns, f_tip, f_sclera, dT) -> np.ndarray:
        """(9,) shifts of one sample from float columns and 3-lists. The forward model only
        adds and multiplies (and divides by the positive lever_I), so floats never raise where
        numpy would not (an overflow is inf in both)."""
        return np.array(self._shift_columns(c, f_tip, f_sclera, dT))

    def _shift_columns(self, c: Columns, f_tip, f_sclera, dT) -> list:
        """The 9 noise-free shifts before saturation, numbers of :mod:`.ops`."""
        loads = load_columns(self._a, self.lever_I, c, f_tip, f_sclera)
        out = [0.0] * 9
        for j, idx in enumerate(SEGMENT_GRATINGS):
            (l0, l1), K, t = loads[j], self._K[j], self._c_T * dT[j]
            for r, k in enumerate(idx):
                out[k] = (K[r][0] * l0 + K[r][1] * l1 + t) + self._bias[k]
        return out

    def _finish(self, shifts: np.ndarray, noise, rng, sigma: float) -> np.ndarray:
        """Noise, then the band edge: in place."""
        if noise:
            shifts += np.random.default_rng(rng).normal(0.0, sigma, shifts.shape)
        limit = self.params.saturation
        return np.minimum(np.maximum(shifts, -limit, out=shifts), limit, out=shifts)
