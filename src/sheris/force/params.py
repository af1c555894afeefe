"""The FBG sensor's parameters: the ``[force_sensor]`` section of the robot parameter file.

Read through ``sheris.model.fields.Table``, so any bad value (missing, wrong type, non-finite,
out of range, unknown key) raises ``ParameterError`` naming the field and the value. Units: m,
rad, N, K; wavelength shifts in m (1 pm = 1e-12 m).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..geometry.arrays import frozen_array as _frozen
from ..model.fields import ParameterError, Table, check_vector

SECTION = "force_sensor"
SEGMENTS = ("I", "II", "III")
#: Interrogator order is fibre by fibre: grating k of segment j is shift ``3 * k + j``.
SEGMENT_GRATINGS = ((0, 3, 6), (1, 4, 7), (2, 5, 8))
GRATINGS = 9


def check_matrix(field: str, value: Any) -> np.ndarray:
    """A 3x2 matrix of finite numbers (list of 3 rows of 2) whose two columns stay independent
    once each segment's common mode is removed (else the segment cannot resolve 2 components)."""
    if not isinstance(value, (list, tuple)) or len(value) != 3:
        raise ParameterError(field, "expected 3 rows of 2 numbers", value)
    K = np.array([check_vector(f"{field}[{i}]", row, 2) for i, row in enumerate(value)])
    centred = K - K.mean(axis=0)
    s = np.linalg.svd(centred, compute_uv=False)
    if s[0] == 0.0 or s[1] / s[0] < 1e-6:
        raise ParameterError(field, "singular once the common mode is removed: the three "
                             "gratings cannot resolve two lateral components", value)
    return K


def check_bias(field: str, value: Any) -> np.ndarray:
    return np.array(check_vector(field, value, GRATINGS))


