"""Forces and insertion depth from the 9 wavelength shifts, vectorised over samples.

:class:`ForceEstimator` holds an immutable readout model (built once from the calibration) and
applies the closed form of :mod:`sheris.force.closed_form` chunk by chunk on arrays, or to one
sample on Python floats (the same code, the same numbers: :mod:`sheris.force.ops`); the
derivation, the observability rule and the depth weighting are documented there and in
docs/force.md. One sample at one configuration runs in the C++ core (cpp/src/fbg.cpp: the same
arithmetic in the same order, so the same numbers bit for bit; tests/force/test_core.py).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .. import _core
from ..kinematics import checks
from .closed_form import FIELDS, UNKNOWN_WHEN, ReadoutModel, solve
from .geometry import Columns, ShaftGeometry, ShaftKinematics
from .ops import ARRAYS, FLOAT_ERRORS, FLOATS, columns
from .params import GRATINGS, Calibration, SensorParams, from_robot_params
from .status import Status, dead_mask, format_status

#: Noise floor (m) for the observability and weighting decisions when ``noise_std`` is 0, so
#: round-off is never amplified into a number (1e-6 pm, far below any interrogator).
SIGMA_FLOOR = 1e-18
#: Samples per chunk: the elementwise pipeline stays in cache (several times faster).
CHUNK = 4096
#: Joint values this far past a limit (m or rad) still count as within it (round-off of a
#: configuration computed at the limit).
LIMIT_TOLERANCE = 1e-9


@dataclass(frozen=True)
class ForceEstimate:
    """Per-sample estimates (leading dimension N). NaN marks a value that cannot be given;
    ``status`` says why (see :class:`~sheris.force.status.Status`).

    Attributes:
        tip_force_in_tip: (N, 3) N, force on the tool tip in the tip frame T. Where
            ``axial_observable`` is False it is the part perpendicular to
            ``lever_direction_in_tip`` (the lateral-only estimate): the component along that
            direction is unknown, not zero.
        tip_force_std_in_tip: (N, 3) N, its standard deviation per component.
        axial_observable: (N,) whether the tip force along the lever is estimated.
        lever_direction_in_tip: (N, 3) unit vector in T, segment I toward the tip (for a
            straight snake: the tip axis).
        axial_std: (N,) N, std of the tip force along the lever (inf for a straight snake,
            NaN where the sclera force is unknown).
        sclera_force_in_base: (N, 3) N, lateral sclera force in B (its component along the
            shaft is not sensed and reported as zero).
        sclera_force_std_in_base: (N, 3) N.
        insertion_depth: (N,) m, the sensed distance from the sclera contact along the shaft
            to the snake base (``dist`` of ``Robot.to_eye``); NaN when unknown.
        insertion_depth_std: (N,) m.
        locating_force: (N,) N, the part of the sclera force that locates the contact.
        contact_point_in_base: (N, 3) m, the sensed sclera contact on the shaft.
        kinematic_insertion_depth: (N,) m, ``dist`` from the configuration (used for ``f``
            and the in-bend sclera force).
        status: (N,) int, bit flags.
        bad_gratings: (N, 9) bool, gratings that were non-finite, saturated or dead.
    """

    tip_force_in_tip: np.ndarray
    tip_force_std_in_tip: np.ndarray
    axial_observable: np.ndarray
    lever_direction_in_tip: np.ndarray
    axial_std: np.ndarray
    sclera_force_in_base: np.ndarray
    sclera_force_std_in_base: np.ndarray
    insertion_depth: np.ndarray
    insertion_depth_std: np.ndarray
    locating_force: np.ndarray
    contact_point_in_base: np.ndarray
    kinematic_insertion_depth: np.ndarray
    status: np.ndarray
    bad_gratings: np.ndarray

    def __len__(self) -> int:
        return len(self.status)

    @property
    def depth_known(self) -> np.ndarray:
        return (self.status & int(Status.DEPTH_UNKNOWN)) == 0

    def status_text(self, i: int | None = None) -> str | list[str]:
        """Sample i's status as ``"OK"`` or flag names joined by ``|``; without ``i``, the
        list of every sample's."""
        if i is None:
            return [format_status(v) for v in self.status]
        return format_status(self.status[i])


