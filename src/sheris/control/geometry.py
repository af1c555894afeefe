"""The controller's keep-out measures for recorded paths (reports), vectorised in numpy.

Pure functions of points in the base frame B (m) and the :class:`~sheris.model.eye.EyeGeometry`.
The control cycle computes the same measures, with their gradients, in the C++ core
(``cpp/src/control_points.cpp``); these serve the evaluation of whole runs.

- Lens: the keep-out is an ellipsoid. The controller's measure is the exact signed distance
  (negative inside), with the outward normal at the closest surface point as its gradient; for
  a segment (the shaft inside the eye) the smallest signed distance over it. Here it is found
  by bisection (:func:`lens_signed_distance`, :func:`segment_lens_distance_batch`), in the core
  by safeguarded Newton and regula falsi: the two are independent implementations.
- Light pipe: a straight rod (a segment with a radius): point-segment and segment-segment
  distances.
- The snake is a chain of rigid pieces, the straight segments between consecutive axis points
  (the last: the last link with the tip); its clearances are minima over whole pieces
  (:func:`piece_lens_distance`), not over the points alone: a piece can pass a keep-out between
  its ends.

The planning area (``sheris.planning``) checks whole paths with its own collision geometry.
"""

from __future__ import annotations

import numpy as np

_ONES3 = np.ones(3)


def _norms(v: np.ndarray) -> np.ndarray:
    return np.sqrt((v * v) @ _ONES3)


def lens_clearance(points_in_base, eye) -> np.ndarray:
    """The controller's lens measure (N,) of points (N, 3): the signed distance to the lens
    ellipsoid (m), negative inside (:func:`lens_signed_distance`)."""
    return lens_signed_distance(points_in_base, eye)[0]


