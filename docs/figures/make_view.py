"""Draws view.png: the live web view in headless Chromium after the target gizmo has been
dragged along an arc (the tip followed it, leaving its trail).

    .venv/bin/python docs/figures/make_view.py      (needs Debian's chromium)
"""

from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from sheris import Robot
from sheris.teleop import TeleopSession
from sheris.view import GizmoDevice, from_session
from sheris.view.browser import screenshot
from sheris.view.loops import watch_session
from sheris.view.server import COMMANDS, LiveView

robot = Robot.reference()
session = TeleopSession(robot)
gizmo = GizmoDevice(session.teleop_config)
view = LiveView(robot, "127.0.0.1", 0, controls=COMMANDS, gizmo=gizmo).start()
try:
    watch_session(session, view, gizmo)
    view.commands.append("enable")  # as the panel's button does
    session.advance(())
    p0, R0 = gizmo.pose()
    for k in range(1, 2601):  # 2.6 s of dragging, as a browser would send it
        a = 2.0 * np.pi * k / 2600
        R = Rotation.from_rotvec([0.15 * np.sin(a), 0.1, 0.0]).as_matrix() @ R0
        gizmo.set_pose(p0 + 1.5e-3 * np.array([np.cos(a) - 1.0, np.sin(a), -0.3 * np.sin(a / 2)]),
                       Rotation.from_matrix(R).as_quat(scalar_first=True))
        session.advance((gizmo.sample(session.sim.time),))
    view.publish(from_session(session))  # the latest cycle (no browser watched the drag)
    view.snap_gizmo(*gizmo.pose())
    screenshot(view.url, Path(__file__).with_name("view.png"), size=(1100, 720), settle=4.0,
               ready=lambda: view.updates > 0)
finally:
    view.stop()
