"""Choose MuJoCo's offscreen OpenGL back end before ``mujoco`` is first imported.

MuJoCo reads ``MUJOCO_GL`` at import time, so this module must run first: EGL (CPU Mesa here,
or a GPU) when libEGL is present, OSMesa otherwise. A value the user set is kept.
"""

from __future__ import annotations

import ctypes.util
import os


def _choose() -> str | None:
    if ctypes.util.find_library("EGL"):
        return "egl"
    if ctypes.util.find_library("OSMesa"):
        return "osmesa"
    return None


if "MUJOCO_GL" not in os.environ:
    _backend = _choose()
    if _backend:
        os.environ["MUJOCO_GL"] = _backend
