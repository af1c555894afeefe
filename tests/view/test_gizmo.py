"""The target gizmo as a teleoperation device: its samples map back onto its pose through the
real mapping, and a pose sent as the browser sends it moves the simulated tip there; a closed
browser is a silent device (the watchdog holds)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from scipy.spatial.transform import Rotation

from sheris.teleop import TeleopConfig, TeleopMapping
from sheris.view import GizmoDevice

from view_client import Client, wait_for


def _pose(p_in_eye, R, centre):
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, np.asarray(centre) + p_in_eye
    return T


@settings(max_examples=5, deadline=None)
@given(rpy=st.tuples(*[st.floats(-math.pi, math.pi)] * 3),
       scale=st.floats(0.05, 1.0),
       move=st.tuples(*[st.floats(-1e-3, 1e-3)] * 3),
       turn=st.tuples(*[st.floats(-0.2, 0.2)] * 3))
def test_the_mapping_takes_the_gizmo_pose_as_the_target(robot, rpy, scale, move, turn):
    """Oracle: whatever the device frame and scale, the mapping (anchored with the gizmo on
    the tip) targets the gizmo's position and z axis once its filter and slew settle."""
    config = TeleopConfig(device_rpy=rpy, scale=scale, max_target_speed=1.0,
                          max_target_angular_speed=50.0, filter_min_cutoff=20.0)
    eye = robot.eye
    tip = _pose(np.array([0.0, 0.0, -0.009]), Rotation.from_rotvec([0.1, -0.2, 0]).as_matrix()
                @ np.diag([1.0, -1.0, -1.0]), eye.centre_in_base)
    gizmo = GizmoDevice(config)
    gizmo.engage(tip, eye.centre_in_base)
    mapping = TeleopMapping(config, eye)
    mapping.update(gizmo.sample(0.0))
    mapping.target(0.0, tip)
    p, R = gizmo.pose()
    R_new = Rotation.from_rotvec(turn).as_matrix() @ R
    gizmo.set_pose(p + np.array(move), Rotation.from_matrix(R_new).as_quat(scalar_first=True))
    target = None
    for k in range(1, 401):  # 0.4 s at 1 kHz: the (20 Hz) 1-euro filter settles
        t = k * 1e-3
        mapping.update(gizmo.sample(t))
        target = mapping.target(t, tip)
    assert np.allclose(target.position_in_eye, p + np.array(move), atol=2e-6)
    assert np.degrees(math.acos(min(1.0, float(target.direction_in_eye @ R_new[:, 2])))) < 0.1


def test_no_sample_until_engaged_or_without_a_browser():
    gizmo = GizmoDevice()
    assert gizmo.sample(0.0) is None
    gizmo.engage(np.eye(4), np.zeros(3))
    assert gizmo.sample(0.0) is not None
    gizmo.connected = False
    assert gizmo.sample(0.0) is None


@pytest.mark.parametrize("position, wxyz", [((np.nan, 0, 0), (1, 0, 0, 0)),
                                            ((0, 0, 0), (0, 0, 0, 0)),
                                            ((0, 0), (1, 0, 0, 0)),
                                            ((0, 0, 0), (np.inf, 0, 0, 0))])
def test_a_bad_pose_from_the_browser_is_ignored(position, wxyz):
    gizmo = GizmoDevice()
    gizmo.set_pose((0.001, 0.002, 0.003), (1, 0, 0, 0))
    gizmo.set_pose(position, wxyz)
    assert np.allclose(gizmo.pose()[0], (0.001, 0.002, 0.003)) and gizmo.moves == 1


def test_the_simulated_tip_follows_the_gizmo_moved_as_a_browser_does(robot):
    from sheris.teleop import TeleopSession
    from sheris.view.loops import watch_session
    from sheris.view.server import COMMANDS, LiveView

    session = TeleopSession(robot, force_every=100)
    gizmo = GizmoDevice(session.teleop_config)
    view = LiveView(robot, "127.0.0.1", 0, controls=COMMANDS, gizmo=gizmo).start()
    client = None
    try:
        watch_session(session, view, gizmo)
        client = Client(view.port)
        wait_for(lambda: view.clients() == 1, what="the client")
        assert gizmo.connected
        view.commands.append("enable")  # the panel's button
        session.advance(())
        assert gizmo.engaged
        centre = robot.eye.centre_in_base
        start = session.sim.state().tip_pose
        wait_for(lambda: view._gizmo.visible, what="the gizmo on the tip")
        assert np.allclose(np.asarray(view._gizmo.position) / 1e3, start[:3, 3] - centre,
                           atol=1e-9)
        goal = start[:3, 3] - centre + np.array([1.0e-3, -0.5e-3, 0.3e-3])
        R_goal = Rotation.from_rotvec([0.12, 0.0, 0.0]).as_matrix() @ start[:3, :3]
        client.move_gizmo("/gizmo", goal * 1e3, Rotation.from_matrix(R_goal).as_quat(
            scalar_first=True))
        wait_for(lambda: gizmo.moves >= 1, what="the gizmo's update")
        for _ in range(2000):  # 2 s: the target slews at 3 mm/s, then the filter settles
            session.advance((gizmo.sample(session.sim.time),))
        tip = session.sim.state().tip_pose
        assert not session.holding and session.mapping.watchdog_trips == 0
        assert np.linalg.norm(tip[:3, 3] - centre - goal) < 20e-6
        assert math.degrees(math.acos(min(1.0, float(tip[:3, 2] @ R_goal[:, 2])))) < 0.5
        wait_for(lambda: view.updates > 0, what="a drawn frame")
        client.close()
        client = None
        wait_for(lambda: not gizmo.connected, what="the disconnect")
        for _ in range(200):  # a closed tab sends nothing: the 50 ms watchdog holds
            session.advance((gizmo.sample(session.sim.time),) if gizmo.sample(0.0) else ())
        assert session.holding and session.mapping.watchdog_trips == 1
        view.commands.append("hold")
        session.advance(())
        assert session.hold_requested
    finally:
        if client is not None:
            client.close()
        view.stop()
