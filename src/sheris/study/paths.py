"""Dotted field paths into a parsed TOML table: ``joints[0].origin.xyz[2]``.

A study names the value it varies by such a path (after a domain prefix, see
:mod:`sheris.study.spec`). :func:`parse` checks the spelling, :func:`get` and :func:`put` read
and write the value in nested dicts and lists; a path that does not exist is a ``KeyError``
naming the first part that is missing, so the study file's error can name it.
"""

from __future__ import annotations

import copy
import re

_PART = re.compile(r"^([A-Za-z_][A-Za-z0-9_]*)((?:\[\d+\])*)$")
_INDEX = re.compile(r"\[(\d+)\]")


def parse(path: str) -> tuple[str | int, ...]:
    """The keys (str) and indices (int) of ``path``; ``ValueError`` for a malformed one."""
    if not isinstance(path, str) or not path:
        raise ValueError("expected a dotted path such as 'joints[0].origin.xyz'")
    keys: list[str | int] = []
    for part in path.split("."):
        m = _PART.match(part)
        if m is None:
            raise ValueError(f"malformed part {part!r} (expected name or name[i])")
        keys.append(m.group(1))
        keys.extend(int(i) for i in _INDEX.findall(m.group(2)))
    return tuple(keys)


def text(keys) -> str:
    """The path of ``keys`` written back (``joints[0].origin``)."""
    out = ""
    for k in keys:
        out += f"[{k}]" if isinstance(k, int) else (f".{k}" if out else k)
    return out


def get(data, keys):
    """The value at ``keys`` in nested dicts and lists; ``KeyError(path so far)`` if absent."""
    node = data
    for i, k in enumerate(keys):
        if isinstance(k, int):
            ok = isinstance(node, list) and k < len(node)
        else:
            ok = isinstance(node, dict) and k in node
        if not ok:
            raise KeyError(text(keys[:i + 1]))
        node = node[k]
    return node


def put(data, keys, value):
    """A deep copy of ``data`` with the value at ``keys`` (which must exist) replaced."""
    out = copy.deepcopy(data)
    get(out, keys[:-1])[keys[-1]] = value
    return out
