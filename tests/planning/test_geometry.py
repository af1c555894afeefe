"""Distance primitives against brute force: dense sampling of the segments and surfaces."""

import numpy as np

from sheris.geometry import distances as g

from .conftest import ellipsoid_distance

LENS_C = np.array([0.0, 0.0, 0.007])
LENS_S = np.array([0.0045, 0.0045, 0.002])


def cf(x):
    """(N, 3) -> component-first (3, N)."""
    return np.ascontiguousarray(np.asarray(x).T)


def _samples(a, b, n):
    t = np.linspace(0.0, 1.0, n)
    return a[:, None, :] + t[None, :, None] * (b - a)[:, None, :]


def test_segment_segment_matches_dense_sampling():
    rng = np.random.default_rng(0)
    n = 400
    p0 = rng.normal(size=(n, 3))
    p1 = p0 + rng.normal(size=(n, 3)) * rng.choice([0.0, 1e-12, 1.0, 3.0], size=(n, 1))
    q0 = rng.normal(size=(n, 3))
    q1 = q0 + rng.normal(size=(n, 3)) * rng.choice([0.0, 1.0], size=(n, 1))
    par = rng.random(n) < 0.2  # parallel and anti-parallel pairs
    q1[par] = q0[par] + (p1[par] - p0[par]) * rng.uniform(-2, 2, (par.sum(), 1))
    d = g.segment_segment_distance(cf(p0), cf(p1), cf(q0), cf(q1))
    A, B = _samples(p0, p1, 301), _samples(q0, q1, 301)
    brute = np.array([np.min(np.linalg.norm(A[i][:, None] - B[i][None], axis=-1)) for i in range(n)])
    step = (np.linalg.norm(p1 - p0, axis=1) + np.linalg.norm(q1 - q0, axis=1)) / 300
    assert np.all(d <= brute + 1e-12)          # never more than a sampled pair
    assert np.all(d >= brute - step)           # and within the sampling step of it


def test_point_segment_distance_closed_form():
    rng = np.random.default_rng(1)
    p, a, b = rng.normal(size=(3, 200, 3))
    d = g.point_segment_distance(cf(p), cf(a), cf(b))
    S = _samples(a, b, 2001)
    brute = np.min(np.linalg.norm(S - p[:, None], axis=-1), axis=1)
    assert np.allclose(d, brute, atol=np.linalg.norm(b - a, axis=1).max() / 2000)
    assert np.all(d <= brute + 1e-12)


def test_segment_ellipsoid_bound_is_a_tight_lower_bound():
    rng = np.random.default_rng(3)
    n = 300
    a = LENS_C + rng.uniform(-1, 1, (n, 3)) * 0.012
    b = a + rng.normal(size=(n, 3)) * rng.choice([0.0002, 0.006], size=(n, 1))
    bound = g.segment_ellipsoid_clearance(cf(a), cf(b), LENS_C[:, None], LENS_S[:, None])
    pts = _samples(a, b, 2001)
    level = np.sum(((pts - LENS_C) / LENS_S) ** 2, axis=2)
    inside = level.min(axis=1) < 1.0
    out = ~inside
    sampled, _ = ellipsoid_distance(pts[out].reshape(-1, 3), LENS_C, LENS_S)
    sampled = sampled.reshape(-1, 2001).min(axis=1)
    step = np.linalg.norm(b - a, axis=1)[out] / 2000
    assert np.all(bound[inside] < 0.0)
    assert np.all(bound[out] > 0.0)
    assert np.all(bound[out] <= sampled + 1e-12)            # never optimistic
    # within 1 um of the truth (Newton's 5 iterations), beyond the sampling's step / 2
    assert np.all(sampled - bound[out] <= step / 2 + 1e-6)


def test_cheap_bound_never_exceeds_the_refined_one():
    rng = np.random.default_rng(4)
    a = LENS_C + rng.uniform(-1, 1, (500, 3)) * 0.012
    b = a + rng.normal(size=(500, 3)) * 0.004
    cheap = g.ellipsoid_clearance_cheap(cf(a), cf(b), LENS_C[:, None], LENS_S[:, None])
    fine = g.segment_ellipsoid_clearance(cf(a), cf(b), LENS_C[:, None], LENS_S[:, None])
    assert np.all(cheap <= fine + 1e-12)
    assert np.all(np.sign(cheap) == np.sign(fine))


def test_projection_lands_on_the_surface_with_the_normal():
    rng = np.random.default_rng(5)
    x = rng.normal(size=(3, 400)) * 0.01
    x = x[:, np.sum((x / LENS_S[:, None]) ** 2, axis=0) > 1.05]
    y, n = g.project_to_ellipsoid(x, LENS_S[:, None], iterations=30)
    assert np.allclose(np.sum((y / LENS_S[:, None]) ** 2, axis=0), 1.0)
    grad = y / LENS_S[:, None] ** 2
    assert np.allclose(n, grad / np.linalg.norm(grad, axis=0))
    # converged: x - y is along the normal (the closest point)
    r = x - y
    assert np.allclose(np.cross(r, n, axis=0), 0.0, atol=1e-9)