class ForceEstimator:
    """Estimator of tip force, sclera force and insertion depth. Immutable.

    Build with :meth:`from_robot`; ``calibration`` replaces the file's matrices and bias (for
    instance one loaded with :func:`sheris.force.calibration.load_calibration`).
    ``zero_is_dead``: a shift of exactly 0.0 is a dead grating (default: when the noise model
    is > 0, under which a live grating never reads an exact number; noise-free simulated
    shifts can, so pass False to estimate those with the noise model's std).
    """

    def __init__(self, robot, params: SensorParams, calibration: Calibration | None = None,
                 *, zero_is_dead: bool | None = None):
        self.robot = robot
        self.params = params
        self.calibration = calibration or params.calibration
        self.lever_I = params.nominal_lever_I(robot.params.snake.length)
        self.model = ReadoutModel(params, self.calibration, self.lever_I,
                                  params.noise_std > 0.0 if zero_is_dead is None
                                  else bool(zero_is_dead))
        self.kinematics = ShaftKinematics(robot)
        # joint limits as floats (a check of one configuration costs ~1 µs)
        lower, upper = robot.lower - LIMIT_TOLERANCE, robot.upper + LIMIT_TOLERANCE
        self._limits = list(zip(lower.tolist(), upper.tolist()))
        # the one-sample path in the C++ core: the same numbers
        m, k, s = self.model, self.kinematics, params.estimator
        self._core = _core.FbgEstimatorCore(
            robot.model, np.array(k._R0_t), np.array(k._p0), np.array(k._trocar),
            [np.array(W) for W in m.W_blocks], np.array(m.cov_entries), np.array(m.bias),
            np.array(m.a_floats), m.saturation, m.zero_is_dead, np.array(m.lever_constants),
            np.array([s.axial_std_limit, s.depth_force_threshold, s.axial_force_bound,
                      s.drift_limit, s.mismatch_sigma]), lower, upper)
        self._variances: dict[int, float] = {}  # n_averaged -> the grating noise variance

    @classmethod
    def from_robot(cls, robot, calibration: Calibration | None = None, *,
                   zero_is_dead: bool | None = None) -> ForceEstimator:
        """The estimator of ``robot.params.sections["force_sensor"]`` (the ``[force_sensor]``
        table of its parameter file); ``ParameterError`` names any bad field. ``calibration``
        (for instance from :func:`sheris.force.calibration.load_calibration`) replaces the
        file's matrices and bias; ``zero_is_dead`` as for the constructor."""
        return cls(robot, from_robot_params(robot.params), calibration,
                   zero_is_dead=zero_is_dead)

    def estimate(self, shifts, q, *, n_averaged: int = 1, dead_gratings=None) -> ForceEstimate:
        """Estimates for shifts (N, 9) or (9,) (m, interrogator order; NaN/inf allowed, they
        are flagged) at joints q (7,) or (1, 7) for all samples, or (N, 7) (m, rad).
        ``n_averaged``: each row is the mean of that many interrogator samples.
        ``dead_gratings``: indices or a (9,) mask. A configuration outside the joint limits
        (the measured q of a robot past its limits) gives ``OUT_OF_LIMITS`` and NaN forces
        and depth: the kinematic model the estimate rests on does not hold there.

        One sample at one configuration is one call into the C++ core (~15x faster than on
        Python floats, ~0.44 ms on one-element arrays), with the numbers that sample gets in a
        batch, bit for bit."""
        if dead_gratings is None and type(n_averaged) is int:
            variance = self._variances.get(n_averaged)  # an n_averaged checked before
            if variance is not None:  # (9,) shifts and a finite q (7,) straight to the core
                e = self.estimate_one(shifts, q, variance)
                if e is not None:
                    return e
        # the checks (in this order) name the bad field
        x = _shifts(shifts)
        q = checks.array("q", q, "7 numbers or an (N, 7) array")
        q = checks.vector("q", q, 7) if q.ndim == 1 else checks.batch("q", q, 7)
        sigma = self._sigma(n_averaged)
        dead = _dead(dead_gratings)
        if q.ndim == 1 or len(q) == 1:
            q1 = q if q.ndim == 1 else q[0]
            outside = self._outside_limits(q1.tolist())
            geometry = self.kinematics.columns_one(q1)
            if len(x) == 1:  # checked: the core cannot refuse them
                return self.estimate_one(x[0], q1, self._variance(n_averaged, sigma),
                                         dead_bits(dead))
            geometry = geometry.arrays()
            e = self._run(x, lambda lo, hi: geometry, sigma, dead)
            return mark_out_of_limits(e, slice(None)) if outside else e
        if len(q) != len(x):
            raise ValueError(f"q: expected one configuration, (7,) or (1, 7), or one per "
                             f"sample, ({len(x)}, 7) (got {len(q)} configurations for "
                             f"{_count(len(x), 'sample')})")
        # the kinematics chunk by chunk too: its outputs then stay in cache
        e = self._run(x, lambda lo, hi: self.kinematics.columns(q[lo:hi]), sigma, dead)
        outside = np.any((q < self.robot.lower - LIMIT_TOLERANCE)
                         | (q > self.robot.upper + LIMIT_TOLERANCE), axis=1)
        return mark_out_of_limits(e, outside) if outside.any() else e

    def _variance(self, n_averaged: int, sigma: float) -> float:
        """The noise variance for a checked ``n_averaged`` and its sigma, remembered."""
        variance = self._variances[int(n_averaged)] = sigma ** 2
        return variance

    def estimate_one(self, shifts, q, variance: float, dead: int = 0) -> ForceEstimate | None:
        """One sample in the C++ core: shifts and q arrays of 9 and 7 numbers (q finite), the
        grating noise ``variance`` (m², ``max(averaged_noise_std, SIGMA_FLOOR) ** 2``), bit k
        of ``dead`` for grating k known dead. None (nothing computed) if the inputs are not
        such arrays; :meth:`estimate` then names the bad field. Out of the joint limits:
        ``OUT_OF_LIMITS`` as for :meth:`estimate`."""
        values = np.empty(VALUES)
        flags = np.empty(1 + GRATINGS, dtype=bool)
        try:
            status = _core.fbg_estimate(self._core, values, flags, shifts, q, variance, dead)
        except TypeError:  # not arrays of 9 and 7 numbers
            return None
        if status < 0:  # q not finite
            return None
        e = object.__new__(OneSampleEstimate)
        e.__dict__.update(_values=values, _flags=flags, _status=status)
        return e

    def estimate_floats(self, shifts, q, *, n_averaged: int = 1,
                        dead_gratings=None) -> ForceEstimate:
        """:meth:`estimate` of one sample (9,) at one configuration (7,) on Python floats (the
        path before the C++ core): the same numbers; an oracle and the benchmark's baseline."""
        x = _shifts(shifts)
        if len(x) != 1:
            raise ValueError(f"shifts: expected one sample, (9,) (got {len(x)} rows)")
        q = checks.vector("q", q, 7)
        sigma = self._sigma(n_averaged)
        e = self._one(x[0], self.kinematics.columns_one(q), sigma, _dead(dead_gratings))
        return mark_out_of_limits(e, slice(None)) if self._outside_limits(q.tolist()) else e

    def _outside_limits(self, q: list) -> bool:
        return any(not lo <= v <= hi for v, (lo, hi) in zip(q, self._limits))

    def estimate_from_geometry(self, shifts, geometry: ShaftGeometry, *, n_averaged: int = 1,
                               dead_gratings=None) -> ForceEstimate:
        """:meth:`estimate` for a :class:`ShaftGeometry` of N or 1 rows."""
        x = _shifts(shifts)
        if len(geometry) not in (1, len(x)):
            raise ValueError(f"geometry: expected one row or one per sample ({len(x)}) "
                             f"(got {len(geometry)} rows for {_count(len(x), 'sample')})")
        sigma = self._sigma(n_averaged)
        dead = _dead(dead_gratings)
        if len(geometry) == 1:
            columns = Columns.of(geometry)  # floats
            if len(x) == 1:
                return self._one(x[0], columns, sigma, dead)
            columns = columns.arrays()
            return self._run(x, lambda lo, hi: columns, sigma, dead)
        return self._run(x, lambda lo, hi: Columns.of(_rows(geometry, lo, hi)), sigma, dead)

    def _sigma(self, n_averaged) -> float:
        return max(self.params.averaged_noise_std(n_averaged), SIGMA_FLOOR)

    def _one(self, x: np.ndarray, geometry: Columns, sigma: float, dead) -> ForceEstimate:
        """One sample on floats; on a float division by zero or overflow, as a batch of one
        (numpy's inf/NaN semantics)."""
        try:
            parts = solve(FLOATS, self.model, x.tolist(), geometry, sigma, dead)
        except FLOAT_ERRORS:
            geometry = geometry.arrays()
            return self._run(x[None], lambda lo, hi: geometry, sigma, dead)
        return pack_one(parts)

    def _run(self, x, geometry_columns, sigma, dead) -> ForceEstimate:
        parts = []
        with np.errstate(invalid="ignore"):  # NaN shifts are flagged, not warned about
            for lo in range(0, len(x), CHUNK):
                chunk = x[lo:lo + CHUNK]
                solved = solve(ARRAYS, self.model, list(columns(chunk)),
                               geometry_columns(lo, lo + CHUNK), sigma, dead)
                parts.append(pack(solved, len(chunk)))
        if len(parts) == 1:
            return ForceEstimate(**parts[0])
        return ForceEstimate(**{k: np.concatenate([p[k] for p in parts]) for k in FIELDS})


