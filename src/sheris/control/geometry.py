"""The controller's keep-out measures for recorded paths (reports), vectorised in numpy.

Pure functions of points in the base frame B (m) and the :class:`~sheris.model.eye.EyeGeometry`.
The control cycle computes the same measures, with their gradients, in the C++ core
(``cpp/src/control_points.cpp``); these serve the evaluation of whole runs.

- Lens: the keep-out is an ellipsoid. The exact point-ellipsoid distance needs an iteration; the
  controller uses the lower bound ``a_min (|(p - c) / a| - 1)`` (a the semi-axes, a_min the
  smallest): the ellipsoid grown by any distance rho fits inside the ellipsoid scaled by
  ``1 + rho / a_min``, so the true distance is never smaller than the bound. It is exact along
  the smallest axis (the lens's thickness) and conservative sideways. The exact distance
  (:func:`lens_distance`) is for reports.
- Light pipe: a straight rod (a segment with a radius): point-segment and segment-segment
  distances.

The planning area (``sheris.planning``) checks whole paths with its own collision geometry.
"""

from __future__ import annotations

import numpy as np

_ONES3 = np.ones(3)


def _norms(v: np.ndarray) -> np.ndarray:
    return np.sqrt((v * v) @ _ONES3)


def lens_clearance(points_in_base, eye) -> np.ndarray:
    """Lower bound (N,) of the distance of points (N, 3) to the lens ellipsoid (m); negative
    inside the lens."""
    scaled = (np.asarray(points_in_base, dtype=float) - eye.lens_centre_in_base) \
        / eye.lens_semi_axes
    return float(eye.lens_semi_axes.min()) * (_norms(scaled) - 1.0)


def point_segment(points, a, b) -> tuple[np.ndarray, np.ndarray]:
    """Distances (N,) of points (N, 3) to the segment [a, b], and the vectors (N, 3) from the
    segment's nearest points to them (divide by the distance for the gradient)."""
    points = np.asarray(points, dtype=float)
    d = b - a
    t = np.clip((points - a) @ (d / float(d @ d)), 0.0, 1.0)
    rel = points - a - t[:, None] * d
    return _norms(rel), rel


def lens_distance(points_in_base, eye, iterations: int = 80) -> np.ndarray:
    """Exact Euclidean distance (N,) of points (N, 3) outside the lens ellipsoid to its surface
    (m), 0 for points inside. For reports: a bisection on the Lagrange parameter of the nearest
    point (Eberly, *Distance from a point to an ellipse, an ellipsoid, or a hyperellipsoid*)."""
    axes = np.asarray(eye.lens_semi_axes, dtype=float)
    y = np.abs(np.atleast_2d(np.asarray(points_in_base, dtype=float) - eye.lens_centre_in_base))
    outside = np.sum((y / axes) ** 2, axis=-1) > 1.0
    # The nearest point x_i = a_i^2 y_i / (a_i^2 + t) with t >= 0 the root of
    # F(t) = sum (a_i y_i / (a_i^2 + t))^2 - 1, decreasing in t; bracket it in [0, |y| a_max].
    lo = np.zeros(len(y))
    hi = np.linalg.norm(y, axis=-1) * axes.max() + 1e-30
    for _ in range(iterations):
        mid = 0.5 * (lo + hi)
        f = np.sum((axes * y / (axes ** 2 + mid[:, None])) ** 2, axis=-1) - 1.0
        lo = np.where(f > 0.0, mid, lo)
        hi = np.where(f > 0.0, hi, mid)
    t = 0.5 * (lo + hi)
    nearest = axes ** 2 * y / (axes ** 2 + t[:, None])
    return np.where(outside, np.linalg.norm(y - nearest, axis=-1), 0.0)


# ---- batched versions, for reports (many configurations at once) --------------------------------
def segment_segment_batch(p0, p1, q0, q1) -> np.ndarray:
    """Distances (N,) between segments [p0, p1] (N, 3) and [q0, q1] ((N, 3) or (3,)): the
    same clamped closest-point solution as :func:`segment_segment`, vectorised."""
    p0, p1 = np.atleast_2d(p0).astype(float), np.atleast_2d(p1).astype(float)
    q0 = np.broadcast_to(np.asarray(q0, dtype=float), p0.shape)
    q1 = np.broadcast_to(np.asarray(q1, dtype=float), p0.shape)
    d1, d2, r = p1 - p0, q1 - q0, p0 - q0
    a = np.einsum("ij,ij->i", d1, d1)
    e = np.einsum("ij,ij->i", d2, d2)
    f = np.einsum("ij,ij->i", d2, r)
    c = np.einsum("ij,ij->i", d1, r)
    b = np.einsum("ij,ij->i", d1, d2)
    tiny = 1e-30
    denom = a * e - b * b
    with np.errstate(divide="ignore", invalid="ignore"):
        s = np.where(denom > tiny, np.clip((b * f - c * e) / denom, 0.0, 1.0), 0.0)
        t = np.where(e > tiny, (b * s + f) / e, 0.0)
        s = np.where(t < 0.0, np.where(a > tiny, np.clip(-c / a, 0.0, 1.0), 0.0), s)
        s = np.where(t > 1.0, np.where(a > tiny, np.clip((b - c) / a, 0.0, 1.0), 0.0), s)
        t = np.clip(t, 0.0, 1.0)
        s = np.where(a > tiny, s, 0.0)
        t = np.where(a > tiny, t, np.where(e > tiny, np.clip(f / e, 0.0, 1.0), 0.0))
    return np.linalg.norm(p0 + s[:, None] * d1 - q0 - t[:, None] * d2, axis=1)


def segment_lens_clearance_batch(a, b, eye) -> np.ndarray:
    """:func:`segment_lens_clearance`'s bound (N,) for segments [a, b] (N, 3)."""
    axes = eye.lens_semi_axes
    sa = (np.atleast_2d(a) - eye.lens_centre_in_base) / axes
    sd = (np.atleast_2d(b) - eye.lens_centre_in_base) / axes - sa
    dd = np.einsum("ij,ij->i", sd, sd)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(dd > 1e-30, np.clip(-np.einsum("ij,ij->i", sa, sd) / dd, 0.0, 1.0), 0.0)
    return float(axes.min()) * (np.linalg.norm(sa + t[:, None] * sd, axis=1) - 1.0)
