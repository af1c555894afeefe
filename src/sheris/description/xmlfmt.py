"""Number formatting for generated XML (URDF, MJCF): exact doubles in the shortest text."""

from __future__ import annotations

import numpy as np


def num(x: float) -> str:
    """Shortest text that reads back to the same double (Pinocchio and MuJoCo must see the exact
    value); integral values below 1e15 without a decimal point ("0", not "0.0")."""
    x = float(x)
    if x.is_integer() and abs(x) < 1e15:
        return str(int(x))
    return repr(x)


def vec(v) -> str:
    """Space-separated :func:`num` of every element of the array-like ``v`` (raveled)."""
    return " ".join(num(x) for x in np.asarray(v, dtype=float).ravel())
