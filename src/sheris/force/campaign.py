"""Synthetic data: a calibration rig campaign, held-out rig loads, and random in-eye samples.

The rig holds the tool straight with S as its frame and applies known point loads: forces at
the tip, forces at several positions along the shaft (which make known moments at segments II
and III), and no load (for the bias). ``RigData`` is what the rig records. Units: N, m.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .geometry import ShaftGeometry
from .params import Calibration, SensorParams
from .status import Status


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


# ---- grating faults injected mid-run, for the monitor --------------------------------------

#: The single-grating faults :func:`fault_run` injects.
FAULT_KINDS = ("dead", "stuck", "jump", "drift")
#: A flagged sample carries one of these: its numbers are NaN or marked suspect.
FAULT_FLAGS = int(Status.NONFINITE | Status.SATURATED | Status.DEAD_GRATING
                  | Status.GRATING_FAULT | Status.INCONSISTENT | Status.CONTACT_MISMATCH
                  | Status.OUT_OF_LIMITS | Status.SEGMENT_I_OUTSIDE_EYE
                  | Status.SEGMENT_II_INSIDE_EYE)


@dataclass(frozen=True)
class FaultRun:
    """A stream of samples at one configuration with smoothly changing loads and temperature,
    and one grating going faulty at ``onset``.

    Attributes:
        q: (7,) joints (m, rad).
        shifts: (T, 9) m, what the interrogator reports (the fault included).
        tip_force_in_tip: (T, 3) N, the true tip force in T.
        sclera_force_in_base: (T, 3) N, the true lateral sclera force in B.
        grating, kind, onset: the fault: grating 0..8, one of :data:`FAULT_KINDS` (or
            ``"none"``), first faulty sample.
        size: m (jump) or m per sample (drift) of the fault, in the signed direction; 0 else.
        n_averaged: interrogator samples averaged per row.
    """

    q: np.ndarray
    shifts: np.ndarray
    tip_force_in_tip: np.ndarray
    sclera_force_in_base: np.ndarray
    grating: int
    kind: str
    onset: int
    size: float
    n_averaged: int

    def __len__(self) -> int:
        return len(self.shifts)


def _smooth_loads(rng, samples: int, knots: int, tip_max: float, sclera_max: float):
    """Loads moving smoothly (cosine-interpolated) through ``knots`` random ones."""
    tip, sclera = random_loads(rng, knots, tip_max=tip_max, sclera_max=sclera_max)
    s = np.linspace(0.0, knots - 1.0, samples)
    i = np.minimum(s.astype(int), knots - 2)
    w = (0.5 - 0.5 * np.cos(np.pi * (s - i)))[:, None]
    return tip[i] * (1 - w) + tip[i + 1] * w, sclera[i] * (1 - w) + sclera[i + 1] * w


def fault_run(sensor, rng, kind: str, grating: int, *, samples: int = 300,
              onset: int | None = None, n_averaged: int = 1, size: float | None = None,
              temperature_rate: float = 0.5, sample_period: float = 1e-3,
              q=None, tip_max: float = 0.010, sclera_max: float = 0.10) -> FaultRun:
    """A :class:`FaultRun` on ``sensor`` (its noise, ``noise_std / sqrt(n_averaged)`` = σ).

    The configuration is random in the eye (:func:`random_configurations`) unless ``q`` is
    given; the loads move through 4 random ones (tip ball ``tip_max``, sclera ball
    ``sclera_max``, N); each segment's temperature starts at a random ±5 K and ramps at a
    random rate up to ``temperature_rate`` (K/s, steps of ``sample_period`` s). The fault from
    ``onset`` (default: uniform in the first half): ``dead`` reads 0; ``stuck`` holds its
    reading at the onset or its unloaded value (bias); ``jump`` adds a step of ``size`` (m,
    default ±σ × log-uniform in [3, 1000]); ``drift`` adds ``size`` per sample (m, default
    ±σ × log-uniform in [0.1, 3]); ``none`` leaves the stream healthy."""
    if kind not in FAULT_KINDS + ("none",):
        raise ValueError(f"kind: expected one of {FAULT_KINDS + ('none',)} (got {kind!r})")
    if not 0 <= grating < 9:
        raise ValueError(f"grating: expected 0..8 (got {grating!r})")
    robot = sensor.robot
    q = random_configurations(robot, rng, 1)[0] if q is None else np.asarray(q, dtype=float)
    tip, sclera = _smooth_loads(rng, samples, 4, tip_max, sclera_max)
    t = np.arange(samples) * sample_period
    dT = rng.uniform(-5.0, 5.0, 3) + rng.uniform(-1.0, 1.0, 3) * temperature_rate * t[:, None]
    shifts = sensor.wavelength_shifts_batch(np.tile(q, (samples, 1)), tip, sclera,
                                            temperature_change=dT, noise=True, rng=rng,
                                            n_averaged=n_averaged)
    z = sensor.kinematics.geometry(q).shaft_axis_in_base[0]
    lateral = sclera - (sclera @ z)[:, None] * z
    onset = int(rng.integers(samples // 10, samples // 2)) if onset is None else int(onset)
    sigma = sensor.params.averaged_noise_std(n_averaged)
    sign = rng.choice([-1.0, 1.0])
    k, after = grating, slice(onset, None)
    if kind == "dead":
        size = 0.0
        shifts[after, k] = 0.0
    elif kind == "stuck":
        size = 0.0
        held = shifts[onset, k] if rng.random() < 0.5 else sensor.calibration.bias[k]
        shifts[after, k] = held
    elif kind == "jump":
        size = sign * sigma * math.exp(rng.uniform(math.log(3.0), math.log(1000.0))) \
            if size is None else float(size)
        shifts[after, k] += size
    elif kind == "drift":
        size = sign * sigma * math.exp(rng.uniform(math.log(0.1), math.log(3.0))) \
            if size is None else float(size)
        shifts[after, k] += size * np.arange(1, samples - onset + 1)
    else:
        size = 0.0
    limit = sensor.params.saturation
    np.clip(shifts, -limit, limit, out=shifts)
    return FaultRun(q, shifts, tip, lateral, grating, kind, onset, float(size or 0.0),
                    n_averaged)


@dataclass(frozen=True)
class FaultOutcome:
    """What a monitor made of a :class:`FaultRun`.

    Attributes:
        latency: samples from the onset to the first sample flagged with the faulty grating
            in ``bad_gratings`` (None: never): the fault found and isolated.
        flag_latency: samples from the onset to the first sample flagged at all (None:
            never): the fault no longer silent, even where another grating was blamed.
        declared: the gratings the monitor declared faulty (with the samples).
        false_alarm: a fault declared before the onset (or at all in a healthy run).
        worst_after: the largest |error| / std of a tip or sclera component over the unflagged
            samples from ``onset + settle`` on (0 if none), against the truth.
        worst_before: the same over the unflagged samples from the onset up to ``settle``.
        unflagged_after: how many samples from ``onset + settle`` on were unflagged.
        worst_kept: the largest |error| / std of the outputs still given (finite) in the
            samples that treat the faulty grating as bad: what survives the fault is right.
    """

    latency: int | None
    declared: dict
    false_alarm: bool
    worst_after: float
    worst_before: float
    unflagged_after: int
    worst_kept: float = 0.0
    flag_latency: int | None = None


def normalised_errors(e, tip_true, sclera_true) -> np.ndarray:
    """(N,) the largest |error| / std over the finite tip (T) and sclera (B) components of
    each sample; the tip against its part across the lever where the axial part is not
    observable (what the estimate claims)."""
    lever = e.lever_direction_in_tip
    along = np.sum(tip_true * lever, axis=1)[:, None] * lever
    want = np.where(e.axial_observable[:, None], tip_true, tip_true - along)
    floor = 1e-12  # N: a component that is exactly 0 in both has a round-off std
    with np.errstate(invalid="ignore"):
        tip = np.abs(e.tip_force_in_tip - want) / (e.tip_force_std_in_tip + floor)
        sclera = np.abs(e.sclera_force_in_base - sclera_true) / \
            (e.sclera_force_std_in_base + floor)
    both = np.hstack([tip, sclera])
    return np.max(np.where(np.isfinite(both), both, 0.0), axis=1)


def run_monitor(monitor, run: FaultRun, settle: int = 100) -> FaultOutcome:
    """Step ``monitor`` (reset first) through ``run`` and judge it against the truth."""
    monitor.reset()
    rows = [monitor.step(run.shifts[i], run.q, run.n_averaged) for i in range(len(run))]
    status = np.array([int(r.status[0]) for r in rows])
    bad = np.array([r.bad_gratings[0] for r in rows])
    e = _stack(rows)
    flagged = (status & FAULT_FLAGS) != 0
    errors = normalised_errors(e, run.tip_force_in_tip, run.sclera_force_in_base)
    onset = run.onset
    latency = flag_latency = None
    if run.kind != "none":
        hit = np.flatnonzero(flagged[onset:] & bad[onset:, run.grating])
        latency = int(hit[0]) if len(hit) else None
        hit = np.flatnonzero(flagged[onset:])
        flag_latency = int(hit[0]) if len(hit) else None
    declared = {k: f.sample for k, f in monitor.faults.items()}
    false_alarm = any(s < onset for s in declared.values()) if run.kind != "none" \
        else bool(declared)
    ok = ~flagged
    after = slice(onset + settle, None)
    worst_after = float(np.max(errors[after][ok[after]], initial=0.0))
    before = slice(onset, onset + settle)
    worst_before = float(np.max(errors[before][ok[before]], initial=0.0))
    isolated = bad[:, run.grating] & (np.arange(len(run)) >= onset) if run.kind != "none" \
        else np.zeros(len(run), dtype=bool)
    worst_kept = float(np.max(errors[isolated], initial=0.0))
    return FaultOutcome(latency, declared, false_alarm, worst_after, worst_before,
                        int(ok[after].sum()), worst_kept, flag_latency)


def _stack(rows):
    from .estimator import ForceEstimate
    from .closed_form import FIELDS

    return ForceEstimate(**{k: np.concatenate([getattr(r, k) for r in rows]) for k in FIELDS})