def lens_signed_distance(points_in_base, eye, iterations: int = 80):
    """``(distance (N,), normal (N, 3))``: the signed distance of points (N, 3) to the lens
    ellipsoid (m; negative inside) and its gradient, the outward unit normal at the closest
    surface point.

    The closest point is ``x_i = a_i^2 y_i / (a_i^2 + t)`` (y = p - centre), t the root of
    ``F(t) = sum (a_i y_i / (a_i^2 + t))^2 - 1`` above ``-a_min^2`` (Eberly, *Distance from a
    point to an ellipse, an ellipsoid, or a hyperellipsoid*); F is decreasing there, so a
    bisection on ``u = t + a_min^2`` in ``[max_i (a_i |y_i| - d_i), |a y|]`` (``d_i = a_i^2 -
    a_min^2``) finds it to rounding in ~70 halvings. Inside, on the plane of the larger axes
    near the centre (the medial disc), the root is ``u = 0`` and the closest point has a free
    component along the smallest axis (one of the two closest points is taken).
    """
    axes = np.asarray(eye.lens_semi_axes, dtype=float)
    y = np.atleast_2d(np.asarray(points_in_base, dtype=float) - eye.lens_centre_in_base)
    w = np.abs(y)
    a2 = axes * axes
    k = int(np.argmin(axes))
    d = np.where(axes == axes[k], 0.0, a2 - a2[k])
    c = axes * w
    pos = c > 0.0
    pole = np.any(pos & (d == 0.0), axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        f0 = np.sum(np.where(pos & (d > 0.0), (c / d) ** 2, 0.0), axis=1) - 1.0
        degenerate = ~pole & (f0 <= 0.0)
        lo = np.maximum(np.max(np.where(pos, c - d, 0.0), axis=1), 0.0)
        hi = np.sqrt(np.sum(c * c, axis=1))
        # near the medial disc (f0 < 0) F(u) <= c_pole^2 / u^2 + f0: the root's scale
        c_pole2 = np.sum(np.where(d == 0.0, c * c, 0.0), axis=1)
        hi = np.where(f0 < 0.0, np.minimum(hi, np.sqrt(c_pole2 / np.where(f0 < 0.0, -f0, 1.0))),
                      hi)
        u = _lens_root(c, d, pos, lo, hi, iterations)
        u = np.where(degenerate, 1.0, u)
        v = w / (d + u[:, None])
        length = np.sqrt(np.sum(v * v, axis=1))
        dist = (u - a2[k]) * length
        normal = np.sign(y) * v / length[:, None]
        normal = np.where(y == 0.0, 0.0, normal)
    if np.any(degenerate):
        yd = y[degenerate]
        x = np.where(d > 0.0, a2 * yd / np.where(d > 0.0, d, 1.0), 0.0)
        x[:, k] = axes[k] * np.sqrt(-f0[degenerate])
        n = x / a2
        dist[degenerate] = -np.linalg.norm(yd - x, axis=1)
        normal[degenerate] = n / np.linalg.norm(n, axis=1)[:, None]
    return dist, normal


def _lens_root(c, d, pos, lo, hi, iterations):
    """The root u (N,) in [lo, hi] of ``F(u) = sum_i (c_i / (d_i + u))^2 - 1`` (the terms where
    ``pos``): Newton's method safeguarded by the bracket. F is convex and decreasing, so Newton
    from a point left of the root never overshoots it, and a step that would leave the bracket
    is a bisection instead: to rounding in ~5-10 evaluations where a bisection needs ~70."""
    u = lo.copy()
    start_mid = ~np.isfinite(_lens_f(c, d, pos, u)[0])  # lo on a pole of F: start inside
    u[start_mid] = 0.5 * (lo[start_mid] + hi[start_mid])
    rows = np.arange(len(u))  # the rows still moving; taken out once they are few
    cr, pr, lo_r, hi_r, ur = c, pos, lo, hi, u
    for _ in range(iterations):
        f, fp = _lens_f(cr, d, pr, ur)
        above = f > 0.0
        lo_r = np.where(above, ur, lo_r)
        hi_r = np.where(above, hi_r, ur)
        newton = ur - f / fp
        # converged: the root (to rounding) is ur itself; keep it rather than bisect away
        done = (f == 0.0) | (np.abs(newton - ur) <= 4e-16 * np.abs(ur)) \
            | (hi_r - lo_r <= 4e-16 * hi_r)
        inside = np.isfinite(newton) & (newton > lo_r) & (newton < hi_r)
        ur = np.where(done, ur, np.where(inside, newton, 0.5 * (lo_r + hi_r)))
        if done.all():
            break
        if 4 * np.count_nonzero(~done) < len(done):
            u[rows] = ur
            keep = ~done
            rows, cr, pr, lo_r, hi_r, ur = (rows[keep], cr[keep], pr[keep], lo_r[keep],
                                            hi_r[keep], ur[keep])
    u[rows] = ur
    return u


def _lens_f(c, d, pos, u):
    """``(F(u), F'(u))`` (N,) of :func:`_lens_root`, the three terms written out (cheaper
    than numpy reductions over an axis of length 3)."""
    du = d + u[:, None]
    q2 = np.where(pos, (c / du) ** 2, 0.0)
    f = q2[:, 0] + q2[:, 1] + q2[:, 2] - 1.0
    r = np.where(pos, q2 / du, 0.0)
    return f, -2.0 * (r[:, 0] + r[:, 1] + r[:, 2])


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
    """The controller's lens measure (N,) of segments [a, b] (N, 3): the smallest signed
    distance over each (:func:`segment_lens_distance_batch`)."""
    return segment_lens_distance_batch(a, b, eye)[0]


def segment_lens_distance_batch(a, b, eye, iterations: int = 56):
    """``(distance (N,), t (N,), point (N, 3), normal (N, 3))``: the smallest signed lens
    distance (m) over each segment [a, b] (N, 3), the parameter in [0, 1] and the point where it
    is attained, and the distance's gradient there (the normal; by the envelope theorem the
    minimiser's slide does not count). The signed distance to a convex body is convex, so along
    a segment its derivative ``n(p(t)) . (b - a)`` is increasing: a bisection (multisection) on
    its sign to ``2**-iterations``."""
    a, b = np.atleast_2d(a).astype(float), np.atleast_2d(b).astype(float)
    ab = b - a

    def slope(t):
        return np.sum(lens_signed_distance(a + t[:, None] * ab, eye)[1] * ab, axis=1)

    zero, one = np.zeros(len(a)), np.ones(len(a))
    at_a = (np.sum(ab * ab, axis=1) <= 1e-30) | (slope(zero) >= 0.0)
    at_b = ~at_a & (slope(one) <= 0.0)
    lo, hi = zero.copy(), one.copy()
    inner = np.flatnonzero(~at_a & ~at_b)
    if len(inner):
        # multisection: k points per round split the bracket k + 1 ways (bisection for k = 1);
        # many points at once for few segments, where numpy's per-call cost dominates
        k = int(np.clip(20000 // len(inner), 1, 63))
        rounds = int(np.ceil(iterations / np.log2(k + 1)))
        ai, abi = a[inner], ab[inner]
        lo_i, hi_i = lo[inner], hi[inner]
        frac = np.arange(1, k + 1) / (k + 1)
        for _ in range(rounds):
            ts = lo_i[:, None] + (hi_i - lo_i)[:, None] * frac  # (M, k)
            pts = ai[:, None, :] + ts[..., None] * abi[:, None, :]
            n = lens_signed_distance(pts.reshape(-1, 3), eye)[1].reshape(len(ai), k, 3)
            neg = np.sum(n * abi[:, None, :], axis=2) < 0.0  # (M, k), True then False
            j = np.sum(neg, axis=1)  # the first point with slope >= 0 (k: none)
            rows = np.arange(len(ai))
            new_lo = np.where(j > 0, ts[rows, np.maximum(j - 1, 0)], lo_i)
            hi_i = np.where(j < k, ts[rows, np.minimum(j, k - 1)], hi_i)
            lo_i = new_lo
        lo[inner], hi[inner] = lo_i, hi_i
    t = np.where(at_a, 0.0, np.where(at_b, 1.0, 0.5 * (lo + hi)))
    point = a + t[:, None] * ab
    dist, normal = lens_signed_distance(point, eye)
    return dist, t, point, normal


def piece_lens_distance(chain_in_base, eye) -> np.ndarray:
    """The smallest signed lens distance (m) over each rigid piece of chains of points
    (N, S, 3): (N, S - 1), piece k the segment [p_k, p_k+1].

    The signed distance is convex along a segment, so a piece's minimum is at an end unless
    the slope ``n . (p_k+1 - p_k)`` is negative at its start and positive at its end; only
    those pieces are bisected (:func:`segment_lens_distance_batch`)."""
    chain = np.asarray(chain_in_base, dtype=float)
    n, s = chain.shape[:2]
    dist, normal = lens_signed_distance(chain.reshape(-1, 3), eye)
    dist, normal = dist.reshape(n, s), normal.reshape(n, s, 3)
    ab = chain[:, 1:] - chain[:, :-1]
    out = np.minimum(dist[:, :-1], dist[:, 1:])
    inner = (np.sum(ab * ab, axis=2) > 1e-30) & (np.sum(normal[:, :-1] * ab, axis=2) < 0.0) \
        & (np.sum(normal[:, 1:] * ab, axis=2) > 0.0)
    if np.any(inner):
        out[inner] = segment_lens_distance_batch(chain[:, :-1][inner], chain[:, 1:][inner],
                                                 eye)[0]
    return out
