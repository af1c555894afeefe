"""The two kinds of numbers the force model's math runs on, so that it is written only once.

The sensor model, its geometry and the estimator's closed form are written on components: a
vector is a sequence of 3 numbers, a rotation a nested 3x3 sequence, and each number is either
a Python float (one sample) or a numpy array over the samples (component-major: shape (N,),
or anything that broadcasts). Plain arithmetic (``+ - * /``, comparisons, ``& |``, ``abs``)
is the same for both; the few functions that differ are here. A Python float operation costs
~20-40 ns, a numpy call on a one-element array ~1 µs: that is what makes one sample cheap.
Two idioms keep calls out of the math: a condition (a bool or a bool array) is negated as
``c ^ True`` (``~`` is wrong on a Python bool: ``~True == -2``), and a status bit is set as
``FLAG * condition``.

Both give the same IEEE results (no BLAS, no FMA: sums in index order; ``sqrt`` is correctly
rounded in both, ``hypot`` is numpy's in both), so one sample on floats equals the same sample
in a batch, bit for bit. A float division by zero, an overflow in ``**`` or the square root of
a negative raises where numpy would return inf or NaN; the estimator catches
:data:`FLOAT_ERRORS` and reruns the sample on (1,) arrays, for numpy's semantics (the sensor
model only adds and multiplies, and divides by a positive constant).
"""

from __future__ import annotations

import math
from operator import sub
from typing import Callable, NamedTuple

import numpy as np

#: What the float path raises where numpy returns inf or NaN: a division by zero, an
#: overflow, ``math.sqrt`` of a negative (round-off) number.
FLOAT_ERRORS = (ArithmeticError, ValueError)


class Ops(NamedTuple):
    """The functions that differ between floats and arrays (elementwise)."""

    sqrt: Callable
    hypot: Callable
    where: Callable      #: where(condition, a, b): a where the condition holds, else b
    maximum: Callable
    isfinite: Callable
    differences: Callable  #: differences(x, c, bad): [x_k - c_k, or 0 where bad_k]
    #: in_band(x, limit): True if every x_k is finite with |x_k| < limit, known at once (one
    #: sample; arrays answer False and take the element-wise path)
    in_band: Callable


def _where(condition, a, b):
    return a if condition else b


def _hypot(a: float, b: float) -> float:
    return float(np.hypot(a, b))  # libm's, as for arrays (math.hypot rounds differently)


def _float_differences(x, c, bad):
    d = list(map(sub, x, c))
    return [0.0 if b else v for v, b in zip(d, bad)] if True in bad else d


def _array_differences(x, c, bad):
    return [np.where(b, 0.0, v - o) for v, o, b in zip(x, c, bad)]


def _float_in_band(x, limit) -> bool:
    # a NaN or inf makes the sum so (max would skip a NaN); a finite sum that overflows is
    # out of band anyway
    return math.isfinite(sum(x)) and max(map(abs, x)) < limit


FLOATS = Ops(math.sqrt, _hypot, _where, max, math.isfinite, _float_differences,
             _float_in_band)
ARRAYS = Ops(np.sqrt, np.hypot, np.where, np.maximum, np.isfinite, _array_differences,
             lambda x, limit: False)


# Small vectors and 3x3 matrices (rows of components), products summed in index order.

def cross3(a, b):
    """a × b, as ``numpy.cross`` computes it (the same products and differences)."""
    a0, a1, a2 = a
    b0, b1, b2 = b
    return (a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0)


def matvec3(A, v):
    """A v."""
    (a00, a01, a02), (a10, a11, a12), (a20, a21, a22) = A
    v0, v1, v2 = v
    return (a00 * v0 + a01 * v1 + a02 * v2, a10 * v0 + a11 * v1 + a12 * v2,
            a20 * v0 + a21 * v1 + a22 * v2)


def matTvec3(A, v):
    """Aᵀ v."""
    (a00, a01, a02), (a10, a11, a12), (a20, a21, a22) = A
    v0, v1, v2 = v
    return (a00 * v0 + a10 * v1 + a20 * v2, a01 * v0 + a11 * v1 + a21 * v2,
            a02 * v0 + a12 * v1 + a22 * v2)


def matmul3(A, B):
    """A B."""
    (a00, a01, a02), (a10, a11, a12), (a20, a21, a22) = A
    (b00, b01, b02), (b10, b11, b12), (b20, b21, b22) = B
    return ((a00 * b00 + a01 * b10 + a02 * b20, a00 * b01 + a01 * b11 + a02 * b21,
             a00 * b02 + a01 * b12 + a02 * b22),
            (a10 * b00 + a11 * b10 + a12 * b20, a10 * b01 + a11 * b11 + a12 * b21,
             a10 * b02 + a11 * b12 + a12 * b22),
            (a20 * b00 + a21 * b10 + a22 * b20, a20 * b01 + a21 * b11 + a22 * b21,
             a20 * b02 + a21 * b12 + a22 * b22))


def matTmul3(A, B):
    """Aᵀ B."""
    (a00, a01, a02), (a10, a11, a12), (a20, a21, a22) = A
    (b00, b01, b02), (b10, b11, b12), (b20, b21, b22) = B
    return ((a00 * b00 + a10 * b10 + a20 * b20, a00 * b01 + a10 * b11 + a20 * b21,
             a00 * b02 + a10 * b12 + a20 * b22),
            (a01 * b00 + a11 * b10 + a21 * b20, a01 * b01 + a11 * b11 + a21 * b21,
             a01 * b02 + a11 * b12 + a21 * b22),
            (a02 * b00 + a12 * b10 + a22 * b20, a02 * b01 + a12 * b11 + a22 * b21,
             a02 * b02 + a12 * b12 + a22 * b22))


def matmul3_bt(A, B):
    """A Bᵀ."""
    (a00, a01, a02), (a10, a11, a12), (a20, a21, a22) = A
    (b00, b01, b02), (b10, b11, b12), (b20, b21, b22) = B
    return ((a00 * b00 + a01 * b01 + a02 * b02, a00 * b10 + a01 * b11 + a02 * b12,
             a00 * b20 + a01 * b21 + a02 * b22),
            (a10 * b00 + a11 * b01 + a12 * b02, a10 * b10 + a11 * b11 + a12 * b12,
             a10 * b20 + a11 * b21 + a12 * b22),
            (a20 * b00 + a21 * b01 + a22 * b02, a20 * b10 + a21 * b11 + a22 * b12,
             a20 * b20 + a21 * b21 + a22 * b22))


def columns(a: np.ndarray) -> np.ndarray:
    """An (N, ...) array component-major, (..., N), contiguous: ``columns(x)[i]`` is the
    (N,) array of component i."""
    return np.ascontiguousarray(np.moveaxis(a, 0, -1))
