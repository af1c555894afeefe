"""The fast encoders give exactly the bytes of cyclonedds' serializer (what its writer sends)."""

from __future__ import annotations

from hypothesis import given, settings
from hypothesis import strategies as st

from sheris.ros2 import fastcdr
from sheris.ros2 import messages as m

finite = st.floats(allow_nan=False)
stamps = st.tuples(st.integers(-2**31, 2**31 - 1), st.integers(0, 2**32 - 1))
frames = st.text(st.characters(blacklist_categories=("Cs",), blacklist_characters="\x00"),
                 max_size=8)


def cyclone_bytes(sample) -> bytes:
    b = sample.serialize()
    return b.ljust((len(b) + 3) & ~3, b"\0")  # as cyclonedds' DataWriter.write pads it


@settings(max_examples=30, deadline=None)
@given(names=st.lists(frames, min_size=0, max_size=8), frame=frames, stamp=stamps,
       data=st.data(), present=st.tuples(st.booleans(), st.booleans(), st.booleans()))
def test_joint_state(names, frame, stamp, data, present):
    n = len(names)
    arrays = [data.draw(st.lists(finite, min_size=n, max_size=n)) if p else [] for p in present]
    packer = fastcdr.joint_state(names, frame, *present)
    values = [*stamp, *arrays[0], *arrays[1], *arrays[2]]
    msg = m.JointState(m.Header(m.Time(*stamp), frame), names, *arrays)
    assert packer.pack(values) == cyclone_bytes(msg)


@settings(max_examples=30, deadline=None)
@given(frame=frames, stamp=stamps, v=st.lists(finite, min_size=7, max_size=7))
def test_stamped_doubles(frame, stamp, v):
    h = m.Header(m.Time(*stamp), frame)
    pose = m.PoseStamped(h, m.Pose(m.Point(*v[:3]), m.Quaternion(*v[3:])))
    assert fastcdr.stamped_doubles(frame, 7).pack([*stamp, *v]) == cyclone_bytes(pose)
    twist = m.TwistStamped(h, m.Twist(m.Vector3(*v[:3]), m.Vector3(*v[3:6])))
    wrench = m.WrenchStamped(h, m.Wrench(m.Vector3(*v[:3]), m.Vector3(*v[3:6])))
    six = fastcdr.stamped_doubles(frame, 6)
    assert six.pack([*stamp, *v[:6]]) == cyclone_bytes(twist) == cyclone_bytes(wrench)


@settings(max_examples=30, deadline=None)
@given(dims=st.lists(st.tuples(frames, st.integers(0, 2**32 - 1), st.integers(0, 2**32 - 1)),
                     max_size=3), offset=st.integers(0, 2**32 - 1),
       v=st.lists(finite, max_size=12))
def test_float64_array(dims, offset, v):
    msg = m.Float64MultiArray(m.MultiArrayLayout([m.MultiArrayDimension(*d) for d in dims],
                                                 offset), v)
    assert fastcdr.float64_array(dims, len(v), offset).pack(v) == cyclone_bytes(msg)
