"""Fast CDR (XCDR1, little endian) encoders for the messages published at high rates.

cyclonedds-python serializes a sample field by field in Python (~50 µs for a 7-joint
JointState). The high-rate topics have a fixed shape (the same joint names, frame and sizes
every time), so their whole byte layout is known in advance: one ``struct`` format with the
constant parts baked in packs a message in a few µs. The bytes are exactly those of
``sample.serialize()`` (tested against it), written with Cyclone's own write call.
"""

from __future__ import annotations

import struct

from cyclonedds._clayer import ddspy_write
from cyclonedds.core import DDSException

_HEADER = b"\x00\x01\x00\x00"  # CDR, little endian, no options


class _Layout:
    """Builds a struct format from constant bytes and variable fields, tracking alignment
    (relative to the start of the payload, after the 4-byte encapsulation header)."""

    def __init__(self):
        self.fmt, self.template, self.slots, self.offset = ["<4s"], [_HEADER], [], 0

    def align(self, n: int) -> None:
        pad = (-self.offset) % n
        if pad:
            self.const(b"\x00" * pad)

    def const(self, data: bytes) -> None:
        self.fmt.append(f"{len(data)}s")
        self.template.append(data)
        self.offset += len(data)

    def var(self, code: str, size: int, count: int = 1) -> None:
        self.align(size)
        for _ in range(count):
            self.fmt.append(code)
            self.slots.append(len(self.template))
            self.template.append(0)
            self.offset += size

    def uint32(self, value: int) -> None:
        self.align(4)
        self.const(struct.pack("<I", value))

    def string(self, text: str) -> None:
        data = text.encode("utf-8") + b"\x00"
        self.uint32(len(data))
        self.const(data)

    def header(self, frame_id: str) -> None:
        self.var("i", 4)  # stamp.sec
        self.var("I", 4)  # stamp.nanosec
        self.string(frame_id)

    def doubles(self, n: int) -> None:
        self.uint32(n)
        if n:
            self.var("d", 8, n)

    def packer(self) -> Packer:
        return Packer("".join(self.fmt), self.template, self.slots, self.offset)


class Packer:
    """``pack(sec, nanosec, *values) -> bytes`` for one fixed message shape."""

    def __init__(self, fmt, template, slots, size):
        self._struct = struct.Struct(fmt)
        self._template = template
        self._slots = slots
        pad = (-(size + 4)) % 4  # Cyclone's writer pads the serialized data to 4 bytes
        self._pad = b"\x00" * pad

    @property
    def nvalues(self) -> int:
        return len(self._slots)

    def pack(self, values) -> bytes:
        args = self._template.copy()
        for i, v in zip(self._slots, values):
            args[i] = v
        return self._struct.pack(*args) + self._pad


def joint_state(names, frame_id: str = "", positions: bool = True, velocities: bool = True,
                efforts: bool = False) -> Packer:
    """JointState with these names; values: sec, nanosec, then each array present in order."""
    lay = _Layout()
    lay.header(frame_id)
    lay.uint32(len(names))
    for name in names:
        lay.string(name)
    for present in (positions, velocities, efforts):
        lay.doubles(len(names) if present else 0)
    return lay.packer()


def stamped_doubles(frame_id: str, n: int) -> Packer:
    """A Header then ``n`` float64 (PoseStamped: 7, TwistStamped and WrenchStamped: 6)."""
    lay = _Layout()
    lay.header(frame_id)
    lay.var("d", 8, n)
    return lay.packer()


def float64_array(labels_sizes_strides, n: int, data_offset: int = 0) -> Packer:
    """Float64MultiArray with a constant layout and ``n`` values (no header: values only)."""
    lay = _Layout()
    lay.uint32(len(labels_sizes_strides))
    for label, size, stride in labels_sizes_strides:
        lay.string(label)
        lay.uint32(size)
        lay.uint32(stride)
    lay.uint32(data_offset)
    lay.doubles(n)
    return lay.packer()


def write(writer, data: bytes) -> None:
    """Write serialized bytes on a cyclonedds DataWriter (what ``writer.write`` does after
    serializing)."""
    ret = ddspy_write(writer._ref, data)
    if ret < 0:
        raise DDSException(ret, f"Occurred while writing sample in {writer!r}")
