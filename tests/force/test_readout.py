"""The lean one-sample path (sensor + estimate in one core call, into preallocated buffers)
against the numpy batch path, the oracle: the same shifts and every field of the estimate bit
for bit, on fixed-seed and hypothesis samples across the joint range (straight snakes, out of
the limits, zero loads), with temperatures and noise; bad input named, buffers untouched."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sheris.force.campaign import random_configurations, random_loads
from sheris.force.estimator import ForceEstimate
from sheris.force.readout import OneSampleReadout

FIELDS = [f.name for f in dataclasses.fields(ForceEstimate)]


def same(a, b, what=""):
    a, b = np.asarray(a), np.asarray(b)
    assert a.shape == b.shape and a.dtype == b.dtype, what
    assert a.tobytes() == b.tobytes(), (what, a, b)


def check(readout, estimator, batch_shifts, batch, i):
    same(readout.shifts, batch_shifts[i], "shifts")
    for name in FIELDS:
        if name == "status":
            assert readout.status == int(batch.status[i])
            continue
        same(np.ravel(getattr(readout, name)), np.ravel(getattr(batch, name)[i]), name)
    e = readout.estimate()  # its own arrays
    for name in FIELDS:
        same(getattr(e, name), getattr(batch, name)[i:i + 1], name)


@pytest.fixture(scope="module")
def readout(sensor, estimator):
    return OneSampleReadout(sensor, estimator)


def test_the_readout_equals_the_batch_path(robot, sensor, estimator, readout):
    rng = np.random.default_rng(31)
    n = 150
    q = random_configurations(robot, rng, n, dist=(0.0002, 0.03))
    q[:15, 5:] = 0.0                                     # straight snakes
    q[15:30] = rng.uniform(robot.lower - 0.02, robot.upper + 0.02, (15, 7))  # some out
    tip, sclera = random_loads(rng, n)
    tip[30:40] = sclera[35:45] = 0.0
    dT = rng.uniform(-20.0, 20.0, (n, 3))
    noise = rng.normal(0.0, sensor.params.noise_std, (n, 9))
    clean = sensor.wavelength_shifts_batch(q, tip, sclera, temperature_change=dT)
    noisy = np.clip(clean + noise, -sensor.params.saturation, sensor.params.saturation)
    batch = estimator.estimate(noisy, q)
    for i in range(n):
        readout(q[i], tip[i], sclera[i], temperature_change=dT[i], noise=noise[i])
        check(readout, estimator, noisy, batch, i)
    plain = sensor.wavelength_shifts_batch(q, tip, sclera)
    plain_batch = estimator.estimate(plain, q)
    for i in range(n):  # the fast path: one temperature, no noise
        readout(q[i], tip[i], sclera[i])
        check(readout, estimator, plain, plain_batch, i)
        same(readout.shifts, sensor.wavelength_shifts(q[i], tip[i], sclera[i]))


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2 ** 32 - 1), t=st.floats(-40.0, 40.0))
def test_property_one_sample_anywhere(robot, sensor, estimator, readout, seed, t):
    rng = np.random.default_rng(seed)
    q = rng.uniform(robot.lower, robot.upper, (1, 7))
    tip, sclera = random_loads(rng, 1)
    shifts = sensor.wavelength_shifts_batch(q, tip, sclera, temperature_change=t)
    readout(q[0], tip[0], sclera[0], temperature_change=t)
    check(readout, estimator, shifts, estimator.estimate(shifts, q), 0)


def test_bad_input_is_named_and_the_buffers_untouched(robot, sensor, estimator, readout):
    q = random_configurations(robot, np.random.default_rng(3), 1)[0]
    f = np.array([1e-3, 0.0, 0.0])
    readout(q, f, f)
    before = readout.shifts.copy(), readout.tip_force_in_tip.copy(), readout.status
    bad_q = q.copy()
    bad_q[2] = np.inf
    for args, kwargs, match in (((bad_q, f, f), {}, "q"), ((q[:6], f, f), {}, "q"),
                                ((q, [np.nan, 0, 0], f), {}, "tip_force_in_tip"),
                                ((q, f, f[:2]), {}, "sclera_force_in_base"),
                                ((q, f, f), {"temperature_change": [1.0, 2.0]},
                                 "temperature_change"),
                                ((q, f, f), {"noise": np.zeros(8)}, "noise")):
        with pytest.raises(ValueError, match=match):
            readout(*args, **kwargs)
    same(readout.shifts, before[0]), same(readout.tip_force_in_tip, before[1])
    assert readout.status == before[2]
    # lists are taken as the arrays they make
    readout(q.tolist(), f.tolist(), f.tolist(), temperature_change=1.0)
    expected = sensor.wavelength_shifts(q, f, f, temperature_change=1.0)
    same(readout.shifts, expected)
    with pytest.raises(ValueError, match="sensor"):
        OneSampleReadout(estimator, estimator)
    with pytest.raises(ValueError, match="n_averaged"):
        OneSampleReadout(sensor, estimator, n_averaged=0)


def test_every_argument_kind_gives_the_lean_calls_numbers(robot, sensor, estimator):
    """The lean call (four positional arguments, float64 arrays read in place) refuses every
    other kind of argument; the checked path then gives the same numbers bit for bit."""
    rng = np.random.default_rng(41)
    q = random_configurations(robot, rng, 20)
    tip, sclera = random_loads(rng, 20)
    lean, other = OneSampleReadout(sensor, estimator), OneSampleReadout(sensor, estimator)
    for i in range(20):
        t = float(rng.uniform(-5.0, 5.0))
        lean(q[i], tip[i], sclera[i], temperature_change=t)
        wide = np.stack([q[i], q[i]], axis=1)[:, 0]            # a strided view
        kinds = ((wide, tip[i], sclera[i], t),
                 (q[i].tolist(), tuple(tip[i]), sclera[i], t),
                 (q[i], tip[i], sclera[i], np.float64(t)),
                 (q[i], tip[i], sclera[i], np.array(t)),
                 (q[i], tip[i], sclera[i], [t, t, t]))
        for k, (qq, ff, ss, tt) in enumerate(kinds):
            other(qq, ff, ss, temperature_change=tt)
            same(other.shifts, lean.shifts, f"sample {i} kind {k}")
            same(other._values, lean._values, f"sample {i} kind {k}")
            same(other._flags, lean._flags, f"sample {i} kind {k}")
            assert other.status == lean.status
    whole = 7.0
    lean(q[0], tip[0], sclera[0], temperature_change=whole)
    other(q[0], tip[0], sclera[0], temperature_change=7)   # an int: the checked path
    same(other.shifts, lean.shifts)
    for bad in (np.nan, np.inf, "1", ["1", "1", "1"], True, np.array([True] * 3)):
        with pytest.raises(ValueError, match="^temperature_change"):
            lean(q[0], tip[0], sclera[0], temperature_change=bad)


def test_the_readout_takes_its_averaging(robot, sensor, estimator):
    rng = np.random.default_rng(43)
    q = random_configurations(robot, rng, 30)
    tip, sclera = random_loads(rng, 30)
    shifts = sensor.wavelength_shifts_batch(q, tip, sclera)
    readout = OneSampleReadout(sensor, estimator, n_averaged=16)
    batch = estimator.estimate(shifts, q, n_averaged=16)
    for i in range(30):
        readout(q[i], tip[i], sclera[i])
        check(readout, estimator, shifts, batch, i)


def test_none_and_other_objects_are_named(robot, sensor, estimator):
    readout = OneSampleReadout(sensor, estimator)
    q = random_configurations(robot, np.random.default_rng(5), 1)[0]
    f = np.array([1e-3, 0.0, 0.0])
    for args, kwargs, match in (((None, f, f), {}, "q"), ((q, None, f), {}, "tip_force_in_tip"),
                                ((q, f, "x"), {}, "sclera_force_in_base"),
                                ((q, f, f), {"temperature_change": None}, "temperature_change")):
        with pytest.raises(ValueError, match=match):
            readout(*args, **kwargs)
    assert readout.status == 0  # nothing was written
