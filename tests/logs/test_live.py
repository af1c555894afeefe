"""``sheris serve --mcap``: the live topics recorded while the server runs (a subprocess on a
random domain, loopback only, 2 s): rosbags reads every message; the streams are at their
publishing rates, at loop time (1 ms a cycle); the robot, DISABLED, holds its home
configuration, which measured_js, /tf and measured_cp show (checked against the kinematics)."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest

from ros2.client import random_domain
from sheris.ros2.robot import home_configuration

pytest.importorskip("rosbags")
from rosbags.highlevel import AnyReader  # noqa: E402


@pytest.fixture(scope="module")
def served(tmp_path_factory):
    path = tmp_path_factory.mktemp("serve") / "live.mcap"
    env = dict(os.environ, ROS_DOMAIN_ID=str(random_domain()))
    env.pop("CYCLONEDDS_URI", None)
    # the force estimate at 100 Hz, as tests/ros2 does: the tests share 2 cores
    out = subprocess.run([sys.executable, "-m", "sheris.cli.main", "serve", "--duration", "2",
                          "--nice", "0", "--force-rate", "100", "--mcap", str(path)],
                         capture_output=True, text=True, env=env, timeout=120)
    assert out.returncode == 0, out.stdout + out.stderr
    messages = {}
    with AnyReader([path]) as reader:
        for c, t, raw in reader.messages():
            messages.setdefault(c.topic, []).append((t, reader.deserialize(raw, c.msgtype)))
    return out.stdout, messages


def test_every_topic_is_recorded_at_its_rate(served):
    stdout, messages = served
    assert "MCAP log" in stdout
    js = messages["/SHER/measured_js"]
    for topic in ("/SHER/setpoint_js", "/SHER/measured_cp", "/SHER/measured_cv",
                  "/SHER/fbg/measured", "/tool/wrench", "/tf", "/SHER/clearances",
                  "/SHER/sim/measured_cf", "/joint_states", "/SHER/measured_cf",
                  "/SHER/handle/measured_cf"):
        assert len(messages.get(topic, [])) > 0, topic
    # the handle sensor's reading (no hand in the server: its bias and noise), frame H
    handle = messages["/SHER/handle/measured_cf"]
    assert handle[-1][1].header.frame_id == "handle"
    assert all(abs(m.wrench.force.x) < 0.1 for _, m in handle)
    # 1 kHz against 100 Hz; the publisher thread (and so the recorder) sees only the loop's
    # latest snapshot each time round, and skips many on a loaded host, as the node's topics do
    assert len(js) > 2 * len(messages["/SHER/measured_cp"])
    times = [t for t, _ in js]
    assert np.all(np.diff(times) > 0) and all(t % 1_000_000 == 0 for t in times)
    assert len(messages["/tf_static"]) == len(messages["/robot_description"]) == 1
    assert [m.state for _, m in messages["/SHER/operating_state"]] == ["DISABLED"]


def test_the_values_are_the_robot_at_home(served, robot):
    _, messages = served
    home = home_configuration(robot)
    for _, m in messages["/SHER/measured_js"][::50]:
        assert list(m.name) == list(robot.joint_names)
        np.testing.assert_allclose(m.position, home, atol=1e-9)
    frames = robot.link_frames(home)
    _, tf = messages["/tf"][-1]
    for t, frame in zip(tf.transforms, frames):
        v = t.transform.translation
        np.testing.assert_allclose([v.x, v.y, v.z], frame[:3, 3], atol=1e-9)
    _, cp = messages["/SHER/measured_cp"][-1]
    p = cp.pose.position
    np.testing.assert_allclose([p.x, p.y, p.z], robot.forward(home)[:3, 3]
                               - robot.eye.centre_in_base, atol=1e-9)
    gaps = np.array([m.data for _, m in messages["/SHER/clearances"]])
    assert np.all(gaps[:, 1:] > 0)  # at home: inside the retina margin, clear of lens and pipe


def test_the_handle_reading_is_the_sensor_at_rest(served, robot):
    """handle/measured_cf as rosbags decodes it: frame H, every axis the sensor's bias within
    6 noise std (no hand holds the server's handle; sheris.sim.handle's parameters), stamped in
    order, at about the rate of the other 100 Hz streams."""
    from sheris.sim.handle import HandleSensorParams

    p = HandleSensorParams.from_robot(robot)
    _, messages = served
    handle = messages["/SHER/handle/measured_cf"]
    wrench = np.array([[m.wrench.force.x, m.wrench.force.y, m.wrench.force.z, m.wrench.torque.x,
                        m.wrench.torque.y, m.wrench.torque.z] for _, m in handle])
    bias = np.concatenate((p.force_bias, p.torque_bias))
    std = np.repeat([p.force_noise_std, p.torque_noise_std], 3)
    assert np.all(np.abs(wrench - bias) <= 6 * std)
    assert np.all(wrench.std(axis=0) > 0.3 * std)  # the sensor's noise, not a constant
    stamps = [m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec for _, m in handle]
    assert all(m.header.frame_id == "handle" for _, m in handle)
    assert np.all(np.diff(stamps) > 0)
    other = len(messages["/SHER/measured_cp"])  # also 100 Hz
    assert 0.5 * other <= len(handle) <= 2 * other


def test_serve_driver_refuses_mcap(cli_error, tmp_path):
    err = cli_error("serve", "--driver", "--mcap", str(tmp_path / "x.mcap"), "--duration", "1",
                    "--nice", "0")
    assert "--mcap" in err and "--driver" in err
