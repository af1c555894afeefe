"""``encode.pack_rows`` (a topic's messages packed at once) gives the bytes of the packers'
``pack`` row by row, for every layout a log uses (random values, hypothesis), and those bytes
are what an independent CDR implementation (rosbags) serialises; ``unpack`` reads them back."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sheris.logs import encode
from sheris.logs.topics import PACKED, TOPICS, UNSTAMPED, packers

NAMES = ["sher_x", "sher_y", "sher_z", "sher_roll", "sher_tilt", "snake_yaw", "snake_pitch"]
PK = packers(NAMES)
STAMPED = sorted({PACKED[t] for t in PACKED if t not in UNSTAMPED})

floats = st.floats(allow_nan=False, allow_infinity=False, width=64)


@settings(max_examples=40, deadline=None)
@given(key=st.sampled_from(sorted(PK)), n=st.integers(1, 6), data=st.data())
def test_pack_rows_is_pack_row_by_row(key, n, data):
    packer = PK[key]
    k = len(packer._slots)
    rows = []
    for _ in range(n):
        row = data.draw(st.lists(floats, min_size=k, max_size=k))
        if key in STAMPED:
            row[0] = data.draw(st.integers(0, 2**31 - 1))
            row[1] = data.draw(st.integers(0, 999_999_999))
        rows.append(row)
    want = [packer.pack(r) for r in rows]
    assert encode.pack_rows(packer, np.array(rows, dtype=float)) == want
    back = encode.unpack(packer, want)
    np.testing.assert_array_equal(back, np.array(rows, dtype=float))


def test_transforms_pack_rows_is_pack():
    rng = np.random.default_rng(5)
    tf = encode.Transforms("base", ["a", "bb", "ccc"])
    values = np.concatenate((rng.integers(0, 10**9, (4, 2)), rng.normal(size=(4, 21))), axis=1)
    assert tf.pack_rows(values) == [tf.pack([int(v[0]), int(v[1]), *v[2:]]) for v in values]


def test_the_bytes_are_rosbags_cdr():
    pytest.importorskip("rosbags")
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_HUMBLE)
    t = store.types
    Time, Header = t["builtin_interfaces/msg/Time"], t["std_msgs/msg/Header"]
    Vector3 = t["geometry_msgs/msg/Vector3"]
    wrench = t["geometry_msgs/msg/WrenchStamped"](Header(Time(12, 345), "eye"), t[
        "geometry_msgs/msg/Wrench"](Vector3(0.1, -0.2, 0.3), Vector3(0.0, 0.0, 0.0)))
    ours = PK["eye6"].pack((12, 345, 0.1, -0.2, 0.3, 0.0, 0.0, 0.0))
    theirs = bytes(store.serialize_cdr(wrench, "geometry_msgs/msg/WrenchStamped"))
    assert ours[:len(theirs)] == theirs and set(ours[len(theirs):]) <= {0}
    js = t["sensor_msgs/msg/JointState"](Header(Time(1, 2), ""), NAMES, np.arange(7.0),
                                         -np.arange(7.0), np.zeros(0))
    ours = PK["js"].pack((1, 2, *range(7), *(-np.arange(7.0))))
    theirs = bytes(store.serialize_cdr(js, "sensor_msgs/msg/JointState"))
    assert ours[:len(theirs)] == theirs and set(ours[len(theirs):]) <= {0}
    assert encode.read_string(encode.string("relaxed")) == "relaxed"
    s = bytes(store.serialize_cdr(t["std_msgs/msg/String"]("relaxed"), "std_msgs/msg/String"))
    assert encode.string("relaxed")[:len(s)] == s


def test_unpack_refuses_another_layout():
    other = packers(["a"] * 7)["js"]
    data = [PK["js"].pack((1, 2, *range(14)))]
    assert encode.unpack(other, data) is None  # other names: other constant bytes
    assert encode.unpack(PK["js"], [data[0][:-8]]) is None  # another size
    assert set(TOPICS) >= set(PACKED)
