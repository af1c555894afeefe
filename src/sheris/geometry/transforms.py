"""Rigid transforms, URDF conventions."""

from __future__ import annotations

import numpy as np


def rotation_rpy(rpy) -> np.ndarray:
    """Rotation matrix of fixed-axis roll, pitch, yaw (rad): ``Rz(yaw) @ Ry(pitch) @ Rx(roll)``."""
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    return np.array([
        [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
        [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
        [-sp, cp * sr, cp * cr],
    ])


def origin_matrix(origin) -> np.ndarray:
    """4x4 homogeneous transform of an ``Origin`` (xyz in m, rpy in rad)."""
    T = np.eye(4)
    T[:3, :3] = rotation_rpy(origin.rpy)
    T[:3, 3] = origin.xyz
    return T