#: Field widths (0: one number per sample) and dtypes of the outputs of ``solve``.
_WIDTH = {"tip_force_in_tip": 3, "tip_force_std_in_tip": 3, "lever_direction_in_tip": 3,
          "sclera_force_in_base": 3, "sclera_force_std_in_base": 3, "contact_point_in_base": 3,
          "bad_gratings": GRATINGS}
_DTYPE = {"axial_observable": bool, "status": np.int64, "bad_gratings": bool}


def pack(solved, n: int) -> dict:
    """The arrays of ``ForceEstimate`` for n samples from :func:`solve` on arrays."""
    values, unknown = solved
    out = {}
    for name, value, when in zip(FIELDS, values, UNKNOWN_WHEN):
        width = _WIDTH.get(name, 0)
        a = np.empty((n, width) if width else n, dtype=_DTYPE.get(name, float))
        if width:
            for i in range(width):
                a[:, i] = value[i]
        else:
            a[:] = value
        if when is not None:
            a[np.broadcast_to(unknown[when], (n,))] = np.nan
        out[name] = a
    return out


_NAN = math.nan


def pack_one(solved) -> ForceEstimate:
    """The ``ForceEstimate`` (N = 1) of :func:`solve` on floats: the float fields in one
    buffer (this order), the flags in another, handed out as views."""
    (tip, tip_std, observable, lever, axial_std, sclera, sclera_std, depth, depth_std, loc,
     contact, d, status, bad), (tip_unknown, sclera_unknown, depth_unknown) = solved
    if tip_unknown:
        tip = tip_std = _NAN3
    if sclera_unknown:
        axial_std = loc = _NAN
        sclera = sclera_std = _NAN3
    if depth_unknown:
        depth = depth_std = _NAN
        contact = _NAN3
    b = np.array((*tip, *tip_std, *lever, *sclera, *sclera_std, *contact, axial_std, depth,
                  depth_std, loc, d))
    flags = np.zeros(1 + GRATINGS, dtype=bool)  # axial_observable, bad_gratings
    if observable:
        flags[0] = True
    if True in bad:
        flags[1:] = bad
    # the dataclass's fields set at once: its frozen __init__ would set them one by one
    # through object.__setattr__ (~1.5 µs, a twentieth of the call)
    e = object.__new__(ForceEstimate)
    v0, v1, v2, v3, v4, v5, s0, s1, s2, s3, s4 = _VIEWS  # index keys, built once
    e.__dict__.update(
        tip_force_in_tip=b[v0], tip_force_std_in_tip=b[v1], axial_observable=flags[_OBSERVABLE],
        lever_direction_in_tip=b[v2], axial_std=b[s0], sclera_force_in_base=b[v3],
        sclera_force_std_in_base=b[v4], insertion_depth=b[s1], insertion_depth_std=b[s2],
        locating_force=b[s3], contact_point_in_base=b[v5], kinematic_insertion_depth=b[s4],
        status=np.array((status,), dtype=np.int64), bad_gratings=flags[_BAD])
    return e


