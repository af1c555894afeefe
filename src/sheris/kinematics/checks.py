"""Input checks shared by the kinematics API: shapes and finiteness, with the field named.

They sit on every single call, so the finiteness test is the cheapest exact one: a sum of
floats is finite only if every term is (inf and NaN propagate), and the rare finite input
whose sum overflows falls through to the element-wise test.
"""

from __future__ import annotations

import math

import numpy as np

from ..geometry.arrays import floats  # noqa: F401 (part of this module's API)


def _finite(value) -> bool:
    """math.isfinite, False for an int beyond a float's range (where it raises)."""
    try:
        return math.isfinite(value)
    except OverflowError:
        return False


def number(name: str, value, *, positive: bool) -> float:
    """A finite real number (Python or numpy, not bool), > 0 if ``positive`` else >= 0;
    ValueError naming ``name`` and the value otherwise."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)) \
            or not _finite(value) or not (value > 0 if positive else value >= 0):
        raise ValueError(f"{name}: must be a finite number {'>' if positive else '>='} 0 "
                         f"(got {value!r})")
    return float(value)


def array(name: str, value, expected: str) -> np.ndarray:
    """:func:`floats` of any shape (the caller checks it); ValueError naming ``name``, what was
    ``expected`` and the value when it is not numbers."""
    a = floats(value)
    if a is None:
        raise ValueError(f"{name}: expected {expected} (got {value!r})")
    return a


def vector(name: str, value, length: int) -> np.ndarray:
    """A finite float vector of ``length``; ValueError naming ``name`` and the value otherwise
    (text and bools included, though numpy would convert them)."""
    a = floats(value)
    if a is None:
        raise ValueError(f"{name}: expected {length} numbers (got {value!r})")
    if a.shape != (length,):
        raise ValueError(f"{name}: expected shape ({length},) (got shape {a.shape}: {value!r})")
    # math.isfinite on a Python sum costs ~0.2 µs; np.all(np.isfinite(a)) ~2 µs.
    if not math.isfinite(sum(a.tolist())) and not np.isfinite(a).all():
        raise ValueError(f"{name}: must be finite (got {a.tolist()!r})")
    return a


def batch(name: str, value, length: int) -> np.ndarray:
    """A finite C-contiguous (N, length) float array; ValueError naming the first bad row."""
    a = floats(value)
    if a is None:
        raise ValueError(f"{name}: expected an (N, {length}) array of numbers")
    a = np.ascontiguousarray(a)
    if a.ndim != 2 or a.shape[1] != length:
        raise ValueError(f"{name}: expected shape (N, {length}) (got shape {a.shape})")
    if not np.isfinite(a).all():  # the row-wise search only when there is a bad row to name
        i = int(np.argmax(~np.all(np.isfinite(a), axis=1)))
        raise ValueError(f"{name}[{i}]: must be finite (got {a[i].tolist()!r})")
    return a
