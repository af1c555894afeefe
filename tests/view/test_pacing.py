"""When the view draws: right after a frame the loop published because the view asked for it
(so its drawing runs in the loop's sleep, not in the middle of its work), one frame built per
frame drawn, at the view's rate; and, as a browser sees it, a node whose value did not change
is not sent again."""

from __future__ import annotations

import threading
import time

import numpy as np

from sheris.view.frame import ViewFrame
from sheris.view.server import LiveView

from view_client import Client, wait_for


def _frame(robot, t, q):
    return ViewFrame(t=t, q=q, tip_pose_in_base=robot.forward(q),
                     target_in_eye=np.array([0.0, 0.0, -1e-3]),
                     target_direction=np.array([0.0, 0.0, 1.0]))


def test_each_frame_drawn_is_one_built_when_asked_drawn_at_once(robot):
    from sheris.sim.scripted import start_configuration

    q = start_configuration(robot)
    view = LiveView(robot, "127.0.0.1", 0, rate=30.0).start()
    client = Client(view.port)
    built, drawn, stop = [], [], threading.Event()
    draw = view.draw

    def timed_draw(frame):  # when each frame is drawn, against when it was built
        drawn.append((frame.t, time.perf_counter()))
        draw(frame)

    view.draw = timed_draw

    def loop():  # a 1 kHz loop that builds a frame only when the view wants one
        next_t = time.perf_counter()
        while not stop.is_set():
            if view.wants_frame:
                t = time.perf_counter()
                built.append(t)
                view.publish(_frame(robot, t, q))
            next_t += 1e-3
            time.sleep(max(0.0, next_t - time.perf_counter()))

    th = threading.Thread(target=loop)
    try:
        wait_for(lambda: view.clients() == 1, what="the client")
        th.start()
        time.sleep(2.0)
        stop.set()
        th.join()
    finally:
        stop.set()
        client.close()
        view.stop()
    assert len(drawn) >= 20, f"{len(drawn)} frames drawn in 2 s"
    # one frame built per frame drawn (a frame built after a draw, before the view asks, would
    # be thrown away unseen): the loop's cost is the frames the view shows
    assert len(built) <= len(drawn) + 2, (len(built), len(drawn))
    # each drawn frame was built when the view asked, and drawn as soon as it was published
    # (a loaded host may delay a few: the median says when the view draws)
    delays = [now - t for t, now in drawn]
    assert np.median(delays) < 5e-3, np.percentile(delays, [50, 90])
    assert len({t for t, _ in drawn}) == len(drawn)  # never the same frame twice


def test_an_unchanged_target_is_not_sent_again(robot):
    from sheris.sim.scripted import start_configuration

    q = start_configuration(robot)
    view = LiveView(robot, "127.0.0.1", 0)
    sent = []
    target = view._target
    cls = type(target)
    own = "__setattr__" in cls.__dict__
    try:
        original = cls.__setattr__

        def spy(self, name, value):
            if self is target and name in ("position", "wxyz"):
                sent.append(name)
            original(self, name, value)

        cls.__setattr__ = spy
        try:
            for k in range(5):
                view.draw(_frame(robot, k * 1e-3, q))
                view.updates += 1
        finally:
            if own:
                cls.__setattr__ = original
            else:
                del cls.__setattr__
        assert sent == ["position", "wxyz"]  # the first frame only
        assert np.allclose(np.asarray(target.position), [0.0, 0.0, -1.0])
        view.draw(ViewFrame(t=1.0, q=q, tip_pose_in_base=robot.forward(q),
                            target_in_eye=np.array([1e-3, 0.0, -1e-3]),
                            target_direction=np.array([0.0, 0.0, 1.0])))
        assert np.allclose(np.asarray(target.position), [1.0, 0.0, -1.0])
    finally:
        view.stop()
