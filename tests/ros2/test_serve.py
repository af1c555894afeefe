"""``sheris serve`` through real DDS on loopback: the server in a subprocess, the client here.

One server for the module (starting one costs seconds); each test brings it to the state it
needs. The last test stops it with SIGTERM.
"""

from __future__ import annotations

import math
import signal
import time

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from sheris import Robot
from sheris.control import ControllerConfig
from sheris.ros2 import messages as m
from sheris.ros2.dds import DEFAULT, LATCHED

from .client import Client, random_domain, start_server, stop_server

JOINTS = ["sher_x", "sher_y", "sher_z", "sher_roll", "sher_tilt", "snake_yaw", "snake_pitch"]


@pytest.fixture(scope="module")
def robot():
    return Robot.reference()


@pytest.fixture(scope="module")
def server():
    domain = random_domain()
    # The force estimate at 100 Hz: the tests share 2 cores with other work, and the loop
    # must keep real time for the watchdog to stay quiet (benchmarks/ros2.py runs the default).
    proc = start_server(domain, "--duration", "300", "--rate", "measured_cp=200",
                        "--force-rate", "100")
    yield domain, proc
    stop_server(proc)


@pytest.fixture(scope="module")
def client(server):
    c = Client(server[0])
    c.wait_state("DISABLED")
    yield c
    c.close()


def enabled(client):
    client.command("enable")
    client.wait_state("ENABLED", is_busy=False)
    client.send("hold", m.Empty())
    time.sleep(0.05)


def rcm_error(robot, q) -> float:
    return float(np.linalg.norm(robot.rcm_error_vector(q)[0]))


def test_the_graph_shows_exactly_the_topics_and_types(server, client):
    from cyclonedds.builtin import (BuiltinDataReader, BuiltinTopicDcpsPublication,
                                    BuiltinTopicDcpsSubscription)

    ours = client.node.participant.guid
    found = {}
    for kind, topic in (("pub", BuiltinTopicDcpsPublication), ("sub", BuiltinTopicDcpsSubscription)):
        reader = BuiltinDataReader(client.node.participant, topic)
        time.sleep(0.5)
        found[kind] = {(s.topic_name, s.type_name) for s in reader.take(500)
                       if s.participant_key != ours}
    js, pose, twist, wrench = ("sensor_msgs::msg::dds_::JointState_",
                               "geometry_msgs::msg::dds_::PoseStamped_",
                               "geometry_msgs::msg::dds_::TwistStamped_",
                               "geometry_msgs::msg::dds_::WrenchStamped_")
    string = "std_msgs::msg::dds_::String_"
    assert found["pub"] == {
        ("rt/SHER/measured_js", js), ("rt/SHER/setpoint_js", js), ("rt/SHER/measured_cp", pose),
        ("rt/SHER/measured_cv", twist), ("rt/SHER/measured_cf", wrench),
        ("rt/SHER/sclera/measured_cf", wrench), ("rt/SHER/handle/measured_cf", wrench),
        ("rt/SHER/fbg/measured", "std_msgs::msg::dds_::Float64MultiArray_"),
        ("rt/SHER/operating_state", "crtk_msgs::msg::dds_::OperatingState_"),
        ("rt/SHER/error", string), ("rt/SHER/warning", string), ("rt/SHER/status", string),
        ("rt/joint_states", js), ("rt/tool/wrench", wrench)}
    assert found["sub"] == {
        ("rt/SHER/state_command", "crtk_msgs::msg::dds_::StringStamped_"),
        ("rt/SHER/servo_jv", js), ("rt/SHER/servo_jp", js), ("rt/SHER/servo_cp", pose),
        ("rt/SHER/servo_cv", twist), ("rt/SHER/move_jp", js), ("rt/SHER/move_cp", pose),
        ("rt/SHER/hold", "std_msgs::msg::dds_::Empty_"),
        ("rt/velocity_controller/commands", "std_msgs::msg::dds_::Float64MultiArray_")}


def test_commands_are_refused_while_disabled(client):
    client.command("disable")
    client.wait_state("DISABLED")
    q0 = client.q()
    t0 = time.perf_counter()
    for _ in range(5):
        client.send("servo_jv", m.JointState(name=JOINTS, velocity=[0.0] * 5 + [0.3, 0.0]))
        time.sleep(0.01)
    assert "refused while DISABLED" in client.wait_line("error", t0, "servo_jv")
    time.sleep(0.1)
    assert np.abs(client.q() - q0).max() < 1e-6


