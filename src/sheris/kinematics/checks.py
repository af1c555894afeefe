"""Input checks shared by the kinematics API: shapes and finiteness, with the field named."""

from __future__ import annotations

import numpy as np


def vector(name: str, value, length: int) -> np.ndarray:
    """A finite float vector of ``length``; ValueError naming ``name`` and the value otherwise."""
    try:
        a = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: expected {length} numbers (got {value!r})") from None
    if a.shape != (length,):
        raise ValueError(f"{name}: expected shape ({length},) (got shape {a.shape}: {value!r})")
    if not np.all(np.isfinite(a)):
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
    bad = ~np.all(np.isfinite(a), axis=1)
    if bad.any():
        i = int(np.argmax(bad))
        raise ValueError(f"{name}[{i}]: must be finite (got {a[i].tolist()!r})")
    return a
