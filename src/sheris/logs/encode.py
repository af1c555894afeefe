"""CDR bytes of the logged messages, as ROS 2 serialises them (XCDR1, little endian, with the
4-byte encapsulation header): fixed-shape messages packed by :mod:`sheris.ros2.fastcdr` (the
same packers the robot node publishes with), plus a ``tf2_msgs/TFMessage`` of fixed frames and
a ``std_msgs/String``.
"""

from __future__ import annotations

import struct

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
