"""Clearances and their gradients (the core's lens distances, the numpy versions in
``sheris.control.geometry`` and the oracle's in ``reference_rows``) against brute-force
distances to the surfaces and finite differences."""

import numpy as np
import pytest
from scipy.optimize import minimize

from sheris import _core
from sheris.control import ControllerConfig
from sheris.control import geometry as g
from sheris.control.constraints import ConstraintModel

from . import reference_rows as ref


def _fd_grad(f, p, h=1e-8):
    return np.array([(f(p + h * e) - f(p - h * e)) / (2 * h) for e in np.eye(3)])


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


def _brute_lens_distance(p, eye):
    """Signed distance of a point to the lens by brute force: the nearest of a dense grid of
    surface points (angles), refined by Nelder-Mead on the angles; the sign from the level."""
    axes, c = eye.lens_semi_axes, eye.lens_centre_in_base

    def surface(u, v):
        return c + axes * np.stack((np.cos(u) * np.sin(v), np.sin(u) * np.sin(v), np.cos(v)), -1)

    u, v = np.meshgrid(np.linspace(0, 2 * np.pi, 721), np.linspace(0, np.pi, 361))
    d = np.linalg.norm(surface(u, v) - p, axis=-1)
    i = np.unravel_index(np.argmin(d), d.shape)
    res = minimize(lambda x: np.linalg.norm(surface(*x) - p), [u[i], v[i]], method="Nelder-Mead",
                   options={"xatol": 1e-12, "fatol": 1e-15, "maxiter": 4000})
    return np.copysign(res.fun, eye.lens_level(p[None])[0] - 1.0)


def _lens_points(eye, rng):
    """Points in, on and around the lens: uniform in a box, near the rim (equator) and the
    poles from both sides, and inside near the medial disc."""
    c, axes = eye.lens_centre_in_base, eye.lens_semi_axes
    box = c + rng.uniform(-1, 1, (12, 3)) * (axes + 2e-3)
    phi = rng.uniform(0, 2 * np.pi, 6)
    rim = c + np.stack((np.cos(phi) * (axes[0] + rng.uniform(-3e-4, 3e-4, 6)),
                        np.sin(phi) * (axes[1] + rng.uniform(-3e-4, 3e-4, 6)),
                        rng.uniform(-2e-4, 2e-4, 6)), -1)
    poles = c + np.stack((rng.uniform(-1e-4, 1e-4, 6), rng.uniform(-1e-4, 1e-4, 6),
                          np.array([1, -1, 1, -1, 1, -1]) * (axes[2] + rng.uniform(-5e-4, 5e-4, 6))),
                         -1)
    medial = c + np.stack((rng.uniform(-2e-3, 2e-3, 4), rng.uniform(-2e-3, 2e-3, 4),
                           np.array([0.0, 1e-15, -3e-6, 2e-4])), -1)
    return np.vstack((box, rim, poles, medial))


def test_lens_distance_equals_a_brute_force_distance(robot):
    eye = robot.eye
    core = ConstraintModel(robot, ControllerConfig()).core
    p = _lens_points(eye, np.random.default_rng(2))
    brute = np.array([_brute_lens_distance(x, eye) for x in p])
    d_core, n_core = _core.control_lens_distance(core, p)
    d_np, n_np = g.lens_signed_distance(p, eye)
    level = eye.lens_level(p)
    assert np.any(level < 1.0) and np.any(level > 1.0)
    assert np.allclose(d_core, brute, rtol=0, atol=1e-10)
    assert np.allclose(d_np, d_core, rtol=0, atol=1e-15)
    assert np.allclose(np.linalg.norm(n_core, axis=1), 1.0)
    # the closest point p - d n lies on the surface (up to the distance's error)
    assert np.allclose(eye.lens_level(p - d_core[:, None] * n_core), 1.0, atol=1e-9)
    # the centre and the poles, exactly
    c, axes = eye.lens_centre_in_base, eye.lens_semi_axes
    on_axis = c + np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 3e-3], [0.0, 0.0, -1e-3], [6e-3, 0, 0]])
    d, n = _core.control_lens_distance(core, on_axis)
    assert np.allclose(d, [-axes[2], 3e-3 - axes[2], 1e-3 - axes[2], 6e-3 - axes[0]], atol=1e-15)
    assert np.allclose(n[1:], [[0, 0, 1], [0, 0, -1], [1, 0, 0]], atol=1e-12)