def stream(client, topic, msg, duration, period=0.005):
    """Send ``msg`` every ``period`` for ``duration`` s, then a zero velocity; the stream's
    length (s) and whether the server's watchdog interrupted it (a stall of this loaded
    machine, which makes the run say nothing about the commanded amount)."""
    t0 = time.perf_counter()
    while time.perf_counter() - t0 < duration:
        client.send(topic, msg)
        time.sleep(period)
    client.send(topic, m.JointState(velocity=[0.0] * 7))
    t1 = time.perf_counter()
    q = client.settled()
    status = client.recorders["status"]
    with status.lock:  # a trip before the stream's end (after it, the watchdog is right)
        tripped = any(t0 <= t <= t1 and "watchdog" in s.data for t, s in status.samples)
    return t1 - t0, q, tripped


def test_servo_jv_moves_the_joints_by_the_commanded_amount(robot, client, server):
    v = 0.2  # rad/s on snake_yaw: on the RCM whatever the rest does
    for attempt in range(5):
        enabled(client)
        q0 = client.settled()
        length, q, interrupted = stream(client, "servo_jv", m.JointState(
            name=JOINTS, velocity=[0.0] * 5 + [v, 0.0]), 0.4)
        dq = q - q0
        if not interrupted:
            break
    assert not interrupted, "the servo stream was interrupted by stalls five times"
    assert dq[5] == pytest.approx(v * length, rel=0.1), (server[1].lines[-20:], client.lines("error", 0),
                                                        client.lines("status", 0))
    assert np.abs(np.delete(dq, 5)).max() < 0.02 * v * length + 2e-5
    # the names may come in any order, or not at all (the robot's order)
    order = [6, 5, 4, 3, 2, 1, 0]
    q1 = client.settled()
    _, q, _ = stream(client, "servo_jv", m.JointState(
        name=[JOINTS[i] for i in order], velocity=[-0.2, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]), 0.2)
    assert q[6] - q1[6] < -0.01


def test_servo_cp_reaches_the_target_with_the_rcm_held(robot, client):
    enabled(client)
    q0 = client.q()
    pose = robot.forward(q0)
    centre = robot.eye.centre_in_base
    goal = pose[:3, 3] - centre + np.array([1e-3, -0.5e-3, -1e-3])
    quat = Rotation.from_matrix(pose[:3, :3]).as_quat()
    msg = m.PoseStamped(m.Header(frame_id="eye"), m.Pose(m.Point(*goal), m.Quaternion(*quat)))
    t0 = time.perf_counter()
    reached = None
    while time.perf_counter() - t0 < 20.0:  # (the simulation may run slow on a loaded host)
        client.send("servo_cp", msg)
        cp = client.recorders["measured_cp"].latest()
        p = np.array([cp.pose.position.x, cp.pose.position.y, cp.pose.position.z])
        if np.linalg.norm(p - goal) < 2e-5:
            reached = time.perf_counter() - t0
            break
        time.sleep(0.01)
    assert reached is not None, f"tip at {p}, goal {goal}"
    tol = ControllerConfig().rcm_tolerance
    joints = [np.array(s.position) for s in client.recorders["measured_js"].since(t0)]
    assert max(rcm_error(robot, q) for q in joints) < tol


def test_move_jp_reaches_the_goal_busy_while_moving(robot, client):
    enabled(client)
    q0 = client.q()
    goal = q0.copy()
    goal[5] += 0.15
    goal[6] -= 0.1
    t0 = time.perf_counter()
    client.send("move_jp", m.JointState(name=JOINTS, position=goal.tolist()))
    busy = client.wait(lambda: [s for s in client.recorders["operating_state"].since(t0)
                                if s.is_busy], timeout=30)
    assert busy[0].state == "ENABLED"
    client.wait_state("ENABLED", timeout=30, is_busy=False)
    time.sleep(0.2)
    assert np.abs(client.q() - goal).max() < 2e-3
    assert "move_jp: reached" in client.wait_line("status", t0, "reached")


def test_the_watchdog_holds_a_silent_servo_stream(client):
    enabled(client)
    t0 = time.perf_counter()
    for _ in range(10):
        client.send("servo_jv", m.JointState(velocity=[0.0] * 5 + [0.2, 0.0]))
        time.sleep(0.01)
    t_last = time.perf_counter()
    line = client.wait_line("status", t0, "watchdog", timeout=2.0)
    assert "50 ms" in line
    time.sleep(0.3)
    q1 = client.q()
    time.sleep(0.2)
    assert abs(client.q()[5] - q1[5]) < 2e-3  # holding: no longer integrating the command
    assert time.perf_counter() - t_last > 0.05


