"""Tremor filtering: the 1€ filter (Casiez, Roussel, Vogel, CHI 2012) on vectors.

A first-order low-pass whose cut-off rises with speed: slow, precise motion is smoothed hard
(physiological tremor, 8-12 Hz, is cut), fast motion passes with little lag. For a vector the
speed is the norm of the filtered derivative, and every component shares the cut-off.

    tau(fc) = 1 / (2 pi fc),  alpha(fc, dt) = dt / (dt + tau(fc))
    dx_f = lowpass(dx/dt, alpha(d_cutoff)),  fc = min_cutoff + beta |dx_f|,  x_f = lowpass(x, alpha(fc))
"""

from __future__ import annotations

import math

import numpy as np

from ..geometry.arrays import norm


def _alpha(cutoff: float, dt: float) -> float:
    tau = 1.0 / (2.0 * math.pi * cutoff)
    return dt / (dt + tau)


class OneEuroFilter:
    """A 1€ filter on vectors of a fixed size (mutable state). ``min_cutoff`` and
    ``d_cutoff`` in Hz, ``beta`` in s/unit (cut-off added per unit/s of speed)."""

    def __init__(self, min_cutoff: float = 1.5, beta: float = 10.0, d_cutoff: float = 1.0):
        for name, value in (("min_cutoff", min_cutoff), ("d_cutoff", d_cutoff)):
            if not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0:
                raise ValueError(f"{name}: expected a frequency > 0 Hz (got {value!r})")
        if not isinstance(beta, (int, float)) or not math.isfinite(beta) or beta < 0:
            raise ValueError(f"beta: expected a number >= 0 (got {beta!r})")
        self.min_cutoff, self.beta, self.d_cutoff = float(min_cutoff), float(beta), float(d_cutoff)
        self.reset()

    def reset(self, value=None) -> None:
        """Forget the history (the next sample passes through unchanged), or start at value."""
        self._x = None if value is None else np.array(value, dtype=float)
        self._dx = None if value is None else np.zeros_like(self._x)
        self._t = None

    @property
    def value(self) -> np.ndarray | None:
        return None if self._x is None else self._x.copy()

    def __call__(self, t: float, x) -> np.ndarray:
        """Filter the sample x taken at time t (s); returns the filtered value."""
        x = np.asarray(x, dtype=float)
        if self._x is None or self._t is None:
            if self._x is None:
                self._x, self._dx = x.copy(), np.zeros_like(x)
            self._t = t
            return self._x.copy()
        dt = t - self._t
        if dt <= 0.0:  # a repeated timestamp: nothing to integrate
            return self._x.copy()
        self._t = t
        if x.ndim != 1 or x.shape != self._x.shape:  # (numpy broadcasts, or says why not)
            return self._step_arrays(x, dt)
        # element by element on Python floats (the same operations, the same bits as on the
        # arrays; numpy's ~1 us per operation on 3 or 4 numbers is most of the filter's cost)
        x_list, prev, a_d = x.tolist(), self._x.tolist(), _alpha(self.d_cutoff, dt)
        self._dx = np.array([d + a_d * ((v - s) / dt - d)
                             for v, s, d in zip(x_list, prev, self._dx.tolist())])
        a = _alpha(self.min_cutoff + self.beta * norm(self._dx), dt)
        self._x = np.array([s + a * (v - s) for v, s in zip(x_list, prev)])
        return self._x.copy()

    def _step_arrays(self, x: np.ndarray, dt: float) -> np.ndarray:
        dx = (x - self._x) / dt
        self._dx += _alpha(self.d_cutoff, dt) * (dx - self._dx)
        cutoff = self.min_cutoff + self.beta * norm(self._dx)
        self._x += _alpha(cutoff, dt) * (x - self._x)
        return self._x.copy()
