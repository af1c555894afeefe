"""Read-only arrays for the immutable models and results of sheris, numpy's norm and
finiteness test of a small float array without numpy's per-call cost (a 1 kHz loop takes a
dozen of each per cycle on 3- to 7-vectors), and the conversion of input to floats that refuses
what numpy would wrongly read as numbers (text, bools)."""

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


#: What numpy would read as a number but is not one here: text and truth values.
_NOT_NUMBERS = (str, bytes, bool, np.bool_)
_PLAIN = frozenset((float, int))  # (bool is not int's type: type(True) is bool)


def _has_non_number(items) -> bool:
    """True when a (nested) list or tuple, or an object array's items, hold text or bools."""
    for v in items:
        if v.__class__ in (list, tuple):
            if _has_non_number(v):
                return True
        elif isinstance(v, _NOT_NUMBERS):
            return True
    return False


def floats(value) -> np.ndarray | None:
    """``value`` as a float array, or None when it is not numbers. numpy turns text and bools
    into numbers (``"1"`` into 1.0, True into 1.0, and a list of floats with one True into a
    float array): they are refused here, as are ragged nestings, objects that are not numbers
    and ints beyond a float's range; arrays of ints and of number objects convert."""
    try:
        if value.__class__ is np.ndarray:
            a = value
        elif value.__class__ in (list, tuple) and _PLAIN.issuperset(map(type, value)):
            return np.asarray(value, dtype=float)  # Python floats and ints only: the common case
        else:
            if value.__class__ in (list, tuple) and _has_non_number(value):
                return None
            a = np.asarray(value)
        kind = a.dtype.kind
        if kind not in "iufO":  # ints, unsigned ints, floats, objects (checked next)
            return None
        if kind == "O" and _has_non_number(a.ravel().tolist()):
            return None
        return np.asarray(a, dtype=float)
    except (TypeError, ValueError, OverflowError):
        return None
