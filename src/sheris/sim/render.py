"""Headless frames of the scene: a microscope-like camera above the eye and a side view.

Offscreen OpenGL through ``MUJOCO_GL`` (EGL on the CPU's Mesa here, OSMesa as the fallback;
``sheris.sim`` picks it before MuJoCo is imported). Frames are RGB ``uint8`` arrays; PNG and MP4
go through imageio (imageio-ffmpeg for MP4).
"""

from __future__ import annotations

from pathlib import Path

import imageio.v2 as imageio
import mujoco
import numpy as np

CAMERAS = ("microscope", "side")


class SceneRenderer:
    """Renders a :class:`~sheris.sim.Simulation`'s current state from its cameras.

    ``width`` x ``height`` pixels per camera view. Close it (or use ``with``) to free the GL
    context."""

    def __init__(self, sim, width: int = 480, height: int = 360):
        for name, value in (("width", width), ("height", height)):
            if isinstance(value, bool) or not isinstance(value, int) or not 16 <= value <= 1280:
                raise ValueError(f"{name}: expected an integer number of pixels in [16, 1280] "
                                 f"(got {value!r})")
        if height > 960:
            raise ValueError(f"height: at most 960 pixels (got {height!r})")
        self.sim = sim
        try:
            self._renderer = mujoco.Renderer(sim.model, height=height, width=width)
        except Exception as exc:  # no usable OpenGL: say how to get one
            raise RuntimeError(f"offscreen rendering unavailable ({exc}); set MUJOCO_GL=egl or "
                               "MUJOCO_GL=osmesa before importing sheris.sim") from None
        self._options = mujoco.MjvOption()

    def frame(self, camera: str = "microscope") -> np.ndarray:
        """The current scene from ``camera`` (one of :data:`CAMERAS`): (height, width, 3) uint8."""
        if camera not in CAMERAS:
            raise ValueError(f"camera: must be one of {list(CAMERAS)} (got {camera!r})")
        self._renderer.update_scene(self.sim.data, camera=camera, scene_option=self._options)
        return self._renderer.render().copy()

    def views(self) -> np.ndarray:
        """Microscope and side views side by side: (height, 2 * width, 3) uint8."""
        return np.concatenate([self.frame(c) for c in CAMERAS], axis=1)

    def close(self) -> None:
        self._renderer.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def save_png(path: str | Path, image: np.ndarray) -> Path:
    """Write an RGB image to a PNG file; returns the path."""
    path = Path(path)
    imageio.imwrite(path, np.asarray(image, dtype=np.uint8), format="png")
    return path


class VideoWriter:
    """MP4 (H.264) writer for frames of equal size; use as a context manager."""

    def __init__(self, path: str | Path, fps: float = 30.0):
        if not isinstance(fps, (int, float)) or isinstance(fps, bool) or not 1.0 <= fps <= 120.0:
            raise ValueError(f"fps: expected a frame rate in [1, 120] Hz (got {fps!r})")
        self.path = Path(path)
        if self.path.suffix.lower() != ".mp4":
            raise ValueError(f"path: the video must be an .mp4 file (got {str(path)!r})")
        if self.path.is_dir():  # ffmpeg would fail only at the first frame
            raise ValueError(f"path: is a directory (got {str(path)!r})")
        self._writer = imageio.get_writer(self.path, fps=fps, codec="libx264", quality=7,
                                          macro_block_size=2, ffmpeg_log_level="error")
        self.frames = 0

    def add(self, image: np.ndarray) -> None:
        self._writer.append_data(np.asarray(image, dtype=np.uint8))
        self.frames += 1

    def close(self) -> None:
        self._writer.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
