"""CDR bytes of the logged messages, as ROS 2 serialises them (XCDR1, little endian, with the
4-byte encapsulation header): fixed-shape messages packed by :mod:`sheris.ros2.fastcdr` (the
same packers the robot node publishes with), plus a ``tf2_msgs/TFMessage`` of fixed frames and
a ``std_msgs/String``.
"""

from __future__ import annotations

import operator
import re
import struct

import numpy as np

from ..ros2 import fastcdr
from ..ros2.fastcdr import _Layout  # the layout builder behind fastcdr's public packers

joint_state = fastcdr.joint_state
stamped_doubles = fastcdr.stamped_doubles
float64_array = fastcdr.float64_array

_HEADER = b"\x00\x01\x00\x00"


class Transforms:
    """TFMessage of one TransformStamped per child of ``parent``, all with one stamp:
    ``pack((sec, nanosec, *per child: translation x, y, z (m), rotation x, y, z, w))``."""

    def __init__(self, parent: str, children):
        lay = _Layout()
        lay.uint32(len(children))
        for child in children:
            lay.header(parent)
            lay.string(child)
            lay.var("d", 8, 7)
        self._packer = lay.packer()
        self.children = tuple(children)

    def pack_rows(self, values) -> list[bytes]:
        """:meth:`pack` of each row of an (n, 2 + 7 * children) array, vectorised."""
        values = np.asarray(values, dtype=float)
        stamp = values[:, :2]
        per_child = values[:, 2:].reshape(len(values), len(self.children), 7)
        full = np.concatenate((np.repeat(stamp[:, None, :], len(self.children), axis=1),
                               per_child), axis=2).reshape(len(values), -1)
        return pack_rows(self._packer, full)

    def pack(self, values) -> bytes:
        stamp = tuple(values[:2])  # repeated in every transform's header
        full = []
        for i in range(len(self.children)):
            full += (*stamp, *values[2 + 7 * i: 9 + 7 * i])
        return self._packer.pack(full)


def string(text: str) -> bytes:
    """A ``std_msgs/String``."""
    data = text.encode("utf-8") + b"\x00"
    body = struct.pack("<I", len(data)) + data
    return _HEADER + body + b"\x00" * ((-len(body)) % 4)


def unpack(packer: fastcdr.Packer, messages) -> np.ndarray | None:
    """The values (n, nvalues) of the CDR ``messages`` that ``packer`` wrote (the stamp's sec
    and nanosec first for a stamped one), as float64; None if any message is not of the
    packer's layout (another size, or other constant bytes: names, frame, sizes)."""
    st, template, slots = packer._struct, packer._template, packer._slots
    size, full = st.size, st.size + len(packer._pad)
    if not messages:
        return np.zeros((0, len(slots)))
    if any(len(m) != full for m in messages):
        return None
    rows = list(st.iter_unpack(b"".join(m[:size] for m in messages)))
    taken = set(slots)
    const = [i for i in range(len(template)) if i not in taken]
    constants = operator.itemgetter(*const)
    expected = constants(template)
    if any(constants(r) != expected for r in rows):
        return None
    values = operator.itemgetter(*slots)
    return np.array([values(r) for r in rows], dtype=float)


def read_string(data: bytes) -> str:
    """The text of a CDR ``std_msgs/String``; ``ValueError`` if it is not one."""
    if len(data) < 9 or data[:4] != _HEADER:
        raise ValueError(f"not a little-endian CDR string message ({len(data)} bytes)")
    (length,) = struct.unpack_from("<I", data, 4)
    if length < 1 or 8 + length > len(data) or data[7 + length] != 0:
        raise ValueError(f"a string of {length} bytes does not fit its message")
    return data[8:7 + length].decode("utf-8")


_ITEM = re.compile(r"(\d*)([a-zA-Z?])")
_DTYPES = {"d": "<f8", "i": "<i4", "I": "<u4"}


def pack_rows(packer: fastcdr.Packer, values) -> list[bytes]:
    """``[packer.pack(row) for row in values]`` for an (n, nvalues) array, vectorised: the
    constant bytes laid down once, each value column written into its place (the same bytes
    as ``pack``, tested against it; some ten times faster for a run's thousands of rows)."""
    values = np.asarray(values)
    st, slots = packer._struct, packer._slots
    n = len(values)
    if values.shape != (n, len(slots)):
        raise ValueError(f"values: expected shape (n, {len(slots)}) (got {values.shape})")
    offsets, codes, at = [], [], 0
    for count, code in _ITEM.findall(st.format.lstrip("<")):
        offsets.append(at)
        codes.append(code)
        at += int(count or 1) if code == "s" else struct.calcsize("<" + code)
    base = np.frombuffer(packer.pack([0] * len(slots)), dtype=np.uint8)
    size = len(base)
    buf = np.tile(base, (n, 1))
    for column, index in enumerate(slots):
        code, start = codes[index], offsets[index]
        dtype = np.dtype(_DTYPES[code])
        field = buf[:, start:start + dtype.itemsize].view(dtype)[:, 0]
        field[:] = values[:, column]
    data = buf.tobytes()
    return [data[i:i + size] for i in range(0, n * size, size)]