BAD = [
    ("servo_jv", m.JointState(name=JOINTS[:-1] + ["elbow"], velocity=[0.0] * 7),
     "unknown joint name 'elbow'"),
    ("servo_jv", m.JointState(velocity=[0.0] * 3), "expected 7 velocity values (got 3)"),
    ("servo_jv", m.JointState(velocity=[0.0, math.nan] + [0.0] * 5),
     "velocity[1] (sher_y) is not finite"),
    ("servo_jv", m.JointState(velocity=[0.5] + [0.0] * 6), "velocity[0] (sher_x) beyond the speed"),
    ("servo_jp", m.JointState(position=[0.0] * 6 + [2.0]), "position[6] (snake_pitch) outside"),
    ("servo_cp", m.PoseStamped(m.Header(frame_id="base")), "unknown frame 'base'"),
    ("servo_cp", m.PoseStamped(m.Header(frame_id="eye"), m.Pose(orientation=m.Quaternion(w=2.0))),
     "not a unit quaternion"),
    ("servo_cp", m.PoseStamped(m.Header(frame_id="eye"), m.Pose(m.Point(0.0, 0.0, 0.05))),
     "outside the eye"),
    ("servo_cv", m.TwistStamped(m.Header(frame_id="eye"), m.Twist(m.Vector3(0.1))),
     "twist.linear speed"),
    ("servo_cv", m.TwistStamped(m.Header(frame_id="eye"),
                                m.Twist(angular=m.Vector3(math.inf))), "twist.angular[0]"),
    ("move_jp", m.JointState(position=[0.0] * 8), "expected 7 position values (got 8)"),
    ("move_cp", m.PoseStamped(m.Header(frame_id="")), "unknown frame ''"),
    ("state_command", m.StringStamped(string="fly"), "unknown state command 'fly'"),
    ("/velocity_controller/commands", m.Float64MultiArray(data=[0.0] * 6),
     "expected 7 data values (got 6)"),
]


def test_every_bad_message_is_refused_and_never_applied(client):
    enabled(client)
    time.sleep(0.2)
    q0 = client.q()
    t0 = time.perf_counter()
    for topic, msg, _ in BAD:
        qos = LATCHED if topic == "state_command" else DEFAULT
        client.send(topic, msg, qos)
    client.wait(lambda: len(client.lines("error", t0)) >= len(BAD), timeout=5.0)
    errors = client.lines("error", t0)
    for topic, _, text in BAD:
        assert any(e.startswith(f"/SHER/{topic}: " if not topic.startswith("/") else
                                f"{topic}: ") and text in e for e in errors), (topic, text, errors)
    time.sleep(0.2)
    assert client.state().state == "ENABLED"
    assert np.abs(client.q() - q0).max() < 5e-5


def test_pause_refuses_commands_and_resume_restores(client):
    enabled(client)
    t0 = time.perf_counter()
    client.command("pause")
    client.wait_state("PAUSED")
    client.send("servo_jv", m.JointState(velocity=[0.0] * 7))
    assert "refused while PAUSED" in client.wait_line("error", t0, "servo_jv")
    client.command("resume")
    client.wait_state("ENABLED")
    client.command("resume")
    assert "cannot resume while ENABLED" in client.wait_line("error", t0, "cannot resume")


def test_unhome_refuses_until_home(robot, client):
    enabled(client)
    t0 = time.perf_counter()
    client.command("unhome")
    client.wait_state("ENABLED", is_homed=False)
    client.send("servo_jv", m.JointState(velocity=[0.0] * 7))
    assert "not homed" in client.wait_line("error", t0, "servo_jv")
    client.command("home")
    client.wait_state("ENABLED", timeout=30, is_homed=True, is_busy=False)
    from sheris.ros2.robot import home_configuration
    assert np.abs(client.q() - home_configuration(robot)).max() < 2e-3


def test_the_handle_sensor_reading_is_published(client):
    """No hand holds the server's handle: its reading is the sensor's bias plus its noise."""
    from sheris import Robot
    from sheris.sim.handle import HandleSensorParams

    p = HandleSensorParams.from_robot(Robot.reference())
    rec = client.listen("handle/measured_cf", m.WrenchStamped)
    client.wait(lambda: len(rec.since(0.0)) >= 20, timeout=10.0)
    msgs = rec.since(0.0)
    force = np.array([[x.wrench.force.x, x.wrench.force.y, x.wrench.force.z] for x in msgs])
    assert msgs[-1].header.frame_id == "handle"
    assert np.all(np.abs(force - p.force_bias) < 6 * p.force_noise_std)


def test_sigterm_shuts_down_cleanly(server, client):
    domain, proc = server
    proc.send_signal(signal.SIGTERM)
    assert proc.wait(20) == 0
    time.sleep(0.2)
    assert any("stopped cleanly" in line for line in proc.lines), proc.lines
    assert client.state().state == "DISABLED"  # its last word: the robot is disabled
