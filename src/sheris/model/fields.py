"""Typed reads from a parsed TOML table, each failure naming the field and the value.

Every section loader in sheris (robot, eye, force sensor, ...) reads its table through a
``Table``, so a bad parameter file always fails the same way: ``ParameterError`` with the dotted
path of the field (``joints[3].lower``) and the offending value.
"""

from __future__ import annotations

import difflib
import math
from collections.abc import Iterable
from typing import Any


class ParameterError(ValueError):
    """A parameter file field is missing, of the wrong type, or out of range."""

    def __init__(self, field: str, message: str, value: Any = None, *, has_value: bool = True):
        self.field = field
        self.value = value
        text = f"{field}: {message}"
        if has_value:
            text += f" (got {value!r})"
        super().__init__(text)


_MISSING = object()
#: How alike (``difflib`` ratio) an unknown key and a known one must be to be named as a
#: misspelling of it: 0.8 takes ``shaft_lenght`` for ``shaft_length``, not ``lower`` for ``upper``.
SIMILARITY = 0.8


class Table:
    """A TOML table with its dotted path; reads are typed, checked and recorded.

    Call :meth:`finish` once all fields are read: any key that was never read is an unknown
    key, which is an error (a typo in a parameter file must not be silently ignored). A
    misspelling is named as such: a missing field with a close unknown key beside it
    (``shaft_lenght``), and an unknown key close to a field that was asked for, both suggest the
    match (``difflib``).
    """

    def __init__(self, data: Any, path: str):
        if not isinstance(data, dict):
            raise ParameterError(path, "expected a table", data)
        self._data = data
        self.path = path
        self._read: set[str] = set()   # keys asked for: the table's known keys

    def _field(self, key: str) -> str:
        return f"{self.path}.{key}" if self.path else key

    def _get(self, key: str, default: Any) -> Any:
        self._read.add(key)
        if key in self._data:
            return self._data[key]
        if default is _MISSING:
            unread = [k for k in self._data if k not in self._read and isinstance(k, str)]
            close = difflib.get_close_matches(key, unread, n=1, cutoff=SIMILARITY)
            if close:
                raise ParameterError(
                    self._field(key), f"missing; the table has {close[0]!r} "
                    f"(= {self._data[close[0]]!r}): a misspelling of {key!r}?", has_value=False)
            raise ParameterError(self._field(key), "missing", has_value=False)
        return default

    def has(self, key: str) -> bool:
        self._read.add(key)  # an optional key: known, whether given or not
        return key in self._data

    def number(self, key: str, default: Any = _MISSING, *, positive: bool = False,
               nonnegative: bool = False) -> float:
        value = self._get(key, default)
        return check_number(self._field(key), value, positive=positive, nonnegative=nonnegative)

    def integer(self, key: str, default: Any = _MISSING, *, minimum: int | None = None) -> int:
        value = self._get(key, default)
        field = self._field(key)
        if isinstance(value, bool) or not isinstance(value, int):
            raise ParameterError(field, "expected an integer", value)
        if minimum is not None and value < minimum:
            raise ParameterError(field, f"must be >= {minimum}", value)
        return value

    def string(self, key: str, default: Any = _MISSING, *,
               choices: Iterable[str] | None = None) -> str:
        value = self._get(key, default)
        field = self._field(key)
        if not isinstance(value, str) or not value:
            raise ParameterError(field, "expected a non-empty string", value)
        if choices is not None and value not in choices:
            raise ParameterError(field, f"must be one of {sorted(choices)}", value)
        return value

    def vector(self, key: str, length: int, default: Any = _MISSING, *,
               positive: bool = False) -> tuple[float, ...]:
        value = self._get(key, default)
        return check_vector(self._field(key), value, length, positive=positive)

    def table(self, key: str, default: Any = _MISSING) -> Table:
        value = self._get(key, default)
        return Table(value, self._field(key))

    def array_of_tables(self, key: str) -> list[Table]:
        value = self._get(key, _MISSING)
        field = self._field(key)
        if not isinstance(value, list) or not value:
            raise ParameterError(field, "expected a non-empty array of tables", value)
        return [Table(item, f"{field}[{i}]") for i, item in enumerate(value)]

    def raw(self, key: str, default: Any = _MISSING) -> Any:
        return self._get(key, default)

    def finish(self) -> None:
        unknown = sorted(set(self._data) - self._read)
        if unknown:
            key = unknown[0]
            close = difflib.get_close_matches(key, sorted(self._read), n=1, cutoff=SIMILARITY)
            hint = f"; did you mean {close[0]!r}?" if close else ""
            raise ParameterError(self._field(key), f"unknown key (got {self._data[key]!r})"
                                 + hint, has_value=False)


def check_number(field: str, value: Any, *, positive: bool = False,
                 nonnegative: bool = False) -> float:
    """A finite real number (int or float, not bool), optionally > 0 or >= 0."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ParameterError(field, "expected a number", value)
    value = float(value)
    if not math.isfinite(value):
        raise ParameterError(field, "must be finite", value)
    if positive and value <= 0.0:
        raise ParameterError(field, "must be > 0", value)
    if nonnegative and value < 0.0:
        raise ParameterError(field, "must be >= 0", value)
    return value


def check_vector(field: str, value: Any, length: int, *,
                 positive: bool = False) -> tuple[float, ...]:
    if not isinstance(value, (list, tuple)) or len(value) != length:
        raise ParameterError(field, f"expected an array of {length} numbers", value)
    return tuple(check_number(f"{field}[{i}]", v, positive=positive) for i, v in enumerate(value))
