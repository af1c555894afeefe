"""A sheris log opened by the ROS 2 tools' readers: rosbags reads it as a ROS 2 bag (MCAP
storage) and deserialises every message from the schemas in the file; mcap-ros2-support's
decoder decodes every message; the values are those of the in-memory recording. Both readers
are independent of sheris' encoder (they parse the ros2msg text and decode CDR themselves)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from sheris.logs import TOPICS
from sheris.logs.schemas import MSG, definition
from sheris.logs.topics import CLEARANCE_COLUMNS, link_names

pytest.importorskip("rosbags")
from rosbags.highlevel import AnyReader  # noqa: E402
from rosbags.typesys import Stores, get_typestore  # noqa: E402


def _rosbags_messages(path):
    out = {}
    with AnyReader([path]) as reader:
        for connection, timestamp, raw in reader.messages():
            msg = reader.deserialize(raw, connection.msgtype)
            out.setdefault(connection.topic, []).append((timestamp, connection.msgtype, msg))
    return out


@pytest.fixture(scope="module")
def rosbags_messages(log_file):
    return _rosbags_messages(log_file)


def test_rosbags_reads_every_topic_with_its_ros2_type(rosbags_messages, recording):
    n = len(recording)
    expected = {f"/SHER/{k}" if not k.startswith("/") else k: v for k, v in TOPICS.items()}
    for topic, messages in rosbags_messages.items():
        assert topic in expected, topic
        assert {t for _, t, _ in messages} == {expected[topic]}
    streams = ("/SHER/measured_js", "/SHER/setpoint_js", "/SHER/measured_cp",
               "/SHER/measured_cv", "/SHER/measured_cf", "/SHER/sclera/measured_cf",
               "/SHER/fbg/measured", "/tool/wrench", "/SHER/clearances",
               "/SHER/sim/measured_cf", "/SHER/sim/sclera/measured_cf")
    for topic in streams:
        assert len(rosbags_messages[topic]) == n, topic
    assert len(rosbags_messages["/tf"]) == 31  # 100 Hz over 0.3 s, the first sample included
    assert len(rosbags_messages["/tf_static"]) == len(rosbags_messages["/robot_description"]) == 1


def test_rosbags_values_are_the_recording(rosbags_messages, recording, robot):
    rec = recording
    ns = np.rint(rec.t * 1e9).astype(np.int64)
    js = rosbags_messages["/SHER/measured_js"]
    assert [t for t, _, _ in js] == ns.tolist()  # log time = simulated time, ns
    for i, (_, _, m) in enumerate(js):
        assert list(m.name) == list(robot.joint_names)
        assert m.header.stamp.sec * 10**9 + m.header.stamp.nanosec == ns[i]
        np.testing.assert_array_equal(m.position, rec.q[i])
        np.testing.assert_array_equal(m.velocity, rec.qd[i])
    centre = np.asarray(robot.eye.centre_in_base)
    for i, (_, _, m) in enumerate(rosbags_messages["/SHER/measured_cp"]):
        assert m.header.frame_id == "eye"
        p, o = m.pose.position, m.pose.orientation
        np.testing.assert_array_equal([p.x, p.y, p.z], rec.tip_pose[i, :3, 3] - centre)
        R = Rotation.from_quat([o.x, o.y, o.z, o.w]).as_matrix()
        np.testing.assert_allclose(R, rec.tip_pose[i, :3, :3], atol=1e-14)
    for topic, channel in (("/SHER/sim/measured_cf", rec.tip_force_in_base),
                           ("/SHER/sim/sclera/measured_cf", rec.sclera_force_in_base)):
        for i, (_, _, m) in enumerate(rosbags_messages[topic]):
            f = m.wrench.force
            np.testing.assert_array_equal([f.x, f.y, f.z], channel[i])
    for i, (_, _, m) in enumerate(rosbags_messages["/SHER/fbg/measured"]):
        np.testing.assert_array_equal(m.data, rec.fbg[i])
    gaps = rosbags_messages["/SHER/clearances"]
    assert gaps[0][2].layout.dim[0].label == ",".join(CLEARANCE_COLUMNS)
    np.testing.assert_array_equal([m.data[0] for _, _, m in gaps], rec.rcm_error)


def test_tf_holds_the_link_frames_of_the_recorded_joints(rosbags_messages, recording, robot):
    """An independent check of /tf: each frame is the kinematics' frame of that sample."""
    names = [*link_names(robot), "eyeball"]
    index = {t: i for i, t in enumerate(np.rint(recording.t * 1e9).astype(np.int64).tolist())}
    for t, _, msg in rosbags_messages["/tf"]:
        frames = robot.link_frames(recording.q[index[t]])
        assert [tf.child_frame_id for tf in msg.transforms] == names
        assert {tf.header.frame_id for tf in msg.transforms} == {"base"}
        for tf, frame in zip(msg.transforms, frames):
            v, r = tf.transform.translation, tf.transform.rotation
            np.testing.assert_array_equal([v.x, v.y, v.z], frame[:3, 3])
            R = Rotation.from_quat([r.x, r.y, r.z, r.w]).as_matrix()
            np.testing.assert_allclose(R, frame[:3, :3], atol=1e-14)
    (static,) = rosbags_messages["/tf_static"]
    (eye,) = static[2].transforms
    assert (eye.header.frame_id, eye.child_frame_id) == ("base", "eye")
    v = eye.transform.translation
    np.testing.assert_array_equal([v.x, v.y, v.z], robot.eye.centre_in_base)


