"""The live view in a real browser: headless Chromium (Debian's ``chromium``, software WebGL
through SwiftShader) loads the page from a server on 127.0.0.1 and the screenshot shows the
scene: the eye's region is drawn (the retina's colour), not the blank page."""

from __future__ import annotations

import numpy as np
import pytest

from sheris.view.browser import find_chromium, screenshot

pytestmark = [pytest.mark.slow,  # a browser rendering in software: ~15 s on 2 cores
              pytest.mark.skipif(find_chromium() is None, reason="needs Debian's chromium "
                                 "(the CI installs it: apt-get install chromium)")]


def test_the_page_shows_the_eye(robot, tmp_path):
    import imageio.v3 as iio

    from sheris.teleop import TeleopSession
    from sheris.view import from_session
    from sheris.view.server import COLOURS, LiveView

    view = LiveView(robot, "127.0.0.1", 0).start()
    try:
        session = TeleopSession(robot)
        session.advance(())
        view.publish(from_session(session))
        path = screenshot(view.url, tmp_path / "view.png", size=(640, 480), settle=1.0,
                          ready=lambda: view.updates > 0)
        image = iio.imread(path)[..., :3]
    finally:
        view.stop()
    assert image.shape[:2] == (480, 640)
    background = image[470, 320].astype(int)  # the bottom middle: below the eye, blank
    # The orbit camera aims at the eye centre, the middle of the canvas; the panel covers
    # the right. The eye's left half must be drawn: not the background, much of it retina.
    region = image[180:320, 230:300].astype(int)
    drawn = np.abs(region - background).sum(axis=-1) > 40
    assert drawn.mean() > 0.5, f"only {drawn.mean():.0%} of the eye's region is drawn"
    retina = np.array(COLOURS["retina"])
    reddish = (region[..., 0] > region[..., 2] + 40) & (region[..., 0] > 120)
    assert reddish.mean() > 0.2, f"the retina ({retina}) covers {reddish.mean():.0%} only"
    # and the test is not fooled by a page of one colour: the bottom left is blank too
    assert np.abs(image[470, 150].astype(int) - background).sum() < 40
