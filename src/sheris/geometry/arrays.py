"""Read-only arrays for the immutable models and results of sheris."""

from __future__ import annotations

import numpy as np


def frozen_array(a) -> np.ndarray:
    """A read-only float copy of ``a`` (the caller's array stays writable)."""
    a = np.array(a, dtype=float)
    a.setflags(write=False)
    return a
