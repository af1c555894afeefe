"""What takes DDS off the loop's path: the fast CDR decoders (against cyclonedds and rosbags),
the shared-memory state ring, the topic writer, the publisher process (it stops with the
server, and when the server is killed), the quaternion of measured_cp (against scipy)."""

from __future__ import annotations

import os
import random
import signal
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from sheris.ros2 import dds, fastcdr, publisher
from sheris.ros2 import messages as m
from sheris.ros2.ring import FIELDS, WIDTH, RowBuilder, StateRing, snapshot

finite = st.floats(allow_nan=False, allow_infinity=False, width=64)
anyfloat = st.floats(width=64)  # NaN and inf too: the decoders must carry them, not judge
stamps = st.tuples(st.integers(-2**31, 2**31 - 1), st.integers(0, 2**32 - 1))
text = st.text(st.characters(blacklist_categories=("Cs",), blacklist_characters="\x00"),
               max_size=8)


def header(stamp, frame):
    return m.Header(m.Time(*stamp), frame)


messages = st.one_of(
    st.builds(lambda s, f, names, p, v, e: m.JointState(header(s, f), names, p, v, e),
              stamps, text, st.lists(text, max_size=8), st.lists(anyfloat, max_size=8),
              st.lists(anyfloat, max_size=8), st.lists(anyfloat, max_size=3)),
    st.builds(lambda s, f, v: m.PoseStamped(header(s, f), m.Pose(m.Point(*v[:3]),
                                                                  m.Quaternion(*v[3:]))),
              stamps, text, st.lists(anyfloat, min_size=7, max_size=7)),
    st.builds(lambda s, f, v: m.TwistStamped(header(s, f), m.Twist(m.Vector3(*v[:3]),
                                                                    m.Vector3(*v[3:]))),
              stamps, text, st.lists(anyfloat, min_size=6, max_size=6)),
    st.builds(lambda s, f, v: m.WrenchStamped(header(s, f), m.Wrench(m.Vector3(*v[:3]),
                                                                      m.Vector3(*v[3:]))),
              stamps, text, st.lists(anyfloat, min_size=6, max_size=6)),
    st.builds(lambda dims, off, v: m.Float64MultiArray(m.MultiArrayLayout(
        [m.MultiArrayDimension(*d) for d in dims], off), v),
        st.lists(st.tuples(text, st.integers(0, 2**32 - 1), st.integers(0, 2**32 - 1)),
                 max_size=3), st.integers(0, 2**32 - 1), st.lists(anyfloat, max_size=12)))


def same(a, b) -> bool:
    """Equal, NaN equal to NaN (the dataclasses' == says NaN != NaN)."""
    return repr(a) == repr(b)


@settings(max_examples=150, deadline=None)
@given(msg=messages)
def test_the_decoders_read_what_cyclonedds_reads(msg):
    data = msg.serialize()
    cls = type(msg)
    ours = fastcdr.decoder(cls)(data)
    assert type(ours) is cls
    assert same(ours, cls.deserialize(data)) and same(ours, msg)


@settings(max_examples=60, deadline=None)
@given(msg=messages, cut=st.integers(0, 400), junk=st.binary(min_size=1, max_size=4))
def test_damaged_bytes_fail_as_cyclonedds_does(msg, cut, junk):
    """A truncated or altered sample: the decoder gives what cyclonedds gives, or fails as it
    does (it hands anything it does not take to cyclonedds)."""
    data = msg.serialize()
    for bad in (data[:cut], data[:cut] + junk + data[cut + len(junk):]):
        cls = type(msg)
        try:
            theirs = cls.deserialize(bad)
        except Exception as exc:
            with pytest.raises(type(exc)):
                fastcdr.decoder(cls)(bad)
        else:
            try:
                ours = fastcdr.decoder(cls)(bad)
            except Exception:
                continue  # (cyclonedds read garbage past the end: ours may refuse it)
            assert same(ours, theirs)


def test_bytes_from_rosbags_little_and_big_endian():
    rosbags = pytest.importorskip("rosbags.typesys")
    store = rosbags.get_typestore(rosbags.Stores.ROS2_HUMBLE)
    T = store.types
    stamp = T["builtin_interfaces/msg/Time"](sec=12, nanosec=345)
    js = T["sensor_msgs/msg/JointState"](
        header=T["std_msgs/msg/Header"](stamp=stamp, frame_id="base"),
        name=["sher_x", "snake_yaw"], position=np.array([0.1, -0.2]),
        velocity=np.array([1.5, 2.5]), effort=np.array([], dtype=float))
    want = m.JointState(m.Header(m.Time(12, 345), "base"), ["sher_x", "snake_yaw"],
                        [0.1, -0.2], [1.5, 2.5], [])
    for little in (True, False):  # big endian: left to cyclonedds
        data = bytes(store.serialize_cdr(js, "sensor_msgs/msg/JointState",
                                         little_endian=little))
        assert fastcdr.decoder(m.JointState)(data) == want


