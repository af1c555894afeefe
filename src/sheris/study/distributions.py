"""The distributions a study draws its varied values from, and how a draw changes the value.

- ``normal``: ``mean`` (default 0 when added, 1 when scaling) and ``std`` >= 0;
- ``uniform``: ``low`` < ``high``;
- ``choice``: ``values`` (a non-empty array of anything the field takes) with optional
  ``weights`` (>= 0, not all 0), one picked.

``apply`` says what a number drawn does to the field's nominal value: ``"add"`` (the default
for ``normal``: an offset), ``"scale"`` (a factor) or ``"set"`` (the value itself; the default
for ``uniform`` and the only one for ``choice``). A field holding an array gets one draw per
element (``each = true``, the default) or one draw for the whole array (``each = false``: a
common gain error of a calibration matrix, say). An integer field's result is rounded.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..model.fields import ParameterError, Table

KINDS = ("normal", "uniform", "choice")
APPLY = ("add", "scale", "set")


@dataclass(frozen=True)
class Distribution:
    """One ``[[vary]]`` entry's distribution (see the module doc)."""

    kind: str
    apply: str
    each: bool = True
    mean: float = 0.0
    std: float = 0.0
    low: float = 0.0
    high: float = 0.0
    values: tuple = ()
    weights: tuple[float, ...] | None = None

    def draw(self, rng: np.random.Generator, nominal: Any) -> Any:
        """The field's value for one sample: ``nominal`` changed by a draw from ``rng``."""
        if self.kind == "choice":
            p = None if self.weights is None else np.asarray(self.weights) / sum(self.weights)
            return self.values[int(rng.choice(len(self.values), p=p))]
        base = np.asarray(nominal, dtype=float)
        shape = base.shape if self.each else ()
        if self.kind == "normal":
            d = rng.normal(self.mean, self.std, shape)
        else:
            d = rng.uniform(self.low, self.high, shape)
        value = {"add": base + d, "scale": base * d,
                 "set": np.broadcast_to(d, base.shape)}[self.apply]
        return _like(nominal, value)


def _like(nominal: Any, value: np.ndarray) -> Any:
    """``value`` in the nominal's shape and types (int elements rounded), as plain Python."""
    if isinstance(nominal, list):
        return [_like(n, v) for n, v in zip(nominal, value)]
    v = float(value)
    return int(round(v)) if isinstance(nominal, int) else v


def _number(t: Table, key: str, default=None, **checks) -> float:
    return t.number(key, **checks) if default is None else t.number(key, default, **checks)


def from_table(t: Table) -> Distribution:
    """The distribution of a ``[[vary]]`` table (its ``field`` read by the caller);
    ``ParameterError`` naming the key and the value."""
    kind = t.string("distribution", choices=KINDS)
    if kind == "choice":
        values = t.raw("values")
        if not isinstance(values, list) or not values:
            raise ParameterError(f"{t.path}.values", "expected a non-empty array", values)
        weights = t.raw("weights", None)
        if weights is not None:
            if not isinstance(weights, list) or len(weights) != len(values):
                raise ParameterError(f"{t.path}.weights", f"expected {len(values)} numbers "
                                     "(one per value)", weights)
            weights = t.vector("weights", len(values))
            if min(weights) < 0.0 or sum(weights) <= 0.0:
                raise ParameterError(f"{t.path}.weights", "expected numbers >= 0, not all 0",
                                     list(weights))
        apply = t.string("apply", "set", choices=("set",))
        return Distribution(kind, apply, values=tuple(values),
                            weights=None if weights is None else tuple(weights))
    apply = t.string("apply", "add" if kind == "normal" else "set", choices=APPLY)
    each = t.raw("each", True)
    if not isinstance(each, bool):
        raise ParameterError(f"{t.path}.each", "expected true or false", each)
    if kind == "normal":
        mean = _number(t, "mean", 1.0 if apply == "scale" else (None if apply == "set" else 0.0))
        std = t.number("std", nonnegative=True)
        return Distribution(kind, apply, each, mean=mean, std=std)
    low, high = t.number("low"), t.number("high")
    if not low < high:
        raise ParameterError(f"{t.path}.low", f"must be < high ({high!r})", low)
    if not math.isfinite(high - low):
        raise ParameterError(f"{t.path}.high", "the range high - low must be finite", high)
    return Distribution(kind, apply, each, low=low, high=high)
