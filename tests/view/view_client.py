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


def drag_circle(client: Client, centre_mm, wxyz, stop: threading.Event, *, rate: float = 30.0,
                radius_mm: float = 1.0, turn_hz: float = 0.25) -> None:
    """Drag the gizmo ``/gizmo`` on a circle of ``radius_mm`` in E's x-y plane through
    ``centre_mm`` (a hand on the mouse) at ``rate`` Hz until ``stop``."""
    import math

    t0 = time.perf_counter()
    while not stop.wait(1.0 / rate):
        a = 2.0 * math.pi * turn_hz * (time.perf_counter() - t0)
        p = (centre_mm[0] + radius_mm * (math.cos(a) - 1.0),
             centre_mm[1] + radius_mm * math.sin(a), centre_mm[2])
        client.move_gizmo("/gizmo", p, wxyz)


def main(argv=None) -> int:
    """A browser in its own process (as a real one is: its websocket work is not the view's
    process's): ``python view_client.py PORT`` connects, receives every message and prints
    ``connected``; a line ``X Y Z W QX QY QZ`` on stdin (mm, wxyz) starts dragging the gizmo on
    a 1 mm circle from there at 30 Hz; at EOF on stdin it prints the messages received and
    exits."""
    import sys

    args = sys.argv[1:] if argv is None else argv
    client = Client(int(args[0]))
    stop = threading.Event()
    dragger = None
    print("connected", flush=True)
    line = sys.stdin.readline()
    if line.strip():
        values = [float(x) for x in line.split()]
        dragger = threading.Thread(target=drag_circle, args=(client, values[:3], values[3:],
                                                             stop), daemon=True)
        dragger.start()
        sys.stdin.read()  # until the parent closes it
    stop.set()
    if dragger is not None:
        dragger.join(timeout=5)
    print(client.received, flush=True)
    client.close()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
