"""Batched distance primitives (numpy): points, segments, capsules and the lens ellipsoid.

Points and vectors are **component-first** arrays ``(3, ...)`` (m): ``p[0]`` holds every x, and
so on, so each component is contiguous and the arithmetic runs at memory speed over thousands of
configurations. Results have the broadcast shape of the trailing axes. The ellipsoid functions
return lower bounds of the true distance (never optimistic), exact when converged.
"""

from __future__ import annotations

import numpy as np

_EPS = 1e-18  # squared length (m^2) below which a segment counts as a point


def column(v) -> np.ndarray:
    """A fixed 3-vector shaped (3, 1, 1) to broadcast against (3, n, k) arrays."""
    return np.asarray(v, dtype=float).reshape(3, 1, 1)


def dot(a, b) -> np.ndarray:
    """Component-wise dot product of (3, ...) arrays."""
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def norm(a) -> np.ndarray:
    return np.sqrt(dot(a, a))


def point_segment_distance(p, a, b) -> np.ndarray:
    """Distance from points p to segments [a, b] (m)."""
    d = b - a
    t = np.clip(dot(p - a, d) / np.maximum(dot(d, d), _EPS), 0.0, 1.0)
    return norm(a + t * d - p)


def segment_segment_distance(p0, p1, q0, q1) -> np.ndarray:
    """Distance between segments [p0, p1] and [q0, q1] (m); degenerate segments are points."""
    d1 = p1 - p0
    d2 = q1 - q0
    return segment_segment_from(p0, d1, dot(d1, d1), q0, d2, dot(d2, d2))


def segment_segment_from(p0, d1, a, q0, d2, e) -> np.ndarray:
    """:func:`segment_segment_distance` from the start points, direction vectors and their
    squared lengths (a = d1.d1, e = d2.d2), to share them between checks.

    Closest points as in Ericson, *Real-Time Collision Detection* §5.1.9, with s recomputed from
    the clamped t in every case: that s is optimal for that t, so the pair is never farther
    apart than Ericson's, which is the global minimum.
    """
    r = p0 - q0
    b = dot(d1, d2)
    c = dot(d1, r)
    f = dot(d2, r)
    denom = a * e - b * b
    general = denom > 1e-12 * a * e
    s = np.where(general, np.clip((b * f - c * e) / np.where(general, denom, 1.0), 0.0, 1.0), 0.0)
    t = np.clip((b * s + f) / np.maximum(e, _EPS), 0.0, 1.0)
    s = np.clip((b * t - c) / np.maximum(a, _EPS), 0.0, 1.0)
    return norm(r + s * d1 - t * d2)


def ellipsoid_level_on_segment(a_scaled, b_scaled) -> tuple[np.ndarray, np.ndarray]:
    """In the ellipsoid's scaled frame (unit sphere at the origin): the segment parameter t of
    the point nearest the origin and its norm rho (rho < 1: the segment enters the ellipsoid)."""
    d = b_scaled - a_scaled
    t = np.clip(-dot(a_scaled, d) / np.maximum(dot(d, d), 1e-30), 0.0, 1.0)
    return t, norm(a_scaled + t * d)


def ellipsoid_clearance_cheap(a, b, centre, semi_axes) -> np.ndarray:
    """A cheap lower bound of the segment-ellipsoid signed distance (m), centre and semi_axes
    shaped to broadcast (:func:`column`): a point at scaled level rho > 1 lies at least
    ``(rho - 1) a_min`` from the ellipsoid; inside, ``(rho - 1) a_max`` bounds the depth."""
    _, rho = ellipsoid_level_on_segment((a - centre) / semi_axes, (b - centre) / semi_axes)
    return (rho - 1.0) * np.where(rho > 1.0, semi_axes.min(), semi_axes.max())


def project_to_ellipsoid(x, semi_axes, iterations: int = 5) -> tuple[np.ndarray, np.ndarray]:
    """For points x (3, ...) outside an axis-aligned ellipsoid centred at the origin: a point y
    on its surface near the closest one, and the outward unit normal there.

    The closest point is ``y_i = x_i s_i^2 / (s_i^2 + lam)``, lam the root of
    ``sum (s_i x_i / (s_i^2 + lam))^2 = 1``; Newton from a lower bound of the root moves
    monotonically toward it. y is then put exactly on the surface (radially in the scaled
    frame), so the tangent plane at y is a supporting plane whatever the iteration count.
    """
    s2 = semi_axes * semi_axes
    sx = semi_axes * x
    lam = np.maximum(norm(sx) - s2.max(), 0.0)
    for _ in range(iterations):
        w = sx / (s2 + lam)
        g = dot(w, w) - 1.0
        dg = -2.0 * dot(w * w, 1.0 / (s2 + lam))
        lam = np.maximum(lam - g / dg, lam)  # never step back: Newton is monotone here
    y = x * s2 / (s2 + lam)
    y = y / norm(y / semi_axes)
    n = y / s2
    return y, n / norm(n)