@dataclass(frozen=True)
class Calibration:
    """What a calibration fits: the three 3x2 matrices and the 9 unloaded readings (m).

    ``K_I`` maps segment I's lateral force at the nominal lever arm (N) to its three shifts (m/N);
    ``K_II``, ``K_III`` map the lateral bending moment in S (N·m) to shifts (m/(N·m)). Rows are
    in fibre order; ``bias`` is in interrogator order. Arrays are read-only.
    """

    K_I: np.ndarray
    K_II: np.ndarray
    K_III: np.ndarray
    bias: np.ndarray

    def __post_init__(self):
        for name in ("K_I", "K_II", "K_III"):
            object.__setattr__(self, name, _frozen(check_matrix(name, np.asarray(
                getattr(self, name), dtype=float).tolist())))
        object.__setattr__(self, "bias", _frozen(check_bias("bias", np.asarray(
            self.bias, dtype=float).tolist())))

    @property
    def matrices(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return (self.K_I, self.K_II, self.K_III)

    @classmethod
    def from_table(cls, t: Table) -> Calibration:
        mats = {k: check_matrix(f"{t.path}.{k}" if t.path else k, t.raw(k))
                for k in ("K_I", "K_II", "K_III")}
        bias = check_bias(f"{t.path}.bias" if t.path else "bias", t.raw("bias"))
        t.finish()
        return cls(bias=bias, **mats)

    def to_dict(self) -> dict:
        return {"K_I": self.K_I.tolist(), "K_II": self.K_II.tolist(),
                "K_III": self.K_III.tolist(), "bias": self.bias.tolist()}


@dataclass(frozen=True)
class EstimatorSettings:
    """Thresholds of the estimator (SI); their values are in the parameter file only.

    Attributes:
        axial_std_limit: the tip force component along segment I's lever arm is reported only
            when its propagated std is at most this (N); otherwise it is flagged unobservable.
        depth_force_threshold: the contact location and insertion depth are unknown when the
            part of the sclera force that locates the contact is below this (N).
        axial_force_bound: the largest unobserved tip force component (N) the depth estimate
            must tolerate; it sets how much the in-bend-plane moments count for locating.
        drift_limit: a segment's common-mode shift beyond this (m) is flagged as drift.
        mismatch_sigma: the sensor's insertion depth disagreeing with the kinematic one by more
            than this many std is flagged.
    """

    axial_std_limit: float
    depth_force_threshold: float
    axial_force_bound: float
    drift_limit: float
    mismatch_sigma: float

    @classmethod
    def from_table(cls, t: Table) -> EstimatorSettings:
        s = cls(axial_std_limit=t.number("axial_std_limit", positive=True),
                depth_force_threshold=t.number("depth_force_threshold", nonnegative=True),
                axial_force_bound=t.number("axial_force_bound", nonnegative=True),
                drift_limit=t.number("drift_limit", positive=True),
                mismatch_sigma=t.number("mismatch_sigma", positive=True))
        t.finish()
        return s


@dataclass(frozen=True)
class SensorParams:
    """The FBG instrument as the parameter file states it. Immutable.

    Attributes:
        segment_positions: (3,) m, segments I, II, III measured proximally from the snake base
            along the shaft; strictly increasing.
        fibre_angles: (3,) rad, the fibres about z of S0 from x_S0 toward y_S0.
        temperature_coefficient: m/K, the shift per kelvin, common to a segment's gratings.
        noise_std: m, white noise std per grating per interrogator sample.
        saturation: m, a shift of this magnitude or more is out of band (saturated).
        calibration: the matrices and bias of the instrument.
        estimator: the estimator's thresholds.
    """

    segment_positions: np.ndarray
    fibre_angles: np.ndarray
    temperature_coefficient: float
    noise_std: float
    saturation: float
    calibration: Calibration
    estimator: EstimatorSettings

    @property
    def segment_spacing(self) -> float:
        """Δl, segment II to segment III (m)."""
        return float(self.segment_positions[2] - self.segment_positions[1])

    def nominal_lever_I(self, snake_length: float) -> float:
        """Segment I's nominal lever arm (m): segment I to the tip of the straight snake of
        ``snake_length`` (m), at which K_I's load is the lateral force."""
        return float(self.segment_positions[0]) + snake_length

    def averaged_noise_std(self, n_averaged) -> float:
        """Noise std (m) of the mean of ``n_averaged`` interrogator samples,
        ``noise_std / sqrt(n_averaged)``; ValueError unless it is an integer >= 1."""
        if isinstance(n_averaged, bool) or not isinstance(n_averaged, (int, np.integer)) \
                or n_averaged < 1:
            raise ValueError(f"n_averaged: expected an integer >= 1 (got {n_averaged!r})")
        return self.noise_std / math.sqrt(n_averaged)


def from_section(data: Any, path: str = SECTION) -> SensorParams:
    """Validate a parsed ``[force_sensor]`` table."""
    t = Table(data, path)
    positions = np.array(t.vector("segment_positions", 3))
    field = f"{path}.segment_positions"
    if positions[0] < 0.0:
        raise ParameterError(f"{field}[0]", "must be >= 0", float(positions[0]))
    for i in (1, 2):
        if positions[i] <= positions[i - 1]:
            raise ParameterError(f"{field}[{i}]", f"must be > segment {SEGMENTS[i - 1]}'s "
                                 f"position ({positions[i - 1]!r})", float(positions[i]))
    angles = np.array(t.vector("fibre_angles", 3))
    params = SensorParams(
        segment_positions=_frozen(positions),
        fibre_angles=_frozen(angles),
        temperature_coefficient=t.number("temperature_coefficient", nonnegative=True),
        noise_std=t.number("noise_std", nonnegative=True),
        saturation=t.number("saturation", positive=True),
        calibration=Calibration.from_table(t.table("calibration")),
        estimator=EstimatorSettings.from_table(t.table("estimator")),
    )
    t.finish()
    return params


def from_robot_params(robot_params) -> SensorParams:
    """The sensor of a robot's parameter file; the segments must lie on the rigid shaft."""
    sections = robot_params.sections
    if SECTION not in sections:
        raise ParameterError(SECTION, "missing from the robot parameter file",
                             robot_params.source)
    params = from_section(sections[SECTION])
    shaft = robot_params.tool.shaft_length
    if params.segment_positions[2] >= shaft:
        raise ParameterError(f"{SECTION}.segment_positions[2]",
                             f"must lie on the shaft (< shaft_length {shaft!r})",
                             float(params.segment_positions[2]))
    return params


def nominal_matrices(fibre_angles, tip_sensitivity: float, shaft_sensitivity: float):
    """Nominal K_I (m/N) and K_II = K_III (m/(N·m)) from the fibre angles and sensitivities:
    rows ``s [cos, sin]`` on the lateral force, ``c [-sin, cos]`` on the lateral moment, so a
    force toward a fibre and the moment it makes farther up the shaft shift it the same way."""
    a = np.asarray(fibre_angles, dtype=float)
    K_I = tip_sensitivity * np.column_stack([np.cos(a), np.sin(a)])
    K_shaft = shaft_sensitivity * np.column_stack([-np.sin(a), np.cos(a)])
    return K_I, K_shaft, K_shaft.copy()