def test_the_urdf_names_the_tf_frames(rosbags_messages, robot):
    """Foxglove draws the robot from /robot_description on the /tf frames: the link names
    must agree."""
    import xml.etree.ElementTree as ET

    (msg,) = rosbags_messages["/robot_description"]
    links = {link.get("name") for link in ET.fromstring(msg[2].data).iter("link")}
    assert set(link_names(robot)) <= links


def test_mcap_ros2_support_decodes_every_message(log_file, recording):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    rec = recording
    counts, q, forces = {}, [], []
    with open(log_file, "rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        assert reader.get_header().profile == "ros2"
        summary = reader.get_summary()
        assert {s.encoding for s in summary.schemas.values()} == {"ros2msg"}
        assert {c.message_encoding for c in summary.channels.values()} == {"cdr"}
        for _, channel, message, decoded in reader.iter_decoded_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            if channel.topic == "/SHER/measured_js":
                q.append(list(decoded.position))
            elif channel.topic == "/SHER/sim/measured_cf":
                f = decoded.wrench.force
                forces.append([f.x, f.y, f.z])
    assert sum(counts.values()) == sum(summary.statistics.channel_message_counts.values())
    np.testing.assert_array_equal(q, rec.q)
    np.testing.assert_array_equal(forces, rec.tip_force_in_base)


def test_estimated_forces_are_the_estimators_with_a_zero_stamp_when_invalid(rosbags_messages,
                                                                             recording, robot):
    """measured_cf is the estimator's tip force of each sample's FBG shifts (an independent
    call of sheris.force, one sample at a time), stamped 0 where there is none (CRTK)."""
    from sheris.force import ForceEstimator

    est = ForceEstimator.from_robot(robot)
    for i in range(0, len(recording), 37):
        e = est.estimate(recording.fbg[i], recording.q[i])
        f_tip = recording.tip_pose[i, :3, :3] @ e.tip_force_in_tip[0]
        _, _, m = rosbags_messages["/SHER/measured_cf"][i]
        got = [m.wrench.force.x, m.wrench.force.y, m.wrench.force.z]
        if np.all(np.isfinite(f_tip)):
            np.testing.assert_allclose(got, f_tip, rtol=1e-12, atol=1e-18)
            stamp = m.header.stamp.sec * 10**9 + m.header.stamp.nanosec
            assert stamp == int(np.rint(recording.t[i] * 1e9))
        else:
            assert got == [0.0, 0.0, 0.0] and (m.header.stamp.sec, m.header.stamp.nanosec) == (0, 0)


@pytest.mark.parametrize("ros_type", [t for t in MSG if not t.startswith("crtk_msgs/")])
def test_schemas_are_rosbag2s_message_definitions(ros_type):
    """The ros2msg text is what rosbags generates for the ROS 2 Humble type (rosbag2's
    layout: the type, then each dependency after a rule and ``MSG:``)."""
    store = get_typestore(Stores.ROS2_HUMBLE)
    assert definition(ros_type) == store.generate_msgdef(ros_type, ros_version=2)[0]


def test_an_unknown_type_is_refused():
    with pytest.raises(ValueError, match="type: expected one of"):
        definition("sensor_msgs/msg/Image")
