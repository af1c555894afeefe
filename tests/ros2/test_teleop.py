"""Teleoperation over ROS 2: simulated device drivers (this process) stream to ``sheris serve
--teleop ...`` (a subprocess); the tip follows, force feedback comes back."""

from __future__ import annotations

import time

import numpy as np
import pytest

from sheris.ros2 import messages as m

from .client import Client, random_domain, start_server, stop_server


def tip(client) -> np.ndarray:
    cp = client.wait(lambda: client.recorders["measured_cp"].latest())
    return np.array([cp.pose.position.x, cp.pose.position.y, cp.pose.position.z])


@pytest.fixture()
def served(request):
    domain = random_domain()
    proc = start_server(domain, "--duration", "120", "--force-rate", "100", *request.param)
    c = Client(domain)
    yield c
    c.close()
    stop_server(proc)


@pytest.mark.parametrize("served", [("--teleop", "omni")], indirect=True)
def test_an_omni_stream_moves_the_tip_and_gets_force_feedback(served):
    c = served
    feedback = c.listen("/phantom/force_feedback", m.OmniFeedback)
    c.command("enable")
    c.wait_state("ENABLED")
    c.writer("/phantom/button", m.OmniButtonEvent)  # matched before the timed stream
    c.writer("/phantom/pose", m.PoseStamped)
    start = tip(c)
    t0 = time.perf_counter()
    button = m.OmniButtonEvent(0, 0)
    # Ramp the stylus 5 mm in 1 s, then hold it there until the tip settles: a loaded CI host
    # runs the server slower than real time, so the tip may still be on its way at 1.5 s.
    settled, last, last_change = False, None, t0
    while time.perf_counter() - t0 < 8.0:
        now = time.perf_counter()
        s = min(now - t0, 1.0)
        c.send("/phantom/button", button)
        c.send("/phantom/pose", m.PoseStamped(m.Header(frame_id="phantom"),
                                              m.Pose(m.Point(0.005 * s, 0.0, 0.0))))
        time.sleep(0.002)
        x = tip(c)[0]
        if last is None or abs(x - last) > 2e-6:
            last, last_change = x, now
        elif s >= 1.0 and now - last_change > 0.3:
            settled = True
            break
    assert settled, "the tip did not settle within 8 s"
    moved = tip(c) - start
    # device x -> eye x, 1:10: 5 mm of stylus -> 0.5 mm of tip; a loaded host can starve the
    # server's loop past the 50 ms watchdog, which holds and re-anchors (saying so): the
    # stylus motion during the hold is then not the tip's
    dropouts = [x for x in c.lines("status", t0) if "teleop: no device sample" in x]
    if dropouts:
        assert 0.0 < moved[0] <= 6.5e-4, (moved, dropouts)
    else:
        assert moved[0] == pytest.approx(5e-4, abs=1.5e-4), moved
    assert np.abs(moved[1:]).max() < 1.5e-4
    got = feedback.since(t0)
    assert len(got) > 100
    assert all(np.isfinite([f.force.x, f.force.y, f.force.z]).all() for f in got)
    # the clutch: stylus motion with the grey button held does not move the tip
    held = tip(c)
    t1 = time.perf_counter()
    while time.perf_counter() - t1 < 0.5:
        s = time.perf_counter() - t1
        c.send("/phantom/button", m.OmniButtonEvent(1, 0))
        c.send("/phantom/pose", m.PoseStamped(m.Header(), m.Pose(m.Point(0.005 + 0.01 * s))))
        time.sleep(0.002)
    assert np.abs(tip(c) - held).max() < 5e-5


@pytest.mark.parametrize("served", [("--teleop", "joy", "--joy-map", "x=0,y=1,z=2,deadman=5")],
                         indirect=True)
def test_a_joy_stream_moves_the_tip_while_the_deadman_is_held(served):
    c = served
    c.command("enable")
    c.wait_state("ENABLED")
    c.writer("/joy", m.Joy)
    start = tip(c)
    for deadman, dt in ((0, 0.4), (1, 1.0)):
        t0 = time.perf_counter()
        while time.perf_counter() - t0 < dt:
            c.send("/joy", m.Joy(axes=[1.0, 0.0, 0.0, 0.0], buttons=[0] * 5 + [deadman]))
            time.sleep(0.01)
        if not deadman:
            assert np.abs(tip(c) - start).max() < 5e-5  # no deadman: no motion
    time.sleep(0.3)
    moved = tip(c) - start
    # full stick right: 20 mm/s of stylus, 2 mm/s of tip for ~1 s when the loop keeps real
    # time; the simulation may lag on a loaded host (the input stops, the robot holds there)
    assert moved[0] > 1e-4
    assert np.abs(moved[1:]).max() < 0.3 * moved[0]
