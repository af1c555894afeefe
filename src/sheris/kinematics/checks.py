"""Input checks shared by the kinematics API: shapes and finiteness, with the field named.

They sit on every single call, so the finiteness test is the cheapest exact one: a sum of
floats is finite only if every term is (inf and NaN propagate), and the rare finite input
whose sum overflows falls through to the element-wise test.
"""

from __future__ import annotations

import math

import numpy as np


def number(name: str, value, *, positive: bool) -> float:
    """A finite real number (Python or numpy, not bool), > 0 if ``positive`` else >= 0;
    ValueError naming ``name`` and the value otherwise."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)) \
            or not math.isfinite(value) or not (value > 0 if positive else value >= 0):
        raise ValueError(f"{name}: must be a finite number {'>' if positive else '>='} 0 "
                         f"(got {value!r})")
    return float(value)


def vector(name: str, value, length: int) -> np.ndarray:
    """A finite float vector of ``length``; ValueError naming ``name`` and the value otherwise."""
    try:
        a = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: expected {length} numbers (got {value!r})") from None
    if a.shape != (length,):
        raise ValueError(f"{name}: expected shape ({length},) (got shape {a.shape}: {value!r})")
    # math.isfinite on a Python sum costs ~0.2 µs; np.all(np.isfinite(a)) ~2 µs.
    if not math.isfinite(sum(a.tolist())) and not np.isfinite(a).all():
        raise ValueError(f"{name}: must be finite (got {a.tolist()!r})")
    return a


def batch(name: str, value, length: int) -> np.ndarray:
    """A finite C-contiguous (N, length) float array; ValueError naming the first bad row."""
    try:
        a = np.ascontiguousarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: expected an (N, {length}) array of numbers") from None
    if a.ndim != 2 or a.shape[1] != length:
        raise ValueError(f"{name}: expected shape (N, {length}) (got shape {a.shape})")
    if not np.isfinite(a).all():  # the row-wise search only when there is a bad row to name
        i = int(np.argmax(~np.all(np.isfinite(a), axis=1)))
        raise ValueError(f"{name}[{i}]: must be finite (got {a[i].tolist()!r})")
    return a
