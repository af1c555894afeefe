"""Per-sample status of a force estimate: named bit flags, and the grating fault checks.

A sample with a fault never carries a silent wrong number: the outputs the fault corrupts are
NaN and the status says why. Flags that are conditions, not faults (an unobservable axial
component, an unknown depth) keep the outputs that remain valid and say what is missing.
"""

from __future__ import annotations

from enum import IntFlag
from functools import lru_cache, reduce
from itertools import repeat
from operator import and_, eq, ge, or_, xor

import numpy as np

from .params import GRATINGS, SEGMENT_GRATINGS


class Status(IntFlag):
    """Bits of ``ForceEstimate.status`` (0 = all outputs valid and observable)."""

    NONFINITE = 1            #: a shift is NaN or infinite
    SATURATED = 2            #: a shift is at or beyond the grating's band (|shift| >= saturation)
    DEAD_GRATING = 4         #: a grating is known or detected dead (no signal)
    DRIFT = 8                #: a segment's common-mode shift exceeds drift_limit (warning)
    AXIAL_UNOBSERVABLE = 16  #: the tip force along segment I's lever is not observable
    DEPTH_UNKNOWN = 32       #: contact location and insertion depth unknown (NaN)
    SEGMENT_I_OUTSIDE_EYE = 64    #: the trocar is distal of segment I: the sclera loads it
    SEGMENT_II_INSIDE_EYE = 128   #: the trocar is proximal of segment II: sclera not measurable
    CONTACT_MISMATCH = 256   #: sensed insertion depth disagrees with the kinematic one
    TIP_UNKNOWN = 512        #: the tip force could not be estimated (NaN)
    SCLERA_UNKNOWN = 1024    #: the sclera force could not be estimated (NaN)
    #: the segments' readings disagree with the one-contact model at the kinematic trocar
    #: (the cross-segment residual beyond ``mismatch_sigma`` std): a faulty grating, a second
    #: contact or a misplaced trocar; forces kept, suspect
    INCONSISTENT = 2048
    #: :class:`~sheris.force.monitor.ForceMonitor` found a grating faulty over time (dead,
    #: stuck, a jump or a drift): which in ``bad_gratings``; its outputs NaN as for a dead one
    GRATING_FAULT = 4096
    #: the joint configuration is outside the robot's joint limits: the kinematic model the
    #: estimate rests on does not hold there, so every force and the depth are NaN
    OUT_OF_LIMITS = 8192


_NONFINITE, _SATURATED, _DEAD = (int(Status.NONFINITE), int(Status.SATURATED),
                                 int(Status.DEAD_GRATING))


def status_names(code: int) -> tuple[str, ...]:
    """Names of the bits set in a status code, lowest bit first (empty for 0)."""
    return _names(int(code))


def format_status(code: int) -> str:
    """``"OK"`` or the bit names joined by ``|``."""
    return _text(int(code))


# A 1 kHz loop formats every sample's status: remembered per code (the enum's ``&`` costs ~1 µs
# a flag, and a few hundred codes occur)
@lru_cache(maxsize=1 << 15)
def _names(code: int) -> tuple[str, ...]:
    return tuple(flag.name for flag in Status if code & flag)


@lru_cache(maxsize=1 << 15)
def _text(code: int) -> str:
    return "|".join(_names(code)) or "OK"


def dead_mask(dead_gratings) -> np.ndarray:
    """(9,) bool from None, a (9,) bool mask, or grating indices; ValueError otherwise."""
    if dead_gratings is None:
        return np.zeros(GRATINGS, dtype=bool)
    a = np.asarray(dead_gratings)
    if a.dtype == bool:
        if a.shape != (GRATINGS,):
            raise ValueError(f"dead_gratings: expected a ({GRATINGS},) mask (got shape {a.shape})")
        return a.copy()
    a = np.atleast_1d(a)
    if a.ndim != 1 or not np.issubdtype(a.dtype, np.integer) or np.any((a < 0) | (a >= GRATINGS)):
        raise ValueError(f"dead_gratings: expected grating indices 0..8 or a (9,) mask "
                         f"(got {dead_gratings!r})")
    mask = np.zeros(GRATINGS, dtype=bool)
    mask[a] = True
    return mask


def grating_faults(ops, shifts, saturation: float, dead, zero_is_dead: bool = False):
    """Faults of the 9 shift components (numbers of :mod:`sheris.force.ops`: floats of one
    sample or arrays) given the 9 known-dead flags: ``(bad (9 flags), status)``. Element by
    element through ``map`` and the operator module (no Python loop for one sample).

    ``zero_is_dead``: a shift of exactly 0.0 is a dead grating (an interrogator reports 0 when
    it finds no peak; with a noise model > 0 a live grating never reads an exact number),
    unless its whole segment reads 0.0: that is noise-free data of an unloaded segment (a
    simulation without noise), not three dead gratings."""
    if ops.in_band(shifts, saturation) and not (zero_is_dead and 0.0 in shifts):
        return list(dead), _DEAD if True in dead else 0  # one sample, every grating good
    finite = list(map(ops.isfinite, shifts))
    saturated = list(map(and_, finite, map(ge, map(abs, shifts), repeat(saturation))))
    bad = list(map(or_, map(or_, map(xor, finite, repeat(True)), saturated), dead))
    status = _NONFINITE * (reduce(and_, finite) ^ True) | _SATURATED * reduce(or_, saturated) \
        | (_DEAD if any(dead) else 0)
    if zero_is_dead:
        zero = list(map(eq, shifts, repeat(0.0)))
        for a, b, c in SEGMENT_GRATINGS:
            live = (zero[a] & zero[b] & zero[c]) ^ True
            zero[a], zero[b], zero[c] = zero[a] & live, zero[b] & live, zero[c] & live
        bad = list(map(or_, bad, zero))
        status = status | _DEAD * reduce(or_, zero)
    return bad, status


def detect_dead_gratings(samples, noise_std: float, fraction: float = 0.1) -> np.ndarray:
    """(9,) gratings that look dead in a window of raw interrogator samples (M, 9), M >= 2: a
    live grating always shows the interrogator's noise, so a std below ``fraction`` of
    ``noise_std`` (or a non-finite reading throughout) means no signal."""
    a = np.asarray(samples, dtype=float)
    if a.ndim != 2 or a.shape[1] != GRATINGS or len(a) < 2:
        raise ValueError(f"samples: expected an (M, 9) window with M >= 2 (got shape {a.shape})")
    if not noise_std > 0.0:
        raise ValueError(f"noise_std: must be > 0 to tell a dead grating (got {noise_std!r})")
    finite = np.isfinite(a)
    with np.errstate(invalid="ignore"):
        std = np.array([np.std(a[finite[:, k], k]) if finite[:, k].sum() >= 2 else 0.0
                        for k in range(GRATINGS)])
    return std < fraction * noise_std
