"""Clearances and their gradients (the reports' numpy versions in ``sheris.control.geometry``
and the oracle's in ``reference_rows``) against brute-force sampling of the surfaces and
finite differences."""

import numpy as np
import pytest

from sheris.control import geometry as g

from . import reference_rows as ref


def _fd_grad(f, p, h=1e-8):
    return np.array([(f(p + h * e) - f(p - h * e)) / (2 * h) for e in np.eye(3)])


def _ellipsoid_surface(eye, n=400):
    u, v = np.meshgrid(np.linspace(0, 2 * np.pi, n), np.linspace(0, np.pi, n // 2))
    pts = np.stack((np.cos(u) * np.sin(v), np.sin(u) * np.sin(v), np.cos(v)), -1).reshape(-1, 3)
    return eye.lens_centre_in_base + pts * eye.lens_semi_axes


def test_retina_clearance_and_gradient(robot):
    eye = robot.eye
    rng = np.random.default_rng(1)
    p = eye.centre_in_base + rng.uniform(-0.01, 0.01, (20, 3))
    d = ref.retina_clearance(p, eye)
    assert np.allclose(d, eye.radius - np.linalg.norm(p - eye.centre_in_base, axis=1))
    grad = ref.retina_gradient(p, eye)
    for i in range(3):
        fd = _fd_grad(lambda x: ref.retina_clearance(x[None], eye)[0], p[i])
        assert np.allclose(grad[i], fd, atol=1e-6)


def test_lens_bound_never_exceeds_the_true_distance(robot):
    eye = robot.eye
    surface = _ellipsoid_surface(eye)
    rng = np.random.default_rng(2)
    p = eye.lens_centre_in_base + rng.uniform(-0.009, 0.009, (60, 3))
    outside = eye.lens_level(p) > 1.0
    p = p[outside]
    brute = np.min(np.linalg.norm(p[:, None] - surface[None], axis=-1), axis=1)
    exact = g.lens_distance(p, eye)
    bound = g.lens_clearance(p, eye)
    # sampling the surface over-estimates by at most the grid's spacing (~0.05 mm)
    assert np.all(exact <= brute + 1e-12) and np.all(brute - exact < 6e-5)
    assert np.all(bound <= exact + 1e-12)


def test_lens_bound_exact_along_the_thin_axis_and_gradient(robot):
    eye = robot.eye
    p = eye.lens_centre_in_base + np.array([0.0, 0.0, -(eye.lens_semi_axes[2] + 1e-3)])
    assert g.lens_clearance(p[None], eye)[0] == pytest.approx(1e-3, abs=1e-12)
    assert g.lens_distance(p[None], eye)[0] == pytest.approx(1e-3, abs=1e-9)
    q = eye.lens_centre_in_base + np.array([0.003, -0.002, -0.004])
    fd = _fd_grad(lambda x: g.lens_clearance(x[None], eye)[0], q)
    assert np.allclose(ref.lens_gradient(q[None], eye)[0], fd, atol=1e-6)


def test_segment_lens_bound_is_the_minimum_over_the_segment(robot):
    eye = robot.eye
    rng = np.random.default_rng(3)
    for _ in range(20):
        a, b = eye.lens_centre_in_base + rng.uniform(-0.01, 0.01, (2, 3))
        h, point, grad = ref.segment_lens_clearance(a, b, eye)
        samples = a + np.linspace(0, 1, 20001)[:, None] * (b - a)
        assert h == pytest.approx(g.lens_clearance(samples, eye).min(), abs=1e-9)
        assert g.lens_clearance(point[None], eye)[0] == pytest.approx(h, abs=1e-12)
        assert np.allclose(grad, ref.lens_gradient(point[None], eye)[0], atol=1e-9)
        assert g.segment_lens_clearance_batch(a[None], b[None], eye)[0] == pytest.approx(h)


def test_point_and_segment_distances_against_sampling():
    rng = np.random.default_rng(4)
    for _ in range(15):
        p0, p1, q0, q1 = rng.uniform(-1, 1, (4, 3))
        s = np.linspace(0, 1, 801)
        A = p0 + s[:, None] * (p1 - p0)
        B = q0 + s[:, None] * (q1 - q0)
        brute = np.min(np.linalg.norm(A[:, None] - B[None], axis=-1))
        d, cp, cq = ref.segment_segment(p0, p1, q0, q1)
        assert d <= brute + 1e-12 and brute - d < 6e-3
        assert np.linalg.norm(cp - cq) == pytest.approx(d)
        assert g.segment_segment_batch(p0[None], p1[None], q0, q1)[0] == pytest.approx(d)
        dist, rel = g.point_segment(A[:5], q0, q1)
        assert np.allclose(dist, np.min(np.linalg.norm(A[:5, None] - B[None], axis=-1), 1),
                           atol=6e-3)
        assert np.allclose(np.linalg.norm(rel, axis=1), dist)


def test_degenerate_segments():
    p = np.array([0.0, 0.0, 0.0])
    q0, q1 = np.array([1.0, 1.0, 0.0]), np.array([1.0, -1.0, 0.0])
    assert ref.segment_segment(p, p, q0, q1)[0] == pytest.approx(1.0)
    assert ref.segment_segment(q0, q1, p, p)[0] == pytest.approx(1.0)
    assert ref.segment_segment(p, p, q0, q0)[0] == pytest.approx(np.sqrt(2))
    assert g.segment_segment_batch(p[None], p[None], q0, q0)[0] == pytest.approx(np.sqrt(2))
    # parallel segments
    assert ref.segment_segment(p, q0 - q1, q0, q1 + (q0 - q1))[0] == pytest.approx(1.0)