def test_lens_distance_on_the_planes_through_the_centre(robot):
    """Points with exact zero components (a term of the root's equation vanishes; Newton lands
    on the root to rounding there): the numpy measure equals the core's, and in the equatorial
    plane of the lens (two equal axes) the closed form |y_xy| - a."""
    eye = robot.eye
    core = ConstraintModel(robot, ControllerConfig()).core
    rng = np.random.default_rng(5)
    c, axes = eye.lens_centre_in_base, np.asarray(eye.lens_semi_axes)
    y = rng.normal(size=(3000, 3)) * axes * rng.choice([0.3, 1.0, 3.0], size=(3000, 1))
    y[:1000, 2] = 0.0
    y[1000:2000, 0] = 0.0
    y[2000:, 1:] = 0.0
    d_np, n_np = g.lens_signed_distance(c + y, eye)
    d_core, n_core = _core.control_lens_distance(core, c + y)
    assert np.allclose(d_np, d_core, rtol=0, atol=1e-15)
    assert np.allclose(n_np, n_core, rtol=0, atol=1e-9)
    assert axes[0] == axes[1]
    outside = np.hypot(y[:1000, 0], y[:1000, 1]) > axes[0]
    assert outside.sum() > 100
    exact = np.hypot(y[:1000, 0], y[:1000, 1])[outside] - axes[0]
    assert np.allclose(d_np[:1000][outside], exact, rtol=0, atol=1e-15)


def test_lens_gradient_is_the_normal_and_the_finite_difference(robot):
    eye = robot.eye
    core = ConstraintModel(robot, ControllerConfig()).core
    p = _lens_points(eye, np.random.default_rng(5))
    # off the medial disc (where the signed distance has a kink)
    p = p[np.abs(p[:, 2] - eye.lens_centre_in_base[2]) > 1e-4]
    _, normal = _core.control_lens_distance(core, p)
    for x, n in zip(p, normal):
        fd = _fd_grad(lambda y: _core.control_lens_distance(core, y[None])[0][0], x, h=1e-8)
        assert np.allclose(n, fd, atol=2e-6)
    assert np.allclose(ref.lens_gradient(p, eye), normal, atol=1e-12)


def test_segment_lens_distance_is_the_minimum_over_the_segment(robot):
    eye = robot.eye
    core = ConstraintModel(robot, ControllerConfig()).core
    rng = np.random.default_rng(3)
    c = eye.lens_centre_in_base
    pairs = list(c + rng.uniform(-0.008, 0.008, (20, 2, 3)))
    pairs.append(np.array([c + [-0.01, 0.0, 0.003], c + [0.01, 0.0, 0.003]]))  # above the lens
    pairs.append(np.array([c + [0.001, 0.0, 0.003], c + [0.001, 0.0, 0.003]]))  # a point
    inside = 0
    for a, b in pairs:
        h, t, point, normal = _core.control_segment_lens_distance(core, a, b)
        ts = np.linspace(0, 1, 4001)
        best = ts[np.argmin(g.lens_signed_distance(a + ts[:, None] * (b - a), eye)[0])]
        ts = np.clip(best + np.linspace(-3e-4, 3e-4, 4001), 0.0, 1.0)  # and around the best
        sampled = g.lens_signed_distance(a + ts[:, None] * (b - a), eye)[0]
        assert h <= sampled.min() + 1e-15 and sampled.min() - h < 1e-9
        assert np.allclose(point, a + t * (b - a), atol=1e-15) and 0.0 <= t <= 1.0
        assert _core.control_lens_distance(core, point[None])[0][0] == pytest.approx(h, abs=1e-16)
        h_np, point_np, _ = ref.segment_lens_clearance(a, b, eye)
        assert h_np == pytest.approx(h, abs=1e-15)
        inside += h < 0.0
        if abs(point[2] - c[2]) < 1e-6 and h < 0.0:
            continue  # on the medial disc: a kink, no derivative
        # envelope theorem: moving the ends moves the minimum by the normal . motion
        da, db = rng.normal(size=(2, 3)) * 1e-3
        if np.all(a == b):
            db = da  # a point stays a point (else the minimum switches ends: no derivative)
        eps = 1e-7
        fd = (_core.control_segment_lens_distance(core, a + eps * da, b + eps * db)[0]
              - _core.control_segment_lens_distance(core, a - eps * da, b - eps * db)[0]) / (2 * eps)
        assert fd == pytest.approx(normal @ ((1 - t) * da + t * db), rel=1e-5, abs=1e-9)
    assert inside > 0
    h, t, _, _ = _core.control_segment_lens_distance(core, *pairs[-2])
    assert h == pytest.approx(0.003 - eye.lens_semi_axes[2], abs=1e-15) and t == pytest.approx(0.5)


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