#: The numbers of one estimate in the C++ core's buffer (pack_one's order)
VALUES = 23
#: Where each field of a one-sample estimate lies: (buffer, index) in the float values (23)
#: or the flags (axial_observable, then the 9 bad gratings)
_LAYOUT = {"tip_force_in_tip": ("_values", (None, slice(0, 3))),
           "tip_force_std_in_tip": ("_values", (None, slice(3, 6))),
           "lever_direction_in_tip": ("_values", (None, slice(6, 9))),
           "sclera_force_in_base": ("_values", (None, slice(9, 12))),
           "sclera_force_std_in_base": ("_values", (None, slice(12, 15))),
           "contact_point_in_base": ("_values", (None, slice(15, 18))),
           "axial_std": ("_values", slice(18, 19)), "insertion_depth": ("_values", slice(19, 20)),
           "insertion_depth_std": ("_values", slice(20, 21)),
           "locating_force": ("_values", slice(21, 22)),
           "kinematic_insertion_depth": ("_values", slice(22, 23)),
           "axial_observable": ("_flags", slice(0, 1)),
           "bad_gratings": ("_flags", (None, slice(1, None)))}


class OneSampleEstimate(ForceEstimate):
    """A :class:`ForceEstimate` (N = 1) of the C++ one-sample path. Its fields are the same
    arrays (views of one float and one flag buffer, ``status`` its own int64 array), made when
    first read and kept: making all fourteen costs more than the estimate itself, and a 1 kHz
    loop reads two or three."""

    def __getattr__(self, name):  # only for fields not made yet
        d = self.__dict__
        where = _LAYOUT.get(name)
        if where is not None and "_values" in d:
            a = d[name] = d[where[0]][where[1]]
        elif name == "status" and "_status" in d:
            a = d[name] = np.array((d["_status"],), dtype=np.int64)
        else:
            raise AttributeError(name)
        return a


