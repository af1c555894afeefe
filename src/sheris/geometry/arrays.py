"""Read-only arrays for the immutable models and results of sheris, and numpy's norm and
finiteness test of a small float array without numpy's per-call cost (a 1 kHz loop takes a
dozen of each per cycle on 3- to 7-vectors)."""

from __future__ import annotations

import math

import numpy as np


def frozen_array(a) -> np.ndarray:
    """A read-only float copy of ``a`` (the caller's array stays writable)."""
    a = np.array(a, dtype=float)
    a.setflags(write=False)
    return a


def norm(v: np.ndarray) -> float:
    """``np.linalg.norm`` of a float array, bit for bit (its own steps: the dot product of the
    flattened array, then the square root) without its ~5 us of Python around them."""
    x = v.ravel(order="K")
    return math.sqrt(x.dot(x))


def all_finite(a: np.ndarray) -> bool:
    """``np.all(np.isfinite(a))`` of a float array: a sum of floats is finite only if every
    term is (NaN and inf propagate; ~0.3 us against numpy's ~3 us); a finite array whose sum
    overflows falls through to numpy."""
    return math.isfinite(sum(a.ravel().tolist())) or bool(np.isfinite(a).all())
