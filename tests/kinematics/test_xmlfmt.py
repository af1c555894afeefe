"""Number formatting of the generated XML: exact round trips, integers without a point, any
array-like raveled."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from sheris.description.xmlfmt import num, vec


@given(st.floats(allow_nan=False, allow_infinity=False))
def test_num_reads_back_exactly(x):
    assert float(num(x)) == x


def test_num_forms():
    assert num(0.0) == "0" and num(-3.0) == "-3" and num(np.float64(2.0)) == "2"
    assert num(0.1) == "0.1" and num(1e15) == "1000000000000000.0" and num(-2.5e-7) == "-2.5e-07"
    assert num(np.int64(7)) == "7" and num(math.pi) == repr(math.pi)


def test_vec_ravels_any_array_like():
    assert vec((0.0, 1.0, 0.5)) == "0 1 0.5"
    assert vec([[1, 2], [3, 4.25]]) == "1 2 3 4.25"
    assert vec(np.eye(2)) == "1 0 0 1"
    assert vec(np.float64(0.125)) == "0.125"
    assert vec([]) == ""