@settings(max_examples=200, deadline=None)
@given(q=st.lists(st.floats(-1, 1), min_size=4, max_size=4).filter(
    lambda q: np.linalg.norm(q) > 1e-3))
def test_quaternion_against_scipy(q):
    R = Rotation.from_quat(q)
    x, y, z, w = publisher.quaternion_xyzw(R.as_matrix().ravel().tolist())
    assert w >= 0 and abs(x * x + y * y + z * z + w * w - 1) < 1e-12
    ref = R.as_quat()
    ref = ref if ref[3] >= 0 else -ref
    assert np.allclose([x, y, z, w], ref, atol=1e-9) or (
        abs(ref[3]) < 1e-9 and np.allclose([x, y, z, w], -ref, atol=1e-9))


def test_half_turns_are_exact():
    for axis in np.eye(3):
        R = Rotation.from_rotvec(np.pi * axis).as_matrix()
        q = publisher.quaternion_xyzw(R.ravel().tolist())
        assert np.allclose(np.abs(q), [*np.abs(axis), 0.0], atol=1e-12)


def rows(n):
    out = []
    for c in range(1, n + 1):
        r = np.random.default_rng(c).normal(size=WIDTH)
        r[0] = c
        out.append(r)
    return out


def test_the_ring_gives_each_row_once_and_counts_the_lost():
    ring = StateRing(8)
    try:
        assert ring.latest() is None and ring.rows_since(0) == ([], 0)
        data = rows(20)
        for r in data[:5]:
            ring.put(int(r[0]), r)
        got, lost = ring.rows_since(0)
        assert lost == 0 and [int(r[0]) for r in got] == [1, 2, 3, 4, 5]
        assert all(np.array_equal(a, b) for a, b in zip(got, data))
        for r in data[5:]:  # the reader is now more than a ring behind
            ring.put(int(r[0]), r)
        got, lost = ring.rows_since(5)
        assert [int(r[0]) for r in got] == list(range(13, 21)) and lost == 7
        assert np.array_equal(ring.latest(), data[-1])
        ring.rows[20 % 8, 0] = -1.0  # a slot being written: not read
        assert ring.get(20) is None
        assert ring.get(3) is None  # overwritten long ago
    finally:
        ring.close()


def test_ring_rows_read_from_another_process():
    ring = StateRing(16)
    try:
        for r in rows(10):
            ring.put(int(r[0]), r)
        code = textwrap.dedent(f"""
            from sheris.ros2.ring import StateRing
            ring = StateRing(16, fd={ring.fd})
            rows, lost = ring.rows_since(0)
            print(len(rows), lost, float(rows[-1][5]))
        """)
        out = subprocess.run([sys.executable, "-c", code], pass_fds=(ring.fd,),
                             capture_output=True, text=True, timeout=60)
        assert out.returncode == 0, out.stderr
        assert out.stdout.split() == ["10", "0", repr(float(rows(10)[-1][5]))]
    finally:
        ring.close()


def test_a_snapshot_of_a_row():
    b = RowBuilder()
    b.row[0], b.row[1] = 7, 1234.5
    b.set("q", np.arange(7.0))
    b.set("tip_pose", np.eye(4).ravel())
    b.set("tip_force", [1.0, 2.0, 3.0])
    b.row[FIELDS["force_valid"][0]] = 1
    s = snapshot(b.row)
    assert s.cycle == 7 and s.wall == 1234.5 and np.array_equal(s.q, np.arange(7.0))
    assert np.array_equal(s.tip_pose, np.eye(4)) and s.force_valid
    assert s.fbg is None and s.true_tip_force is None  # NaN: absent
    b.set("fbg", np.ones(9))
    assert np.array_equal(snapshot(b.row).fbg, np.ones(9))


def test_bad_options_name_the_field():
    with pytest.raises(ValueError, match="publisher.*'fork'"):
        publisher.check_mode("fork")
    for bad in (-1, 100, 1.5, True):
        with pytest.raises(ValueError, match="priority"):
            publisher.check_priority(bad)
    with pytest.raises(ValueError, match="slots"):
        StateRing(1)


def wait_for(predicate, timeout=15.0):
    t_end = time.monotonic() + timeout
    while time.monotonic() < t_end:
        if predicate():
            return True
        time.sleep(0.01)
    return False


