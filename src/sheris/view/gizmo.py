"""The browser's target gizmo as a teleoperation device: a third input beside the Omni and the
keyboard, through the same :class:`~sheris.teleop.TeleopMapping` (tremor filter, slew limits,
50 ms watchdog into hold, clutch).

The gizmo is a pose in the eye frame E (where the tip should go, z along the tool). The device
turns it into the virtual stylus pose that the mapping maps back onto it:

    p_stylus = R_ED^T p_gizmo / scale,        R_stylus = R_ED^T R_gizmo R_ED

so that, anchored when the gizmo sits on the tip (:meth:`GizmoDevice.engage`: the first
sample after it is the tip's pose), the mapping's target is the gizmo's pose (its position,
its z axis as the tool direction). Samples are made only while engaged and a browser is
connected: a closed tab is a device that stopped reporting, and the watchdog holds the robot;
the view disengages the gizmo when its last browser leaves, so teleoperation resumes only by
Enable (the gizmo back on the tip), never from a pose dragged out of sight. Thread-safe: the gizmo's callbacks run on the
web server's threads, :meth:`sample` on the control loop's.
"""

from __future__ import annotations

import threading

import numpy as np
from scipy.spatial.transform import Rotation

from ..teleop import DeviceSample, TeleopConfig


class GizmoDevice:
    """A pose in the eye frame as a device (mutable, thread-safe). Units m, s."""

    def __init__(self, config: TeleopConfig | None = None):
        config = TeleopConfig() if config is None else config
        self._R_ed = config.R_eye_device
        self._scale = config.scale
        self._lock = threading.Lock()
        self._position_in_eye = np.zeros(3)
        self._rotation_in_eye = np.eye(3)
        self._stylus = self._to_stylus(self._position_in_eye, self._rotation_in_eye)
        self.engaged = False
        self._anchor = None  # the engage pose, the first sample after engaging
        self.connected = True  # the view sets it from its clients
        self.moves = 0  # poses received from the browser
        self.on_snap = None  # f(position_in_eye, R_in_eye): move the drawn gizmo

    def engage(self, tip_pose_in_base, centre_in_base) -> None:
        """Put the gizmo on the tip (4x4 in B) and start making samples."""
        pose = np.asarray(tip_pose_in_base, dtype=float)
        self._put(pose[:3, 3] - np.asarray(centre_in_base, dtype=float), pose[:3, :3])
        with self._lock:
            self._anchor = self._stylus
        self.engaged = True
        if self.on_snap is not None:
            self.on_snap(*self.pose())

    def disengage(self) -> None:
        self.engaged = False

    def set_pose(self, position_in_eye, wxyz) -> None:
        """The gizmo's pose from the browser: position in E (m), orientation (w, x, y, z).
        A pose that is not finite is ignored (counted nowhere: the mapping never sees it)."""
        p = np.asarray(position_in_eye, dtype=float)
        q = np.asarray(wxyz, dtype=float)
        if p.shape != (3,) or q.shape != (4,) or not (np.all(np.isfinite(p))
                                                    and np.all(np.isfinite(q))):
            return
        n = float(np.linalg.norm(q))
        if n < 1e-9:
            return
        self._put(p, Rotation.from_quat(q / n, scalar_first=True).as_matrix())
        self.moves += 1

    def _put(self, p, R) -> None:
        p, R = np.array(p, dtype=float), np.array(R, dtype=float)
        stylus = self._to_stylus(p, R)
        with self._lock:
            self._position_in_eye, self._rotation_in_eye = p, R
            self._stylus = stylus

    def _to_stylus(self, p, R) -> tuple[np.ndarray, np.ndarray]:
        """The virtual stylus (position in D, m; quaternion w, x, y, z) of the gizmo pose p, R
        in E: made when the pose is set (30 Hz at most, on the web server's thread), not per
        sample (1 kHz, on the loop's: scipy's Rotation costs ~30 us a call)."""
        R_ed = self._R_ed
        position = R_ed.T @ p / self._scale
        quaternion = Rotation.from_matrix(R_ed.T @ R @ R_ed).as_quat(scalar_first=True)
        return position, quaternion

    def pose(self) -> tuple[np.ndarray, np.ndarray]:
        """The gizmo's position in E (m) and rotation (3x3)."""
        with self._lock:
            return self._position_in_eye.copy(), self._rotation_in_eye.copy()

    def sample(self, t: float) -> DeviceSample | None:
        """The virtual stylus at time ``t`` (s, the mapping's clock), or None while not engaged
        or no browser is connected (the watchdog then holds)."""
        if not (self.engaged and self.connected):
            return None
        # the mapping anchors on its first sample: it must be the tip's pose, even if the
        # gizmo was dragged before the loop's next cycle
        with self._lock:
            anchor, self._anchor = self._anchor, None
            position, quaternion = self._stylus if anchor is None else anchor
        return DeviceSample(float(t), position.copy(), quaternion.copy(), False)
