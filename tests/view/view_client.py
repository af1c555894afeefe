"""A browser stand-in for the live view's tests: viser's websocket protocol, as a page speaks it
(connect, receive the scene, send a gizmo's pose)."""

from __future__ import annotations

import threading
import time

import viser


class Client:
    """A viser client over a real websocket on 127.0.0.1 (closed by :meth:`close`)."""

    def __init__(self, port: int):
        from websockets.sync.client import connect

        self.ws = connect(f"ws://127.0.0.1:{port}", subprotocols=[f"viser-v{viser.__version__}"],
                          max_size=None, open_timeout=10)
        self.received = 0
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()
        from viser import _messages

        # a page reports its camera first; the server counts it as a client from then on
        self.send(_messages.ViewerCameraMessage(
            wxyz=(1.0, 0.0, 0.0, 0.0), position=(0.0, 0.0, 60.0), fov=1.0, near=0.01,
            far=1000.0, image_height=480, image_width=640, look_at=(0.0, 0.0, 0.0),
            up_direction=(0.0, 0.0, 1.0)))

    def _read(self) -> None:
        try:
            for _ in self.ws:
                self.received += 1
        except Exception:  # closed
            pass

    def send(self, message) -> None:
        import msgspec

        self.ws.send(msgspec.msgpack.encode(message.as_serializable_dict()))

    def move_gizmo(self, name: str, position_mm, wxyz) -> None:
        """What the page sends while the user drags a transform control."""
        from viser import _messages

        self.send(_messages.TransformControlsUpdateMessage(
            name=name, wxyz=tuple(map(float, wxyz)), position=tuple(map(float, position_mm))))

    def close(self) -> None:
        self.ws.close()
        self._reader.join(timeout=5)


def wait_for(condition, timeout: float = 10.0, what: str = "condition") -> None:
    t_end = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > t_end:
            raise AssertionError(f"timed out waiting for {what}")
        time.sleep(0.01)
