"""The fast teleoperation cycle's float helpers against numpy, bit for bit (the oracle is the
numpy call each replaces), the 1€ filter on floats against its array steps, and the sample
checks on extreme values: the same reasons, no numpy warning (a huge quaternion's norm is
never taken)."""

import math
import warnings

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from sheris.geometry.arrays import all_finite, norm
from sheris.teleop import DeviceSample, OneEuroFilter, TeleopConfig, TeleopMapping
from sheris.teleop.mapping import _slew_direction

finite = st.floats(-1e6, 1e6, allow_nan=False, allow_infinity=False)
anything = st.floats(allow_nan=True, allow_infinity=True)
scales = st.sampled_from([1e-300, 1e-9, 1e-3, 1.0, 1e3, 1e150])


@settings(max_examples=300, deadline=None)
@given(st.lists(finite, min_size=3, max_size=4), scales)
def test_norm_is_numpys_to_the_bit(values, scale):
    with np.errstate(over="ignore"):  # (1e150 squared: inf in both)
        v = np.array(values) * scale
        assert norm(v) == float(np.linalg.norm(v))
        column = np.tile(v, (2, 1)).T[:, 0]  # a strided view, as a pose's column is
        assert norm(column) == float(np.linalg.norm(column))


@settings(max_examples=300, deadline=None)
@given(st.lists(anything, min_size=1, max_size=9))
def test_all_finite_is_numpys(values):
    a = np.array(values)
    assert all_finite(a) == bool(np.all(np.isfinite(a)))
    big = np.full(3, 1.5e308)  # finite, but its sum overflows
    assert all_finite(big)


def _array_filter_steps(f: OneEuroFilter, samples):
    """The filter's former steps, on arrays (the oracle of the float ones)."""
    def alpha(cutoff, dt):
        return dt / (dt + 1.0 / (2.0 * math.pi * cutoff))
    x, dx, t0, out = None, None, None, []
    for t, v in samples:
        v = np.asarray(v, dtype=float)
        if x is None:
            x, dx, t0 = v.copy(), np.zeros_like(v), t
        elif t - t0 > 0.0:
            dt, t0 = t - t0, t
            dx += alpha(f.d_cutoff, dt) * ((v - x) / dt - dx)
            x += alpha(f.min_cutoff + f.beta * float(np.linalg.norm(dx)), dt) * (v - x)
        out.append(x.copy())
    return out


@settings(max_examples=100, deadline=None)
@given(st.lists(st.tuples(st.floats(0.0, 1e-2), st.lists(st.floats(-0.2, 0.2), min_size=4,
                                                        max_size=4)), min_size=1, max_size=30),
       st.integers(3, 4))
def test_the_float_filter_is_the_array_filter_to_the_bit(steps, size):
    t, samples = 0.0, []
    for dt, v in steps:  # times that repeat (dt = 0) and go on
        t += dt
        samples.append((t, v[:size]))
    f = OneEuroFilter(1.5, 10.0, 1.0)
    got = [f(t, v) for t, v in samples]
    for a, b in zip(got, _array_filter_steps(f, samples)):
        assert a.tobytes() == b.tobytes()


@settings(max_examples=300, deadline=None)
@given(st.lists(finite, min_size=3, max_size=3), st.lists(finite, min_size=3, max_size=3),
       st.floats(0.0, 0.5))
def test_the_direction_slew_is_the_array_rotation(a, b, step):
    current = np.array(a) + 1e-3
    current = current / np.linalg.norm(current)
    goal = np.array(b) + 2e-3
    got = _slew_direction(current, goal, step)
    goal_u = goal / np.linalg.norm(goal)
    axis = np.cross(current, goal_u)
    s = math.sqrt(float(axis @ axis))
    if math.atan2(s, float(current @ goal_u)) <= step:
        expected = goal_u
    elif s < 1e-12:
        expected = current
    else:
        k = axis / s
        expected = math.cos(step) * current + math.sin(step) * np.array(
            [k[1] * current[2] - k[2] * current[1], k[2] * current[0] - k[0] * current[2],
             k[0] * current[1] - k[1] * current[0]])
    assert got.tobytes() == expected.tobytes()


def test_extreme_samples_are_rejected_for_the_same_reasons_without_warnings(robot):
    m = TeleopMapping(TeleopConfig(), robot.eye)
    cases = [((0.0, 0.0, 0.0), (1e300, 0.0, 0.0, 0.0), "bad_quaternion"),
             ((0.0, 0.0, 0.0), (3.0, 0.0, 0.0, 0.0), "bad_quaternion"),
             ((0.0, 0.0, 0.0), (1.2, 0.0, 0.0, 0.0), "bad_quaternion"),
             ((1e300, 1e300, 0.0), (1.0, 0.0, 0.0, 0.0), "out_of_reach"),
             ((0.8, 0.8, 0.0), (1.0, 0.0, 0.0, 0.0), "out_of_reach"),
             ((math.nan, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0), "not_finite"),
             ((0.0, 0.0, 0.0), (math.inf, 0.0, 0.0, 0.0), "not_finite")]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for k, (p, q, reason) in enumerate(cases):
            assert not m.update(DeviceSample.at(0.001 * k, p, q))
            assert m.rejections.get(reason, 0) >= 1, (p, q, m.rejections)
        assert m.update(DeviceSample.at(0.01, (0.01, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0)))
    assert m.rejections == {"bad_quaternion": 3, "out_of_reach": 2, "not_finite": 2}
