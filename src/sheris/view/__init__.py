"""The live 3-D web view (viser): the robot in the eye, its clearances and forces, a status
panel and a target gizmo that teleoperates the robot from a browser; replay of saved runs.

``LiveView(robot, host, port)`` serves it (bound to 127.0.0.1 unless told otherwise); a loop
calls ``view.publish(ViewFrame)`` each cycle. See docs/viewing.md.
"""

from .address import DEFAULT_HOST, parse_address
from .frame import ViewFrame, from_loop, from_node, from_recording, from_session
from .gizmo import GizmoDevice
from .scene import EyeScene, ToolPose

__all__ = ["DEFAULT_HOST", "EyeScene", "GizmoDevice", "LiveView", "ToolPose", "ViewFrame",
           "from_loop", "from_node", "from_recording", "from_session", "parse_address"]


def __getattr__(name):  # viser is imported only when a view is opened
    if name == "LiveView":
        from .server import LiveView
        return LiveView
    raise AttributeError(name)
