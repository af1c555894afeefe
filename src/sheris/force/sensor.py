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

import numpy as np

from ..kinematics import checks
from .geometry import ShaftGeometry, ShaftKinematics
from .params import SEGMENT_GRATINGS, Calibration, SensorParams, from_robot_params


def _rows(name: str, value, n: int, width: int) -> np.ndarray:
    """(n, width) finite array from (width,) (broadcast) or (n, width)."""
    a = np.asarray(value, dtype=float)
    if a.shape == (width,):
        a = np.broadcast_to(checks.vector(name, a, width), (n, width))
    else:
        a = checks.batch(name, a, width)
        if len(a) != n:
            raise ValueError(f"{name}: expected {n} rows (got {len(a)})")
    return a


def _per_segment(name: str, value, n: int) -> np.ndarray:
    """Temperature change (K): scalar, (N,) or (N, 3) per segment → (N, 3)."""
    a = np.asarray(value, dtype=float)
    if a.ndim == 0:
        a = np.full((n, 3), float(a))
    elif a.shape == (n,):
        a = np.repeat(a[:, None], 3, axis=1)
    elif a.shape != (n, 3):
        raise ValueError(f"{name}: expected a number, ({n},) or ({n}, 3) (got shape {a.shape})")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name}: must be finite (got {a.tolist()!r})")
    return a


def segment_loads(params: SensorParams, lever_I: float, geometry: ShaftGeometry,
                  tip_force_in_tip, sclera_force_in_base) -> np.ndarray:
    """(N, 3, 2) what each segment's fibres sense: segment I's lateral force at the nominal
    lever arm (N), segments II and III's lateral moment in S (N·m)."""
    g = geometry
    R_bs = g.R_base_snake_base
    z = g.shaft_axis_in_base
    tip_in_base = g.tip_in_base
    f_tip = (R_bs @ g.R_snake_base_tip
             @ np.asarray(tip_force_in_tip, dtype=float)[..., None])[..., 0]
    f_sclera = np.asarray(sclera_force_in_base, dtype=float)
    contact = g.point_on_shaft_in_base(g.dist)
    n = max(len(f_tip), len(f_sclera), len(g))
    loads = np.empty((n, 3, 2))
    for j, a in enumerate(params.segment_positions):
        section = g.point_on_shaft_in_base(a)
        moment = np.cross(tip_in_base - section, f_tip)
        loaded = (a > g.dist)[:, None]  # the sclera force only loads sections proximal to it
        moment = moment + np.where(loaded, np.cross(contact - section, f_sclera), 0.0)
        m = (np.swapaxes(R_bs, 1, 2) @ moment[..., None])[..., 0]  # in S
        if j == 0:
            loads[:, 0, 0] = m[:, 1] / lever_I
            loads[:, 0, 1] = -m[:, 0] / lever_I
        else:
            loads[:, j] = m[:, :2]
    return loads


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
        (divided by ``sqrt(n_averaged)``, for the mean of that many samples) from ``rng``."""
        q = checks.vector("q", q, 7)
        t = np.asarray(temperature_change, dtype=float)
        if t.shape == (3,):
            t = t[None, :]
        return self.wavelength_shifts_batch(
            q[None], checks.vector("tip_force_in_tip", tip_force_in_tip, 3)[None],
            checks.vector("sclera_force_in_base", sclera_force_in_base, 3)[None],
            temperature_change=t, noise=noise, rng=rng, n_averaged=n_averaged)[0]

    def wavelength_shifts_batch(self, q, tip_force_in_tip, sclera_force_in_base, *,
                                temperature_change=0.0, noise=False, rng=None,
                                n_averaged: int = 1) -> np.ndarray:
        """(N, 9) shifts for q (N, 7), tip forces (N, 3) in T and sclera forces (N, 3) in B
        (each may also be a single (3,) for all); temperature change a number, (N,) or (N, 3)."""
        geometry = self.kinematics.geometry(checks.batch("q", q, 7))
        return self.shifts_from_geometry(geometry, tip_force_in_tip, sclera_force_in_base,
                                         temperature_change=temperature_change, noise=noise,
                                         rng=rng, n_averaged=n_averaged)

    def shifts_from_geometry(self, geometry: ShaftGeometry, tip_force_in_tip,
                             sclera_force_in_base, *, temperature_change=0.0, noise=False,
                             rng=None, n_averaged: int = 1) -> np.ndarray:
        """:meth:`wavelength_shifts_batch` for a given :class:`ShaftGeometry`."""
        n = len(geometry)
        f_tip = _rows("tip_force_in_tip", tip_force_in_tip, n, 3)
        f_sclera = _rows("sclera_force_in_base", sclera_force_in_base, n, 3)
        dT = _per_segment("temperature_change", temperature_change, n)
        sigma = self.params.averaged_noise_std(n_averaged)
        loads = segment_loads(self.params, self.lever_I, geometry, f_tip, f_sclera)
        shifts = np.empty((n, 9))
        cal = self.calibration
        for j, K in enumerate(cal.matrices):
            idx = list(SEGMENT_GRATINGS[j])
            shifts[:, idx] = loads[:, j] @ K.T + self.params.temperature_coefficient * dT[:, [j]]
        shifts += cal.bias
        if noise:
            rng = np.random.default_rng(rng)
            shifts += rng.normal(0.0, sigma, shifts.shape)
        limit = self.params.saturation
        return np.clip(shifts, -limit, limit)
