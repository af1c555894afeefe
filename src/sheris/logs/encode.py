"""CDR bytes of the logged messages, as ROS 2 serialises them (XCDR1, little endian, with the
4-byte encapsulation header): fixed-shape messages packed by :mod:`sheris.ros2.fastcdr` (the
same packers the robot node publishes with), plus a ``tf2_msgs/TFMessage`` of fixed frames and
a ``std_msgs/String``.
"""

from __future__ import annotations

import operator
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
