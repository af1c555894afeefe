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

from . import messages as m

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


# ---- decoding: the messages received at high rates -------------------------------------------
# cyclonedds-python deserializes field by field too (~50 µs for a JointState on a quiet core,
# 200 µs under load): in a receive thread that holds the GIL meanwhile, and a 1 kHz stream
# then costs a fifth of a core. These read the same XCDR1 bytes with ``struct`` and build the
# same message objects; anything they do not take (big endian, truncated, not UTF-8) is left
# to cyclonedds (``decode`` falls back), so a bad message fails as it did.
_LE = (b"\x00\x01", b"\x00\x03")  # CDR_LE, PL_CDR_LE: XCDR1 little endian
_U32 = struct.Struct("<I")
_STAMP = struct.Struct("<iI")
_D3, _D4, _D6, _D7 = (struct.Struct(f"<{n}d") for n in (3, 4, 6, 7))


class _Bad(Exception):
    pass


def _string(b, o):
    """A CDR string at absolute offset o (the payload starts at 4): (text, next offset)."""
    o += (-o) % 4  # (o - 4) % 4 == o % 4
    (n,) = _U32.unpack_from(b, o)
    o += 4
    if n == 0 or o + n > len(b) or b[o + n - 1] != 0:
        raise _Bad
    return b[o:o + n - 1].decode("utf-8"), o + n


def _header(b):
    sec, nanosec = _STAMP.unpack_from(b, 4)
    frame, o = _string(b, 12)
    return m.Header(m.Time(sec, nanosec), frame), o


def _doubles(b, o):
    o += (-o) % 4
    (n,) = _U32.unpack_from(b, o)
    o += 4
    if not n:
        return [], o
    o += (4 - o) % 8  # aligned from the payload's start
    if o + 8 * n > len(b):
        raise _Bad
    return list(struct.unpack_from(f"<{n}d", b, o)), o + 8 * n


def _joint_state(b):
    header, o = _header(b)
    o += (-o) % 4
    (n,) = _U32.unpack_from(b, o)
    o += 4
    if n > len(b):
        raise _Bad
    names = []
    for _ in range(n):
        name, o = _string(b, o)
        names.append(name)
    position, o = _doubles(b, o)
    velocity, o = _doubles(b, o)
    effort, o = _doubles(b, o)
    return m.JointState(header, names, position, velocity, effort)


def _after_header8(b):
    header, o = _header(b)
    return header, o + (4 - o) % 8  # aligned from the payload's start


def _pose_stamped(b):
    header, o = _after_header8(b)
    x, y, z, qx, qy, qz, qw = _D7.unpack_from(b, o)
    return m.PoseStamped(header, m.Pose(m.Point(x, y, z), m.Quaternion(qx, qy, qz, qw)))


def _six(b):
    header, o = _after_header8(b)
    return header, _D6.unpack_from(b, o)


def _twist_stamped(b):
    header, v = _six(b)
    return m.TwistStamped(header, m.Twist(m.Vector3(*v[:3]), m.Vector3(*v[3:])))


def _wrench_stamped(b):
    header, v = _six(b)
    return m.WrenchStamped(header, m.Wrench(m.Vector3(*v[:3]), m.Vector3(*v[3:])))


def _float64_array(b):
    (n,) = _U32.unpack_from(b, 4)
    if n > len(b):
        raise _Bad
    o, dims = 8, []
    for _ in range(n):
        label, o = _string(b, o)
        o += (-o) % 4
        size, stride = struct.unpack_from("<II", b, o)
        o += 8
        dims.append(m.MultiArrayDimension(label, size, stride))
    o += (-o) % 4
    (offset,) = _U32.unpack_from(b, o)
    data, o = _doubles(b, o + 4)
    return m.Float64MultiArray(m.MultiArrayLayout(dims, offset), data)


_DECODERS = {"sensor_msgs.msg.dds_.JointState_": _joint_state,
             "geometry_msgs.msg.dds_.PoseStamped_": _pose_stamped,
             "geometry_msgs.msg.dds_.TwistStamped_": _twist_stamped,
             "geometry_msgs.msg.dds_.WrenchStamped_": _wrench_stamped,
             "std_msgs.msg.dds_.Float64MultiArray_": _float64_array}


def decoder(cls):
    """``decode(data) -> message`` of the serialized bytes (with their 4-byte encapsulation
    header) of a ``cls`` sample, fast for the types above, cyclonedds' own otherwise."""
    fast = _DECODERS.get(getattr(cls, "__idl_typename__", None))
    generic = cls.deserialize
    if fast is None:
        return generic

    def decode(data):
        if data[:2] in _LE:
            try:
                return fast(data)
            except (_Bad, struct.error, UnicodeDecodeError):
                pass
        return generic(data)
    return decode
