"""The ROS 2 messages' bytes against an independent ROS 2 CDR implementation (rosbags).

The fields of every type are written out below as ROS 2 ``.msg`` text (the common_interfaces
definitions; crtk_msgs and omni_msgs, which rosbags does not ship, are registered with it from
this text). Random values are drawn from that text, built into sheris' Cyclone DDS class and
into rosbags' class, and the serialized bytes must be equal; each side must read the other's.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

pytest.importorskip("rosbags")
from rosbags.typesys import Stores, get_types_from_msg, get_typestore  # noqa: E402

from sheris.ros2 import messages as m  # noqa: E402

#: ROS 2 definitions (field type, field name), in .msg order.
MSG = {
    "builtin_interfaces/msg/Time": "int32 sec\nuint32 nanosec",
    "std_msgs/msg/Header": "builtin_interfaces/Time stamp\nstring frame_id",
    "std_msgs/msg/String": "string data",
    "std_msgs/msg/Empty": "",
    "std_msgs/msg/MultiArrayDimension": "string label\nuint32 size\nuint32 stride",
    "std_msgs/msg/MultiArrayLayout": "MultiArrayDimension[] dim\nuint32 data_offset",
    "std_msgs/msg/Float64MultiArray": "MultiArrayLayout layout\nfloat64[] data",
    "sensor_msgs/msg/JointState": "std_msgs/Header header\nstring[] name\nfloat64[] position\n"
                                  "float64[] velocity\nfloat64[] effort",
    "sensor_msgs/msg/Joy": "std_msgs/Header header\nfloat32[] axes\nint32[] buttons",
    "geometry_msgs/msg/Point": "float64 x\nfloat64 y\nfloat64 z",
    "geometry_msgs/msg/Vector3": "float64 x\nfloat64 y\nfloat64 z",
    "geometry_msgs/msg/Quaternion": "float64 x\nfloat64 y\nfloat64 z\nfloat64 w",
    "geometry_msgs/msg/Pose": "Point position\nQuaternion orientation",
    "geometry_msgs/msg/PoseStamped": "std_msgs/Header header\nPose pose",
    "geometry_msgs/msg/Twist": "Vector3 linear\nVector3 angular",
    "geometry_msgs/msg/TwistStamped": "std_msgs/Header header\nTwist twist",
    "geometry_msgs/msg/Wrench": "Vector3 force\nVector3 torque",
    "geometry_msgs/msg/WrenchStamped": "std_msgs/Header header\nWrench wrench",
    "crtk_msgs/msg/OperatingState": "std_msgs/Header header\nstring state\nbool is_homed\n"
                                    "bool is_busy",
    "crtk_msgs/msg/StringStamped": "std_msgs/Header header\nstring string",
    "omni_msgs/msg/OmniButtonEvent": "int32 grey_button\nint32 white_button",
    "omni_msgs/msg/OmniFeedback": "geometry_msgs/Vector3 force\ngeometry_msgs/Vector3 position",
    "omni_msgs/msg/OmniState": "std_msgs/Header header\nbool locked\nbool close_gripper\n"
                               "geometry_msgs/Pose pose\ngeometry_msgs/Vector3 current\n"
                               "geometry_msgs/Vector3 velocity",
}
NOT_IN_ROSBAGS = ("crtk_msgs/", "omni_msgs/")


@pytest.fixture(scope="module")
def store():
    ts = get_typestore(Stores.ROS2_HUMBLE)
    for name, text in MSG.items():
        if name.startswith(NOT_IN_ROSBAGS):
            ts.register(get_types_from_msg(text, name))
    return ts


def fields_of(name: str) -> list[tuple[str, str]]:
    """(type, field) pairs of a definition, nested types as full ROS 2 names."""
    pkg = name.split("/")[0]
    out = []
    for line in MSG[name].splitlines():
        ftype, fname = line.split()
        base = ftype.removesuffix("[]")
        if base[0].isupper():  # a message of this package
            base = f"{pkg}/msg/{base}"
        elif "/" in base:
            p, t = base.split("/")
            base = f"{p}/msg/{t}"
        out.append((base + ("[]" if ftype.endswith("[]") else ""), fname))
    return out


_text = st.text(st.characters(blacklist_categories=("Cs",), blacklist_characters="\x00"),
                max_size=12)
PRIMITIVES = {
    "int32": st.integers(-2**31, 2**31 - 1), "uint32": st.integers(0, 2**32 - 1),
    "bool": st.booleans(), "string": _text,
    "float64": st.floats(allow_nan=False), "float32": st.floats(allow_nan=False, width=32),
}


def values(name: str):
    """A strategy of nested dicts / lists / scalars for the message ``name``."""
    def one(ftype):
        if ftype.endswith("[]"):
            return st.lists(one(ftype[:-2]), max_size=6)
        return PRIMITIVES[ftype] if ftype in PRIMITIVES else values(ftype)
    parts = {fname: one(ftype) for ftype, fname in fields_of(name)}
    return st.fixed_dictionaries(parts).map(lambda d: (name, d))


def to_sheris(value):
    name, d = value
    cls = m.ROS_TYPES[name]
    kw = {}
    for ftype, fname in fields_of(name):
        v = d[fname]
        base = ftype.removesuffix("[]")
        if base not in PRIMITIVES:
            v = [to_sheris(x) for x in v] if ftype.endswith("[]") else to_sheris(v)
        kw[fname] = v
    return cls(**kw)


ARRAY_DTYPES = {"float64": np.float64, "float32": np.float32, "int32": np.int32}


def to_rosbags(store, value):
    name, d = value
    kw = {}
    for ftype, fname in fields_of(name):
        v = d[fname]
        base = ftype.removesuffix("[]")
        if ftype.endswith("[]"):
            v = (np.array(v, dtype=ARRAY_DTYPES[base]) if base in ARRAY_DTYPES
                 else list(v) if base in PRIMITIVES else [to_rosbags(store, x) for x in v])
        elif base not in PRIMITIVES:
            v = to_rosbags(store, v)
        kw[fname] = v
    if not MSG[name]:
        kw["structure_needs_at_least_one_member"] = 0
    return store.types[name](**kw)


def test_every_type_is_defined_with_the_ros2_fields_in_order():
    assert set(m.ROS_TYPES) == set(MSG)
    for name, cls in m.ROS_TYPES.items():
        expected = [f for _, f in fields_of(name)] or ["structure_needs_at_least_one_member"]
        assert [f.name for f in dataclasses.fields(cls)] == expected, name
        pkg, _, t = name.split("/")
        assert m.dds_name(cls) == f"{pkg}::msg::dds_::{t}_"


def test_defaults_are_ros2_defaults(store):
    for name, cls in m.ROS_TYPES.items():
        assert cls().serialize() == bytes(store.serialize_cdr(
            to_rosbags(store, _defaults(name)), name)), name


def _defaults(name):
    out = {}
    for ftype, fname in fields_of(name):
        if ftype.endswith("[]"):
            out[fname] = []
        elif ftype in PRIMITIVES:
            out[fname] = {"string": "", "bool": False}.get(ftype, 0)
            if name == "geometry_msgs/msg/Quaternion" and fname == "w":
                out[fname] = 1.0
        else:
            out[fname] = _defaults(ftype)
    return name, out



@pytest.mark.parametrize("name", sorted(MSG))
@settings(max_examples=10, deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                                  HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_bytes_equal_rosbags_both_ways(store, name, data):
    value = data.draw(values(name))
    ours = to_sheris(value)
    theirs = to_rosbags(store, value)
    b_ours = ours.serialize()
    b_theirs = bytes(store.serialize_cdr(theirs, name))
    assert b_ours[:2] == b"\x00\x01"  # CDR (XCDR1) little endian: what ROS 2 writes
    assert b_ours == b_theirs
    assert type(ours).deserialize(b_theirs) == ours
    assert bytes(store.serialize_cdr(store.deserialize_cdr(b_ours, name), name)) == b_ours


def test_stamp_round_trip():
    for t in (0.0, 1.5, 12345.000000001, 2.9999999999):
        s = m.stamp(t)
        assert 0 <= s.nanosec < 1_000_000_000
        assert abs(m.seconds(s) - t) <= 1e-9
