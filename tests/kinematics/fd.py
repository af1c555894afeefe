"""Central finite differences: the independent oracle of the analytic Jacobians."""

from __future__ import annotations

import numpy as np


def derivative(f, x, h: float = 1e-6) -> np.ndarray:
    """d f / d x (f's output flattened per column), central differences of step h."""
    x = np.asarray(x, dtype=float)
    cols = []
    for i in range(x.size):
        dx = np.zeros_like(x)
        dx[i] = h
        cols.append((np.asarray(f(x + dx)) - np.asarray(f(x - dx))).ravel() / (2 * h))
    return np.stack(cols, axis=-1)


def twist_jacobian(pose, x, h: float = 1e-6) -> np.ndarray:
    """Geometric Jacobian [v; w] (6 x n) of a pose function x -> 4x4 in the world frame:
    v = dp/dx, [w]x = dR/dx R^T."""
    x = np.asarray(x, dtype=float)
    R = pose(x)[:3, :3]
    cols = []
    for i in range(x.size):
        dx = np.zeros_like(x)
        dx[i] = h
        Tp, Tm = pose(x + dx), pose(x - dx)
        v = (Tp[:3, 3] - Tm[:3, 3]) / (2 * h)
        W = (Tp[:3, :3] - Tm[:3, :3]) / (2 * h) @ R.T
        cols.append(np.concatenate([v, [W[2, 1], W[0, 2], W[1, 0]]]))
    return np.stack(cols, axis=-1)
