"""The one-sample FBG path in the C++ core (sheris/fbg.hpp) against the numpy batch path, the
oracle: the sensor's 9 shifts and every field of the estimate, bit for bit, on fixed-seed and
hypothesis-generated samples across the joint range (straight snakes, shallow and deep
insertions, out of the limits), with faulty gratings, known-dead gratings, zero forces and an
unknown depth; and the same errors as the Python path for bad input."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from sheris.force import FbgSensor, ForceEstimator, Status
from sheris.force.campaign import random_configurations, random_loads
from sheris.force.estimator import OneSampleEstimate

FIELDS = [f.name for f in dataclasses.fields(OneSampleEstimate)]


def same(a, b, name=""):
    a, b = np.asarray(a), np.asarray(b)
    assert a.shape == b.shape and a.dtype == b.dtype, name
    assert np.array_equal(a, b, equal_nan=a.dtype.kind == "f"), (name, a, b)


def same_estimate(one, batch, i):
    for name in FIELDS:
        same(getattr(one, name), getattr(batch, name)[i:i + 1], name)


def joint_range_configurations(robot, rng, n):
    """Uniform over the whole joint box, a tenth of them up to 5 % past a limit."""
    lo, hi = robot.lower, robot.upper
    q = rng.uniform(lo, hi, (n, 7))
    out = rng.random(n) < 0.1
    span = hi - lo
    q[out] += rng.choice([-1.0, 1.0], (out.sum(), 7)) * rng.uniform(0, 0.05, (out.sum(), 7)) \
        * span
    return q


@pytest.fixture(scope="module")
def cases(robot, sensor):
    """Fixed seed: in-eye samples across the insertion (barely in to past segment II), 20
    straight snakes, configurations over the whole joint range (some outside it), zero loads,
    temperatures, noisy shifts with 4 % faulty gratings (NaN, ±inf, saturated, exact 0)."""
    rng = np.random.default_rng(111)
    n_eye, n_box = 200, 100
    q = np.concatenate([random_configurations(robot, rng, n_eye, dist=(0.0002, 0.03)),
                        joint_range_configurations(robot, rng, n_box)])
    q[:20, 5:] = 0.0
    n = len(q)
    tip, sclera = random_loads(rng, n)
    tip[20:35] = 0.0
    sclera[20:50] = 0.0
    sclera[50:60] *= 1e-3  # too little to locate the contact: depth unknown
    dT = rng.uniform(-40.0, 40.0, (n, 3))
    shifts = sensor.wavelength_shifts_batch(q, tip, sclera, temperature_change=dT,
                                            noise=True, rng=rng, n_averaged=200)
    faulty = rng.random((n, 9)) < 0.04
    shifts[faulty] = rng.choice([np.nan, np.inf, -np.inf, 3e-9, 0.0], faulty.sum())
    return q, tip, sclera, dT, shifts


def test_sensor_core_equals_the_batch_path(sensor, cases):
    q, tip, sclera, dT, _ = cases
    batch = sensor.wavelength_shifts_batch(q, tip, sclera, temperature_change=dT)
    plain = sensor.wavelength_shifts_batch(q, tip, sclera)
    for i in range(len(q)):
        same(sensor.wavelength_shifts(q[i], tip[i], sclera[i], temperature_change=dT[i]),
             batch[i])
        same(sensor.wavelength_shifts(q[i], tip[i], sclera[i]), plain[i])  # the fast path
        same(sensor.wavelength_shifts_floats(q[i], tip[i], sclera[i]), plain[i])


def test_sensor_core_noise_and_band_edge(sensor, cases):
    q, tip, sclera, _, _ = cases
    for i in (0, 77, 250):
        one = sensor.wavelength_shifts(q[i], tip[i], sclera[i], noise=True,
                                       rng=np.random.default_rng(i), n_averaged=3)
        row = sensor.wavelength_shifts_batch(q[i:i + 1], tip[i], sclera[i], noise=True,
                                             rng=np.random.default_rng(i), n_averaged=3)
        same(one, row[0])
    # 10 N at the tip saturates: the band edge, as in a batch
    big = sensor.wavelength_shifts(q[5], [10.0, 0.0, 0.0], [0.0, 0.0, 0.0])
    assert np.abs(big).max() == sensor.params.saturation
    same(big, sensor.wavelength_shifts_batch(q[5:6], [10.0, 0.0, 0.0], [0.0, 0.0, 0.0])[0])


@pytest.mark.parametrize("kw", [{}, {"n_averaged": 200}, {"n_averaged": 7, "dead_gratings": [4]},
                                {"dead_gratings": [0, 5, 8]}])
def test_estimate_core_equals_the_batch_path(estimator, cases, kw):
    q, _, _, _, shifts = cases
    batch = estimator.estimate(shifts, q, **kw)
    status = batch.status
    # the cases reach the flags that matter: faults, out of limits, depth unknown, segment
    # positions, straight snakes
    for flag in (Status.NONFINITE, Status.SATURATED, Status.DEAD_GRATING, Status.OUT_OF_LIMITS,
                 Status.DEPTH_UNKNOWN, Status.AXIAL_UNOBSERVABLE, Status.SEGMENT_I_OUTSIDE_EYE,
                 Status.SEGMENT_II_INSIDE_EYE, Status.TIP_UNKNOWN, Status.SCLERA_UNKNOWN):
        assert np.any(status & int(flag)), flag.name
    if "dead_gratings" not in kw:  # and clean ones
        assert np.any((status & ~int(Status.DRIFT | Status.AXIAL_UNOBSERVABLE)) == 0)
    for i in range(len(q)):
        one = estimator.estimate(shifts[i], q[i], **kw)
        assert type(one) is OneSampleEstimate
        same_estimate(one, batch, i)
    for i in (3, 60, 299):  # (1, 9) and (1, 7) take the core too
        same_estimate(estimator.estimate(shifts[i:i + 1], q[i:i + 1], **kw), batch, i)


def test_estimate_core_equals_the_float_path(estimator, noise_free_input_estimator, cases):
    q, tip, sclera, _, shifts = cases
    for i in range(0, len(q), 3):
        for est, x in ((estimator, shifts[i]), (noise_free_input_estimator, shifts[i])):
            one, floats = est.estimate(x, q[i]), est.estimate_floats(x, q[i])
            for name in FIELDS:
                same(getattr(one, name), getattr(floats, name), name)


def test_zero_forces_and_exact_shifts(sensor, estimator, noise_free_input_estimator,
                                      exact_estimator, cases):
    """Noise-free shifts of no load read the bias: with zero_is_dead, gratings reading an
    exact 0.0 are dead unless their whole segment does; without, all estimated as zero."""
    q = cases[0]
    zero = np.zeros(3)
    x = np.stack([sensor.wavelength_shifts(q[i], zero, zero) for i in range(40)])
    for est in (estimator, noise_free_input_estimator, exact_estimator):
        batch = est.estimate(x, q[:40])
        for i in range(40):
            same_estimate(est.estimate(x[i], q[i]), batch, i)


def test_one_sample_fields_are_made_on_read_and_kept(estimator, cases):
    q, _, _, _, shifts = cases
    e = estimator.estimate(shifts[0], q[0])
    assert "tip_force_in_tip" not in e.__dict__
    a = e.tip_force_in_tip
    assert e.tip_force_in_tip is a  # kept: in-place changes stay (ForceMonitor relies on it)
    e.status[0] |= int(Status.GRATING_FAULT)
    assert e.status[0] & int(Status.GRATING_FAULT)
    assert len(e) == 1 and e.status_text(0)
    with pytest.raises(AttributeError):
        e.no_such_field
    with pytest.raises(dataclasses.FrozenInstanceError):
        e.status = None
    import pickle
    back = pickle.loads(pickle.dumps(e))
    for name in FIELDS:
        same(getattr(back, name), getattr(e, name), name)


def test_out_of_limits_flagged_as_in_a_batch(robot, estimator, cases):
    q = cases[0][0].copy()
    shifts = cases[4][0]
    q[6] = robot.upper[6] + 0.1  # the snake past its limit (issue 9: 80°)
    one = estimator.estimate(shifts, q)
    assert one.status[0] & int(Status.OUT_OF_LIMITS)
    assert np.isnan(one.tip_force_in_tip).all() and not one.axial_observable[0]
    same_estimate(one, estimator.estimate(np.stack([shifts, shifts]), np.stack([q, q])), 0)


# ---- hypothesis: the joint range, loads, temperatures, faults -----------------------------------

finite = st.floats(-1.0, 1.0, allow_nan=False)


@st.composite
def samples(draw):
    u = draw(st.lists(st.floats(0.0, 1.0), min_size=7, max_size=7))
    past = draw(st.sampled_from([0.0, 0.0, 0.0, -0.02, 0.02]))
    tip = draw(st.lists(st.floats(-0.05, 0.05), min_size=3, max_size=3))
    sclera = draw(st.lists(st.floats(-0.5, 0.5), min_size=3, max_size=3))
    dT = draw(st.lists(st.floats(-30.0, 30.0), min_size=3, max_size=3))
    faults = draw(st.lists(st.tuples(st.integers(0, 8), st.sampled_from(
        [np.nan, np.inf, -np.inf, 0.0, 5e-9, -5e-9])), max_size=3))
    dead = draw(st.lists(st.integers(0, 8), max_size=2, unique=True))
    n_averaged = draw(st.sampled_from([1, 2, 200]))
    seed = draw(st.integers(0, 2 ** 32 - 1))
    return np.array(u), past, np.array(tip), np.array(sclera), np.array(dT), faults, dead, \
        n_averaged, seed


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(samples())
def test_core_equals_batch_on_hypothesis_samples(robot, sensor, estimator, sample):
    u, past, tip, sclera, dT, faults, dead, n_averaged, seed = sample
    q = robot.lower + u * (robot.upper - robot.lower)
    q[6] += past  # sometimes past a limit
    one = sensor.wavelength_shifts(q, tip, sclera, temperature_change=dT, noise=True,
                                   rng=np.random.default_rng(seed), n_averaged=n_averaged)
    row = sensor.wavelength_shifts_batch(q[None], tip[None], sclera[None],
                                         temperature_change=dT[None], noise=True,
                                         rng=np.random.default_rng(seed), n_averaged=n_averaged)
    same(one, row[0])
    for k, v in faults:
        one[k] = v
    kw = {"n_averaged": n_averaged, "dead_gratings": dead or None}
    e = estimator.estimate(one, q, **kw)
    assert type(e) is OneSampleEstimate
    batch = estimator.estimate(np.stack([one, one]), np.stack([q, q]), **kw)
    same_estimate(e, batch, 1)


# ---- bad input: the same errors as the Python path ----------------------------------------------

def _error(f, *args, **kw) -> str:
    with pytest.raises(ValueError) as info:
        f(*args, **kw)
    return str(info.value)


@pytest.mark.parametrize("args, kw, field", [
    ((np.full(7, np.nan), np.zeros(3), np.zeros(3)), {}, "q"),
    ((np.zeros(6), np.zeros(3), np.zeros(3)), {}, "q"),
    ((np.zeros(7), [0.0, np.inf, 0.0], np.zeros(3)), {}, "tip_force_in_tip"),
    ((np.zeros(7), np.zeros(3), [np.nan, 0.0, 0.0]), {}, "sclera_force_in_base"),
    ((np.zeros(7), np.zeros(3), np.zeros((1, 3))), {}, "sclera_force_in_base"),
    ((np.zeros(7), np.zeros(3), np.zeros(3)), {"temperature_change": np.nan}, "temperature_change"),
    ((np.zeros(7), np.zeros(3), np.zeros(3)), {"temperature_change": [1.0, 2.0]},
     "temperature_change"),
    ((np.zeros(7), np.zeros(3), np.zeros(3)), {"n_averaged": 0}, "n_averaged"),
    ((np.zeros(7), np.zeros(3), np.zeros(3)), {"n_averaged": True}, "n_averaged"),
    ((np.full(7, np.nan), np.zeros(3), np.zeros(3)), {"n_averaged": 0}, "q"),  # q first
])
def test_sensor_bad_input_same_error(sensor, args, kw, field):
    message = _error(sensor.wavelength_shifts, *args, **kw)
    assert message.startswith(field + ":"), message
    assert message == _error(sensor.wavelength_shifts_floats, *args, **kw)


def test_sensor_accepts_lists_and_integers(sensor, cases):
    q, tip, sclera, _, _ = cases
    ref = sensor.wavelength_shifts(q[0], tip[0], sclera[0], temperature_change=2.0)
    same(sensor.wavelength_shifts(q[0].tolist(), tip[0].tolist(), sclera[0].tolist(),
                                  temperature_change=2), ref)
    same(sensor.wavelength_shifts(np.zeros(7, dtype=int), [0, 0, 0], [0, 0, 0]),
         sensor.wavelength_shifts(np.zeros(7), np.zeros(3), np.zeros(3)))


@pytest.mark.parametrize("shifts, q, kw, field", [
    (np.zeros(9), np.full(7, np.nan), {}, "q"),
    (np.zeros(9), np.r_[np.zeros(6), np.inf], {}, "q"),
    (np.zeros(8), np.zeros(7), {}, "shifts"),
    ("nine", np.zeros(7), {}, "shifts"),
    (np.zeros(8), np.full(7, np.nan), {}, "shifts"),  # shifts first
    (np.zeros(9), np.zeros(7), {"n_averaged": 0}, "n_averaged"),
    (np.zeros(9), np.zeros(7), {"n_averaged": 2.0}, "n_averaged"),
    (np.zeros(9), np.zeros(7), {"dead_gratings": [9]}, "dead_gratings"),
])
def test_estimate_bad_input_same_error(estimator, shifts, q, kw, field):
    estimator.estimate(np.zeros(9), np.zeros(7), n_averaged=1)  # n_averaged 1 is remembered
    message = _error(estimator.estimate, shifts, q, **kw)
    assert message.startswith(field + ":"), message
    assert message == _error(estimator.estimate_floats, shifts, q, **kw)


def test_estimate_accepts_lists(estimator, cases):
    q, _, _, _, shifts = cases
    ref = estimator.estimate(shifts[5], q[5])
    one = estimator.estimate(shifts[5].tolist(), q[5].tolist())
    for name in FIELDS:
        same(getattr(one, name), getattr(ref, name), name)
