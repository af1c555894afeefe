"""The report's fast lens clearance (pruned by bounds, regula falsi on the segments) gives the
numbers of the plain computation: every part exactly, bisection, then the minimum."""

import numpy as np
import pytest

from sheris import Robot
from sheris.control.geometry import lens_clearance, segment_lens_clearance_batch
from sheris.evaluation.metrics import _lens_bounds, _segment_lens_min, min_lens_clearance


@pytest.fixture(scope="module")
def eye():
    return Robot.reference().eye


def random_segments(eye, n, seed):
    """Segments near the lens: outside, crossing it, inside it, and points (zero length)."""
    rng = np.random.default_rng(seed)
    c = eye.lens_centre_in_base
    a = c + rng.normal(scale=0.004, size=(n, 3))
    b = a + rng.normal(scale=0.004, size=(n, 3))
    b[::7] = a[::7]                                                     # points
    a[::5] = c + rng.uniform(-1, 1, (len(a[::5]), 3)) * eye.lens_semi_axes * 0.5  # inside
    return a, b


def test_bounds_hold(eye):
    a, b = random_segments(eye, 800, seed=1)
    exact = segment_lens_clearance_batch(a, b, eye)
    lower, upper = _lens_bounds(a, b, eye)
    assert np.all(lower <= exact + 1e-12) and np.all(exact <= upper + 1e-12)


def test_segment_minimum_matches_the_bisection(eye):
    a, b = random_segments(eye, 800, seed=2)
    assert np.allclose(_segment_lens_min(a, b, eye), segment_lens_clearance_batch(a, b, eye),
                       rtol=0.0, atol=1e-12)


def test_pruned_minimum_matches_every_part(eye):
    rng = np.random.default_rng(3)
    n, parts = 150, 9
    a, b = random_segments(eye, n * parts, seed=4)
    a, b = a.reshape(n, parts, 3), b.reshape(n, parts, 3)
    radii = rng.uniform(0.0, 5e-4, parts)
    brute = (segment_lens_clearance_batch(a.reshape(-1, 3), b.reshape(-1, 3), eye)
             .reshape(n, parts) - radii).min(axis=1)
    assert np.allclose(min_lens_clearance(a, b, radii, eye), brute, rtol=0.0, atol=1e-12)
    # points alone: lens_clearance (the controller's point measure) is the oracle, bit for bit
    pts = a[:, 1:, :]
    brute = (lens_clearance(pts.reshape(-1, 3), eye).reshape(n, -1) - radii[1:]).min(axis=1)
    assert np.array_equal(min_lens_clearance(pts, pts, radii[1:], eye), brute)


def test_core_minimum_matches_the_numpy_one(eye):
    """The reports' core path against the independent numpy one: random segments near, across
    and inside the lens, points, and a part with a non-finite end (NaN, never a number)."""
    from sheris.evaluation.metrics import core_min_lens_clearance

    robot = Robot.reference()
    rng = np.random.default_rng(5)
    n, parts = 300, 13
    a, b = random_segments(eye, n * parts, seed=6)
    a, b = a.reshape(n, parts, 3), b.reshape(n, parts, 3)
    radii = rng.uniform(0.0, 5e-4, parts)
    core = core_min_lens_clearance(robot, a, b, radii)
    assert np.allclose(core, min_lens_clearance(a, b, radii, eye), rtol=0.0, atol=1e-12)
    a[7, 3, 1] = np.nan
    assert np.isnan(core_min_lens_clearance(robot, a, b, radii)[7])
    with pytest.raises(ValueError, match="radii"):
        core_min_lens_clearance(robot, a, b, radii[:-1])


def test_report_series_match_the_independent_measures():
    """keepout_series along a standard path's joints and random joints about it (snake bent up
    to its limits, shaft in and out of the eye): the core's lens (reports) equals numpy's."""
    from sheris.evaluation.metrics import keepout_series
    from sheris.trajectories.standard import build

    robot = Robot.reference()
    rng = np.random.default_rng(7)
    q_path = build(robot, "anterior_three_directions").q_reference
    q = q_path[rng.integers(len(q_path), size=400)] + rng.normal(
        scale=[1e-3, 1e-3, 2e-3, 0.05, 0.05, 0.5, 0.5], size=(400, 7))
    q = np.vstack((q_path, q))
    numpy_series = keepout_series(robot, q)
    core_series = keepout_series(robot, q, lens="core")
    assert np.array_equal(numpy_series[0], core_series[0])
    assert np.array_equal(numpy_series[2], core_series[2])
    assert np.allclose(numpy_series[1], core_series[1], rtol=0.0, atol=1e-12)
    with pytest.raises(ValueError, match="lens"):
        keepout_series(robot, q, lens="fast")