def _shadow_closest_t(a, d, semi_axes, iterations: int) -> np.ndarray:
    """Parameter (m along unit d from a) of the point of the line nearest an axis-aligned
    ellipsoid at the origin, for lines that miss it: the ellipsoid's shadow on the plane normal
    to d is an ellipse; its point nearest the line's trace lifts to the silhouette point y*,
    and the line point nearest the ellipsoid is the foot of y* on the line."""
    m = 1.0 / (semi_axes * semi_axes)
    # Orthonormal basis (e1, e2) of the plane normal to d.
    use_x = np.abs(d[0]) < 0.9
    helper = np.stack((use_x * 1.0, ~use_x * 1.0, np.zeros_like(d[0])))
    e1 = np.cross(d, helper, axis=0)
    e1 = e1 / norm(e1)
    e2 = np.cross(d, e1, axis=0)
    # Shadow {z : z^T K z <= 1}, K the Schur complement of the quadratic form along d.
    md = m * d
    dmd = dot(d, md)
    b1, b2 = dot(e1, md), dot(e2, md)
    k11 = dot(e1, m * e1) - b1 * b1 / dmd
    k22 = dot(e2, m * e2) - b2 * b2 / dmd
    k12 = dot(e1, m * e2) - b1 * b2 / dmd
    z1, z2 = dot(a, e1), dot(a, e2)
    # Principal axes of the 2x2 K: angle phi, squared semi-axes 1/eigenvalue.
    phi = 0.5 * np.arctan2(2.0 * k12, k11 - k22)
    c, s = np.cos(phi), np.sin(phi)
    s1 = 1.0 / (k11 * c * c + 2.0 * k12 * c * s + k22 * s * s)
    s2 = 1.0 / (k11 * s * s - 2.0 * k12 * c * s + k22 * c * c)
    w1, w2 = c * z1 + s * z2, -s * z1 + c * z2
    lam = np.maximum(np.sqrt(s1 * w1 * w1 + s2 * w2 * w2) - np.maximum(s1, s2), 0.0)
    for _ in range(iterations):
        u1, u2 = np.sqrt(s1) * w1 / (s1 + lam), np.sqrt(s2) * w2 / (s2 + lam)
        g = u1 * u1 + u2 * u2 - 1.0
        dg = -2.0 * (u1 * u1 / (s1 + lam) + u2 * u2 / (s2 + lam))
        lam = np.maximum(lam - g / np.where(dg < 0.0, dg, -1.0), lam)
    v1, v2 = w1 * s1 / (s1 + lam), w2 * s2 / (s2 + lam)
    y = (c * v1 - s * v2) * e1 + (s * v1 + c * v2) * e2  # nearest shadow point, in 3-D
    y = y - (dot(y, md) / dmd) * d                        # lift onto the silhouette
    return dot(y - a, d)


def segment_ellipsoid_clearance(a, b, centre, semi_axes, iterations: int = 5) -> np.ndarray:
    """A lower bound of the signed distance from segments [a, b] (3, M) to an axis-aligned
    ellipsoid (centre, semi_axes shaped (3, 1)) (m): positive outside, negative inside.

    Outside: for any surface point y with outward normal n, the supporting plane bounds the
    ellipsoid, so ``n.(x(t) - y)`` is a lower bound of the distance of the segment point x(t),
    linear in t. Planes are taken at the projections of the two end points, of the point of the
    line nearest the ellipsoid (found through the ellipsoid's shadow) and of the segment point
    nearest it in the scaled frame; the bound is the minimum over t in [0, 1] of the largest of
    these planes' bounds. It is exact when the projections are converged (Newton,
    ``iterations``) and never optimistic otherwise. Inside (the scaled segment reaches level
    rho < 1): ``(rho - 1) * max(semi_axes)``, a bound of the penetration depth.
    """
    a = a - centre
    b = b - centre
    t_level, rho = ellipsoid_level_on_segment(a / semi_axes, b / semi_axes)
    bound = (rho - 1.0) * semi_axes.max()
    out = rho > 1.0
    if not np.any(out):
        return bound
    ao, bo, tl = a[:, out], b[:, out], t_level[out]
    seg = bo - ao
    length = norm(seg)
    ok = length > 1e-12
    safe = np.where(ok, length, 1.0)
    d = np.where(ok, seg / safe, np.array([[1.0], [0.0], [0.0]]))
    with np.errstate(invalid="ignore", divide="ignore"):
        ts = _shadow_closest_t(ao, d, semi_axes, iterations) / safe
    ts = np.where(np.isfinite(ts), np.clip(ts, 0.0, 1.0), tl)
    offsets, slopes = [], []
    for t in (np.zeros_like(tl), np.ones_like(tl), ts, tl):
        y, n = project_to_ellipsoid(ao + t * seg, semi_axes, iterations)
        offsets.append(dot(n, ao - y))
        slopes.append(dot(n, seg))
    c = np.stack(offsets)  # (K, M): plane k bounds the distance by c_k + m_k t
    m = np.stack(slopes)
    cands = [np.zeros_like(tl), np.ones_like(tl)]
    for i in range(len(c)):
        for j in range(i + 1, len(c)):
            dm = m[i] - m[j]
            nz = np.abs(dm) > 1e-300
            cands.append(np.clip((c[j] - c[i]) / np.where(nz, dm, 1.0), 0.0, 1.0))
    t = np.stack(cands)  # (C, M)
    h = c[:, None, :] + t[None, :, :] * m[:, None, :]  # (K, C, M)
    bound[out] = np.min(np.max(h, axis=0), axis=0)
    return bound
