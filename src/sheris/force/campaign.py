"""Synthetic data: a calibration rig campaign, held-out rig loads, and random in-eye samples.

The rig holds the tool straight with S as its frame and applies known point loads: forces at
the tip, forces at several positions along the shaft (which make known moments at segments II
and III), and no load (for the bias). ``RigData`` is what the rig records. Units: N, m.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .geometry import ShaftGeometry
from .params import Calibration, SensorParams


@dataclass(frozen=True)
class RigData:
    """Rig readings (M rows): a tip load and a shaft load each row (either may be zero).

    Attributes:
        tip_force: (M, 3) N at the tip of the straight snake, in S.
        shaft_force: (M, 3) N at ``shaft_position``, in S.
        shaft_position: (M,) m proximal of the snake base (>= 0).
        shifts: (M, 9) m, the interrogator's readings (mean of ``n_averaged`` samples).
    """

    tip_force: np.ndarray
    shaft_force: np.ndarray
    shaft_position: np.ndarray
    shifts: np.ndarray

    def __len__(self) -> int:
        return len(self.shifts)

    def __post_init__(self):
        m = len(self.shifts)
        for name, width in (("tip_force", 3), ("shaft_force", 3), ("shifts", 9)):
            a = getattr(self, name)
            if np.shape(a) != (m, width):
                raise ValueError(f"{name}: expected shape ({m}, {width}) (got {np.shape(a)})")
        if np.shape(self.shaft_position) != (m,):
            raise ValueError(f"shaft_position: expected shape ({m},) "
                             f"(got {np.shape(self.shaft_position)})")
        for name in ("tip_force", "shaft_force", "shaft_position"):
            a = np.asarray(getattr(self, name), dtype=float)
            if not np.all(np.isfinite(a)):
                i = int(np.argmax(~np.isfinite(a).reshape(m, -1).all(axis=1)))
                raise ValueError(f"{name}[{i}]: must be finite (got {a[i].tolist()!r})")
        if np.any(np.asarray(self.shaft_position) < 0.0):
            i = int(np.argmax(np.asarray(self.shaft_position) < 0.0))
            raise ValueError(f"shaft_position[{i}]: must be >= 0 (got {self.shaft_position[i]!r})")

    def geometry(self, snake_length: float) -> ShaftGeometry:
        return ShaftGeometry.straight(snake_length, self.shaft_position)

    def concat(self, other: RigData) -> RigData:
        return RigData(*(np.concatenate([getattr(self, k), getattr(other, k)])
                         for k in ("tip_force", "shaft_force", "shaft_position", "shifts")))


def rig_shifts(sensor, tip_force, shaft_force, shaft_position, rng, *, noise: bool = True,
               n_averaged: int = 200, temperature_drift: float = 0.0) -> np.ndarray:
    """The sensor's shifts for rig loads; ``temperature_drift`` (K): std of a random
    temperature change per reading and segment."""
    geometry = ShaftGeometry.straight(sensor.robot.params.snake.length, shaft_position)
    dT = rng.normal(0.0, temperature_drift, (len(geometry), 3)) if temperature_drift else 0.0
    return sensor.shifts_from_geometry(geometry, tip_force, shaft_force, temperature_change=dT,
                                       noise=noise, rng=rng, n_averaged=n_averaged)


def _lateral(directions: int, magnitudes) -> np.ndarray:
    angles = 2.0 * np.pi * np.arange(directions) / directions
    return np.array([[m * np.cos(a), m * np.sin(a), 0.0] for m in magnitudes for a in angles])


def rig_campaign(sensor, rng, *, directions: int = 8,
                 tip_magnitudes=(0.002, 0.005, 0.010, 0.020),
                 shaft_positions=(0.005, 0.010, 0.015, 0.020),
                 shaft_magnitudes=(0.02, 0.05, 0.10), unloaded: int = 20,
                 noise: bool = True, n_averaged: int = 200,
                 temperature_drift: float = 0.0) -> RigData:
    """A calibration campaign like a rig's: ``unloaded`` readings, tip loads in ``directions``
    lateral directions at each magnitude (N), and shaft loads in those directions at each
    position (m proximal of the snake base) and magnitude."""
    tip = _lateral(directions, tip_magnitudes)
    shaft = _lateral(directions, shaft_magnitudes)
    n_shaft = len(shaft) * len(shaft_positions)
    rows_tip = np.vstack([np.zeros((unloaded, 3)), tip, np.zeros((n_shaft, 3))])
    rows_shaft = np.vstack([np.zeros((unloaded + len(tip), 3)),
                            np.tile(shaft, (len(shaft_positions), 1))])
    pos = np.concatenate([np.zeros(unloaded + len(tip)),
                          np.repeat(np.asarray(shaft_positions, dtype=float), len(shaft))])
    shifts = rig_shifts(sensor, rows_tip, rows_shaft, pos, rng, noise=noise,
                        n_averaged=n_averaged, temperature_drift=temperature_drift)
    return RigData(rows_tip, rows_shaft, pos, shifts)


def rig_validation(sensor, rng, count: int = 200, *, tip_max: float = 0.010,
                   shaft_max: float = 0.10, positions=(0.004, 0.020), noise: bool = True,
                   n_averaged: int = 200, temperature_drift: float = 0.0) -> RigData:
    """Held-out rig loads: a random lateral tip load (|F| <= tip_max) and a random lateral
    shaft load (|F| <= shaft_max) at a random position in ``positions`` (m), every reading."""
    def lateral(fmax):
        a = rng.uniform(0.0, 2.0 * np.pi, count)
        r = fmax * np.sqrt(rng.uniform(0.0, 1.0, count))
        return np.column_stack([r * np.cos(a), r * np.sin(a), np.zeros(count)])

    tip, shaft = lateral(tip_max), lateral(shaft_max)
    pos = rng.uniform(positions[0], positions[1], count)
    shifts = rig_shifts(sensor, tip, shaft, pos, rng, noise=noise, n_averaged=n_averaged,
                        temperature_drift=temperature_drift)
    return RigData(tip, shaft, pos, shifts)


def as_built(params: SensorParams, rng, *, perturbation: float = 0.1,
             bias_std: float = 5e-11) -> Calibration:
    """A random as-built tool: each matrix entry off by ``perturbation`` of the segment's
    sensitivity (fibre angles and gains off), a random bias of ``bias_std`` (m) per grating."""
    mats = []
    for K in params.calibration.matrices:
        scale = np.abs(K).max()
        mats.append(K + perturbation * scale * rng.normal(0.0, 1.0, K.shape))
    return Calibration(*mats, bias=rng.normal(0.0, bias_std, 9))


def random_configurations(robot, rng, count: int, *, dist=(0.004, 0.020), rod: float = 0.3,
                          bend: float | None = None, margin: float | None = None) -> np.ndarray:
    """(count, 7) joint configurations through the trocar: ``dist`` uniform in the range (m),
    roll and tilt uniform in ±rod (rad), snake yaw and pitch uniform within ±bend (default:
    their limits), within the joint limits and with the tip inside the eye by ``margin``
    (default: the retina margin). ValueError when none of 10 000 draws qualifies."""
    if isinstance(count, bool) or not isinstance(count, (int, np.integer)) or count < 1:
        raise ValueError(f"count: expected an integer >= 1 (got {count!r})")
    margin = robot.eye.retina_margin if margin is None else margin
    out, tried = [], 0
    while sum(len(o) for o in out) < count:
        if tried >= 10_000 and not any(len(o) for o in out):
            raise ValueError(f"random_configurations: none of {tried} draws with dist in "
                             f"{tuple(dist)!r} m, rod ±{rod} rad, bend ±{bend} rad is within "
                             f"the joint limits with the tip inside the eye")
        m = 2 * count + 16
        tried += m
        b = np.minimum(robot.upper[5:], -robot.lower[5:]) if bend is None else np.full(2, bend)
        q_eye = np.column_stack([rng.uniform(dist[0], dist[1], m), rng.uniform(-rod, rod, m),
                                 rng.uniform(-rod, rod, m), rng.uniform(-b[1], b[1], m),
                                 rng.uniform(-b[0], b[0], m)])
        q = robot.from_eye_batch(q_eye)
        tip = robot.forward_batch(q)[:, :3, 3]
        ok = (robot.eye.depth_inside(tip) > margin) & np.all(q >= robot.lower, axis=1) \
            & np.all(q <= robot.upper, axis=1)
        out.append(q[ok])
    return np.concatenate(out)[:count]


def random_loads(rng, count: int, *, tip_max: float = 0.010, sclera_max: float = 0.10):
    """Random forces: tip (count, 3) uniform in a ball of ``tip_max`` (N), sclera (count, 3)
    uniform in a ball of ``sclera_max`` (N)."""
    def ball(r):
        v = rng.normal(size=(count, 3))
        v /= np.linalg.norm(v, axis=1, keepdims=True)
        return v * (r * rng.uniform(0.0, 1.0, count) ** (1.0 / 3.0))[:, None]

    return ball(tip_max), ball(sclera_max)