def dead_bits(dead) -> int:
    """The 9 known-dead flags (a sequence, or a (9,) bool array) as the core's bit mask (bit
    k: grating k)."""
    if isinstance(dead, np.ndarray):
        return int(_BITS @ dead)
    return sum(1 << k for k, b in enumerate(dead) if b)


_BITS = 1 << np.arange(GRATINGS)


#: What a sample outside the joint limits gets: the flags, and its estimated fields as NaN
_OUT_FLAGS = int(Status.OUT_OF_LIMITS | Status.TIP_UNKNOWN | Status.SCLERA_UNKNOWN
                 | Status.DEPTH_UNKNOWN | Status.AXIAL_UNOBSERVABLE)
_ESTIMATED = ("tip_force_in_tip", "tip_force_std_in_tip", "axial_std", "sclera_force_in_base",
              "sclera_force_std_in_base", "insertion_depth", "insertion_depth_std",
              "locating_force", "contact_point_in_base")


def mark_out_of_limits(e: ForceEstimate, rows) -> ForceEstimate:
    """``e`` with ``rows`` (a mask or a slice) flagged ``OUT_OF_LIMITS`` and their estimated
    fields NaN, in place (the arrays are the estimate's own)."""
    for name in _ESTIMATED:
        getattr(e, name)[rows] = np.nan
    e.axial_observable[rows] = False
    e.status[rows] |= _OUT_FLAGS
    return e


def _dead(dead_gratings):
    """The 9 known-dead flags as Python bools."""
    return _ALIVE if dead_gratings is None else dead_mask(dead_gratings).tolist()


_ALIVE = (False,) * GRATINGS
_NAN3 = (_NAN,) * 3
#: pack_one's buffer: six 3-vectors as (1, 3) views, then five numbers as (1,) views
_VIEWS = (*((None, slice(3 * k, 3 * k + 3)) for k in range(6)),
          *(slice(k, k + 1) for k in range(18, 23)))
_OBSERVABLE, _BAD = slice(0, 1), (None, slice(1, None))  # in the flags buffer


def _count(n: int, noun: str) -> str:
    return f"{n} {noun}" if n == 1 else f"{n} {noun}s"


def _shifts(shifts) -> np.ndarray:
    # a copy: the caller's array is never written
    x = np.array(checks.array("shifts", shifts, "an (N, 9) array of numbers"))
    if x.ndim == 1:
        x = x[None, :]
    if x.ndim != 2 or x.shape[1] != GRATINGS:
        raise ValueError(f"shifts: expected shape (N, 9) or (9,) (got shape {x.shape})")
    if not len(x):
        raise ValueError("shifts: expected at least one sample (got 0 rows)")
    return x


def _rows(g: ShaftGeometry, lo: int, hi: int) -> ShaftGeometry:
    return ShaftGeometry(g.tip_in_snake_base[lo:hi], g.R_snake_base_tip[lo:hi],
                         g.R_base_snake_base[lo:hi], g.snake_base_in_base[lo:hi], g.dist[lo:hi])
