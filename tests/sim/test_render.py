"""Headless frames show the eye and the tool where they are; PNG and MP4 files."""

from __future__ import annotations

import imageio.v2 as imageio
import mujoco
import numpy as np
import pytest

from sheris.sim import Simulation
from sheris.sim.mjcf import TRANSLUCENT_GROUP
from sheris.sim.render import CAMERAS, SceneRenderer, VideoWriter, save_png

W, H = 200, 150
EYE_GEOMS = ("retina", "light_pipe", "instrument_trocar_hub", "light_pipe_trocar_hub")


@pytest.fixture(scope="module")
def scene(robot, q_start):
    sim = Simulation(robot)
    q = q_start.copy()
    q[5:7] = (0.4, -0.3)  # a visibly bent snake
    sim.reset(q)
    with SceneRenderer(sim, W, H) as renderer:
        frames = {c: renderer.frame(c) for c in CAMERAS}
        views = renderer.views()
    # Segmentation (which geom each pixel shows), as the oracle of what the frames contain;
    # it draws everything opaque, so the see-through sclera and lens are left out.
    seg_renderer = mujoco.Renderer(sim.model, height=H, width=W)
    seg_renderer.enable_segmentation_rendering()
    option = mujoco.MjvOption()
    option.geomgroup[TRANSLUCENT_GROUP] = 0
    segs = {}
    for c in CAMERAS:
        seg_renderer.update_scene(sim.data, camera=c, scene_option=option)
        segs[c] = seg_renderer.render()[..., 0].copy()
    seg_renderer.close()
    return sim, frames, views, segs


def _mask(sim, seg, names):
    ids = [sim.model.geom(n).id for n in names]
    return np.isin(seg, ids)


def _tool_geoms(sim):
    m = sim.model
    return [m.geom(i).name for i in range(m.ngeom)
            if m.geom(i).name in ("shaft", "tip") or m.geom(i).name.startswith("snake_")]


@pytest.mark.parametrize("camera", CAMERAS)
def test_frame_shows_the_eye_and_the_tool(scene, camera):
    sim, frames, _, segs = scene
    image, seg = frames[camera], segs[camera]
    assert image.shape == (H, W, 3) and image.dtype == np.uint8
    assert image.std() > 20  # not blank
    eye = _mask(sim, seg, EYE_GEOMS)
    tool = _mask(sim, seg, _tool_geoms(sim))
    assert eye.mean() > 0.1          # the eye fills a good part of the view
    assert tool.sum() > 100          # the instrument is seen, though thin
    # The pixels are what the scene says: the fundus reddish, the steel shaft grey.
    retina = _mask(sim, seg, ["retina"]) & ~tool
    r, g, b = (image[retina][:, k].astype(float).mean() for k in range(3))
    assert r > g + 30 and r > b + 30
    shaft = _mask(sim, seg, ["shaft"])
    assert shaft.sum() > 20
    s = image[shaft].astype(float).mean(axis=0)
    assert np.ptp(s) < 40 and s.mean() > 60
    background = seg == -1
    assert image[background].mean() < 10


def test_microscope_sees_the_snake_inside_the_eye(scene):
    """From above, the bent snake and tip are within the eye's disc, near its centre."""
    sim, _, _, segs = scene
    seg = segs["microscope"]
    snake = _mask(sim, seg, [n for n in _tool_geoms(sim) if n != "shaft"])
    assert snake.sum() > 5
    rows, cols = np.nonzero(_mask(sim, seg, ["retina"]) | snake)
    centre = np.array([rows.mean(), cols.mean()])
    radius = 0.5 * (np.ptp(rows) + np.ptp(cols)) / 2
    tip_rows, tip_cols = np.nonzero(snake)
    distance = np.hypot(tip_rows - centre[0], tip_cols - centre[1])
    assert distance.max() < 0.6 * radius


def test_views_put_both_cameras_side_by_side(scene):
    _, frames, views, _ = scene
    assert views.shape == (H, 2 * W, 3)
    np.testing.assert_array_equal(views[:, :W], frames["microscope"])
    np.testing.assert_array_equal(views[:, W:], frames["side"])


def test_png_and_mp4(scene, tmp_path):
    _, frames, views, _ = scene
    png = save_png(tmp_path / "frame.png", frames["microscope"])
    np.testing.assert_array_equal(imageio.imread(png), frames["microscope"])
    with VideoWriter(tmp_path / "clip.mp4", fps=10) as video:
        for k in range(6):
            video.add(np.roll(views, 5 * k, axis=1))
    assert video.frames == 6
    back = imageio.mimread(tmp_path / "clip.mp4")
    assert len(back) == 6 and back[0].shape == views.shape
    assert np.abs(back[0].astype(float) - views).mean() < 8  # lossy, but the same picture


def test_bad_render_arguments(scene, tmp_path):
    sim = scene[0]
    with pytest.raises(ValueError, match="width"):
        SceneRenderer(sim, 4, 100)
    with pytest.raises(ValueError, match="height"):
        SceneRenderer(sim, 100, 2000)
    with SceneRenderer(sim, 32, 32) as r, pytest.raises(ValueError, match="camera"):
        r.frame("top")
    with pytest.raises(ValueError, match="path"):
        VideoWriter(tmp_path / "clip.avi")
    with pytest.raises(ValueError, match="fps"):
        VideoWriter(tmp_path / "clip.mp4", fps=0)
