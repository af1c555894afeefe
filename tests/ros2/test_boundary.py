"""The hardware boundary end to end over DDS: ``sheris serve --driver`` (the bare simulation as
a joint-level CRTK robot) and ``sheris serve --robot crtk:/SHER_driver`` (the controller on
it) in two processes; the client here commands the controller's node."""

from __future__ import annotations

import time

import numpy as np
import pytest

from sheris.ros2 import messages as m
from sheris.ros2.dds import LATCHED

from .client import Client, random_domain, start_server, stop_server


@pytest.fixture(scope="module")
def pair():
    domain = random_domain()
    driver = start_server(domain, "--driver", "--namespace", "/SHER_driver", "--duration", "200")
    try:
        node = start_server(domain, "--robot", "crtk:/SHER_driver", "--duration", "200")
    except Exception:
        stop_server(driver)
        raise
    yield domain, driver, node
    stop_server(node)
    stop_server(driver)


def test_the_controller_drives_the_remote_robot(pair):
    domain, driver, node = pair
    c = Client(domain)
    try:
        remote = c.listen("/SHER_driver/measured_js", m.JointState)
        driver_state = c.listen("/SHER_driver/operating_state", m.OperatingState, LATCHED)
        c.wait_state("DISABLED")
        c.wait(lambda: driver_state.latest() and driver_state.latest().state == "ENABLED")
        q0 = np.array(c.wait(lambda: remote.latest()).position)
        c.command("enable")
        c.wait_state("ENABLED")
        c.writer("servo_jv", m.JointState)  # matched before the timed stream
        # The writer's match is not the reader's: on a loaded host the node may discover this
        # writer seconds later, and drops (VOLATILE) what came before. Stream until the joint
        # moves (up to 20 s), then 0.5 s more.
        command = m.JointState(velocity=[0.0] * 5 + [0.2, 0.0])
        t_end = time.perf_counter() + 20.0
        moving = None
        while time.perf_counter() < t_end:
            c.send("servo_jv", command)
            time.sleep(0.005)
            js = remote.latest()
            if moving is None and js is not None and js.velocity[5] > 0.1:
                moving = time.perf_counter()
            if moving is not None and time.perf_counter() - moving > 0.5:
                break
        assert moving is not None, "the remote robot never moved"
        c.send("servo_jv", m.JointState(velocity=[0.0] * 7))
        q_node = c.settled()
        q_robot = np.array(remote.latest().position)
        # the remote robot moved (the command went node -> servo_jv -> driver) and the node
        # reports the remote robot's joints
        assert q_robot[5] - q0[5] > 0.03
        assert np.abs(q_node - q_robot).max() < 5e-3
        # the robot goes away: the node faults and stops
        t1 = time.perf_counter()
        driver.terminate()
        driver.wait(20)
        c.wait_state("FAULT", timeout=10)
        assert "remote robot /SHER_driver" in c.wait_line("error", t1, "fault")
    finally:
        c.close()
