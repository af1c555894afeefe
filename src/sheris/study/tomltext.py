"""TOML text of a parsed table: what a sample's varied robot parameter file is written as, so
that its run file embeds it (``RobotInfo.parameters``) and ``sheris report`` and ``sheris view``
rebuild the robot the run was simulated with.

Only what :mod:`tomllib` gives back for a parameter file: tables, arrays of tables, arrays,
strings, booleans, integers and finite floats (``repr``: exact round trip).
"""

from __future__ import annotations

import json
import math


def _string(s: str) -> str:
    # JSON escapes the C0 controls as TOML does; TOML also refuses a bare DEL
    return json.dumps(s, ensure_ascii=False).replace("\x7f", "\\u007f")


def _key(k: str) -> str:
    return k if k.isascii() and k.replace("_", "").replace("-", "").isalnum() else _string(k)


def _value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if not math.isfinite(v):
            raise ValueError(f"a parameter must be finite (got {v!r})")
        return repr(v)
    if isinstance(v, str):
        return _string(v)
    if isinstance(v, list):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{_key(k)} = {_value(x)}" for k, x in v.items()) + " }"
    raise ValueError(f"cannot write {type(v).__name__} {v!r} as TOML")


def _is_tables(v) -> bool:
    return isinstance(v, list) and bool(v) and all(isinstance(x, dict) for x in v)


def _emit(table: dict, path: str, out: list[str]) -> None:
    for k, v in table.items():
        if not isinstance(v, dict) and not _is_tables(v):
            out.append(f"{_key(k)} = {_value(v)}")
    for k, v in table.items():
        sub = f"{path}.{_key(k)}" if path else _key(k)
        if isinstance(v, dict):
            out.append(f"\n[{sub}]")
            _emit(v, sub, out)
        elif _is_tables(v):
            for item in v:
                out.append(f"\n[[{sub}]]")
                _emit(item, sub, out)


def dumps(table: dict) -> str:
    """TOML text that :func:`tomllib.loads` reads back as ``table``."""
    out: list[str] = []
    _emit(table, "", out)
    return "\n".join(out).lstrip("\n") + "\n"
