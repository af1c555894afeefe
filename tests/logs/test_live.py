"""``sheris serve --mcap``: the live topics recorded while a client drives the robot over DDS
(loopback, a random domain; the server in a subprocess, a few seconds). What the client
received on ``measured_js`` is in the log, byte for byte the same values at the same stamps;
rosbags reads every message; the CRTK state changes are there."""

from __future__ import annotations

import time

import numpy as np
import pytest

from ros2.client import Client, random_domain, start_server, stop_server
from sheris.ros2 import messages as m

pytest.importorskip("rosbags")
from rosbags.highlevel import AnyReader  # noqa: E402


@pytest.fixture(scope="module")
def served(tmp_path_factory):
    path = tmp_path_factory.mktemp("serve") / "live.mcap"
    domain = random_domain()
    proc = start_server(domain, "--duration", "60", "--force-rate", "100", "--mcap", str(path))
    client = Client(domain)
    try:
        js = client.listen("measured_js", m.JointState)
        client.wait_state("DISABLED", timeout=30)
        client.command("enable")
        client.wait_state("ENABLED", timeout=30, is_busy=False)
        for _ in range(50):  # 0.5 s of a slow roll
            client.send("servo_jv", m.JointState(velocity=[0, 0, 0, 0.02, 0, 0, 0]))
            time.sleep(0.01)
        client.command("disable")
        client.wait_state("DISABLED", timeout=30)  # (generous: the host may be loaded)
        received = list(js.since(0.0))
    finally:
        client.close()
        code = stop_server(proc)  # SIGTERM: a clean stop, the log finished
    assert code == 0, "\n".join(proc.lines)
    return path, received, proc.lines


def test_the_log_holds_what_the_client_received(served):
    path, received, lines = served
    assert any("MCAP log" in line for line in lines)
    with AnyReader([path]) as reader:
        conns = [c for c in reader.connections if c.topic == "/SHER/measured_js"]
        logged = {}
        for c, t, raw in reader.messages(connections=conns):
            msg = reader.deserialize(raw, c.msgtype)
            logged[(msg.header.stamp.sec, msg.header.stamp.nanosec)] = (t, msg)
    assert len(received) > 50 and len(logged) > 50
    matched = 0
    for sample in received:
        key = (sample.header.stamp.sec, sample.header.stamp.nanosec)
        if key in logged:  # (a snapshot the client got but the recorder did not see: none)
            _, msg = logged[key]
            assert list(msg.name) == list(sample.name)
            np.testing.assert_array_equal(msg.position, sample.position)
            np.testing.assert_array_equal(msg.velocity, sample.velocity)
            matched += 1
    assert matched >= 0.9 * len(received)
    times = [t for t, _ in sorted(logged.values(), key=lambda v: v[0])]
    assert times[0] > 0 and np.all(np.diff(times) > 0)  # loop time, 1 ms a cycle, increasing
    assert all(t % 1_000_000 == 0 for t in times)


def test_every_message_deserialises_and_the_states_are_there(served):
    path = served[0]
    topics, states = {}, []
    with AnyReader([path]) as reader:
        for c, _, raw in reader.messages():
            msg = reader.deserialize(raw, c.msgtype)
            topics[c.topic] = topics.get(c.topic, 0) + 1
            if c.topic == "/SHER/operating_state":
                states.append(msg.state)
    for topic in ("/SHER/measured_js", "/SHER/setpoint_js", "/SHER/measured_cp",
                  "/SHER/measured_cf", "/SHER/fbg/measured", "/tool/wrench", "/tf",
                  "/SHER/clearances", "/SHER/sim/measured_cf", "/SHER/status",
                  "/tf_static", "/robot_description", "/joint_states"):
        assert topics.get(topic, 0) > 0, topic
    assert states[:3] == ["DISABLED", "ENABLED", "DISABLED"]


def test_serve_driver_refuses_mcap(cli_error, tmp_path):
    err = cli_error("serve", "--driver", "--mcap", str(tmp_path / "x.mcap"), "--duration", "1",
                    "--nice", "0")
    assert "--mcap" in err and "--driver" in err