@pytest.mark.parametrize("mode", publisher.MODES)
def test_the_topic_writer_publishes_the_rows(mode):
    """Rows put into the ring come out as messages, in a thread or in the child process."""
    domain = random.SystemRandom().randint(1, 101)
    node, peer = dds.Node(domain), dds.Node(domain)
    ring = StateRing()
    names = ["a", "b", "c", "d", "e", "f", "g"]
    got, poses, forces = [], [], []
    peer.subscribe("/T/measured_js", m.JointState, got.append)
    peer.subscribe("/T/measured_cp", m.PoseStamped, poses.append)
    peer.subscribe("/T/measured_cf", m.WrenchStamped, forces.append)
    pub = publisher.start(mode, node, ring, {
        "namespace": "/T", "joint_names": names, "centre": [0.1, 0.2, 0.3],
        "every": {"measured_js": 1, "measured_cp": 2, "measured_cf": 1}})
    try:
        assert wait_for(lambda: len(got) == 0 and peer.participant is not None)
        time.sleep(0.5)  # discovery
        R = Rotation.from_rotvec([0.3, -0.2, 0.1]).as_matrix()
        b = RowBuilder()
        for c in range(1, 11):
            b.row[1] = 100.25 + c
            b.set("q", np.full(7, c * 0.01))
            b.set("qd", np.full(7, -c * 0.1))
            T = np.eye(4)
            T[:3, :3], T[:3, 3] = R, [1.0, 2.0, 3.0]
            b.set("tip_pose", T.ravel())
            b.set("tip_force", [c, 0.0, 0.0])
            b.row[45] = c % 2  # every other estimate invalid
            ring.put(c, b.row)
            pub.doorbell.ring()
        assert wait_for(lambda: len(got) == 10 and len(poses) == 5 and len(forces) == 10)
        assert got[-1].name == names and got[-1].position == [0.1] * 7
        assert got[-1].velocity == [-1.0] * 7
        assert (got[-1].header.stamp.sec, got[-1].header.stamp.nanosec) == (110, 250_000_000)
        p = poses[-1].pose
        assert np.allclose([p.position.x, p.position.y, p.position.z], [0.9, 1.8, 2.7])
        q = [p.orientation.x, p.orientation.y, p.orientation.z, p.orientation.w]
        assert Rotation.from_quat(q).approx_equal(Rotation.from_matrix(R), atol=1e-12)
        assert [f.header.stamp.sec for f in forces] == [101, 0, 103, 0, 105, 0, 107, 0, 109, 0]
        assert forces[-1].wrench.force.x == 10.0
    finally:
        pub.stop()
        assert not pub.alive
        peer.close()
        node.close()
        ring.close()


PARENT = textwrap.dedent("""
    import sys, time
    from sheris.ros2 import dds, publisher
    from sheris.ros2.ring import StateRing
    node = dds.Node(int(sys.argv[1]))
    ring = StateRing()
    pub = publisher.start("process", node, ring, {"namespace": "/K", "joint_names": list("abcdefg"),
                          "centre": [0, 0, 0], "every": {"measured_js": 1}})
    print(pub.proc.pid, flush=True)
    time.sleep(120)
""")


def alive(pid) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    with open(f"/proc/{pid}/stat") as f:  # a zombie (not reaped yet) has exited
        return f.read().split(") ")[-1][0] != "Z"


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_the_publisher_process_exits_when_the_server_is_killed():
    domain = random.SystemRandom().randint(1, 101)
    parent = subprocess.Popen([sys.executable, "-c", PARENT, str(domain)],
                              stdout=subprocess.PIPE, text=True)
    try:
        child = int(parent.stdout.readline())
        assert alive(child)
        parent.send_signal(signal.SIGKILL)
        parent.wait(10)
        t0 = time.monotonic()
        assert wait_for(lambda: not alive(child), 10.0), "the publisher outlived its server"
        assert time.monotonic() - t0 < 10.0
    finally:
        if parent.poll() is None:
            parent.kill()
            parent.wait()


def test_cyclone_data_threads_under_sched_fifo_only_when_asked():
    plain = dds.localhost_config(3)
    assert "<Threads>" not in plain
    rt = dds.localhost_config(3, 40)
    for name in dds.DATA_THREADS:
        assert (f'<Thread name="{name}"><Scheduling><Class>realtime</Class>'
                f"<Priority>40</Priority></Scheduling></Thread>") in rt
    assert rt.replace(dds.threads_config(40), "") == plain


def test_without_the_privilege_everything_runs_at_normal_priority(monkeypatch):
    def refuse(*args):
        raise PermissionError(1, "Operation not permitted")
    monkeypatch.setattr(os, "sched_setscheduler", refuse)
    assert not dds.fifo_allowed(40)  # (so no <Threads> asking Cyclone for what it cannot get)
    assert publisher.claim_realtime(40) == "Operation not permitted"
    assert publisher.claim_realtime(0) == ""
