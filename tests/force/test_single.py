"""One sample runs on Python floats (sheris.force.ops) and must give the numbers that sample
gets in a batch on arrays, bit for bit: sensor, geometry and estimator, with faults, straight
snakes, shallow and deep insertions; and the float path's fallback to numpy's semantics."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from sheris.force import FbgSensor, ForceEstimator, ShaftGeometry
from sheris.force.campaign import random_configurations, random_loads
from sheris.force.geometry import ShaftKinematics

N = 120


@pytest.fixture(scope="module")
def cases(robot, sensor):
    """Configurations across the insertion (some barely in, some past segment II), 20
    straight snakes, loads, temperatures, and 3 % faulty gratings (NaN, inf, saturated)."""
    rng = np.random.default_rng(31)
    q = random_configurations(robot, rng, N, dist=(0.0005, 0.028))
    q[:20, 5:] = 0.0
    tip, sclera = random_loads(rng, N)
    dT = rng.uniform(-40.0, 40.0, (N, 3))
    shifts = sensor.wavelength_shifts_batch(q, tip, sclera, temperature_change=dT,
                                            noise=True, rng=rng, n_averaged=200)
    faulty = rng.random((N, 9)) < 0.03
    shifts[faulty] = rng.choice([np.nan, np.inf, -np.inf, 3e-9], faulty.sum())
    return q, tip, sclera, dT, shifts


def same(a, b, name=""):
    a, b = np.asarray(a), np.asarray(b)
    assert a.shape == b.shape and a.dtype == b.dtype, name
    assert np.array_equal(a, b, equal_nan=a.dtype.kind == "f"), name


def test_sensor_one_sample_equals_its_batch_row(any_robot, cases):
    sensor = FbgSensor.from_robot(any_robot)
    q, tip, sclera, dT, _ = cases
    batch = sensor.wavelength_shifts_batch(q, tip, sclera, temperature_change=dT)
    geometry = sensor.kinematics.geometry(q)
    for i in range(0, N, 7):
        same(sensor.wavelength_shifts(q[i], tip[i], sclera[i], temperature_change=dT[i]),
             batch[i])
        # a batch of one takes the float path too
        same(sensor.wavelength_shifts_batch(q[i:i + 1], tip[i], sclera[i],
                                            temperature_change=dT[i:i + 1]), batch[i:i + 1])
        one_row = ShaftGeometry(*(getattr(geometry, f.name)[i:i + 1]
                                  for f in dataclasses.fields(ShaftGeometry)))
        same(sensor.shifts_from_geometry(one_row, tip[i:i + 1], sclera[i:i + 1],
                                         temperature_change=dT[i:i + 1]), batch[i:i + 1])


def test_sensor_noise_draws_match_between_one_and_many(sensor, cases):
    q, tip, sclera, _, _ = cases
    one = sensor.wavelength_shifts(q[3], tip[3], sclera[3], noise=True,
                                   rng=np.random.default_rng(5), n_averaged=4)
    row = sensor.wavelength_shifts_batch(q[3:4], tip[3], sclera[3], noise=True,
                                         rng=np.random.default_rng(5), n_averaged=4)
    same(one, row[0])


@pytest.mark.parametrize("value", [2.5, [2.5], np.array([[2.5, 2.5, 2.5]]), [2.5] * 3])
def test_sensor_one_sample_temperature_shapes(sensor, cases, value):
    q, tip, sclera, _, _ = cases
    same(sensor.wavelength_shifts(q[0], tip[0], sclera[0], temperature_change=value),
         sensor.wavelength_shifts_batch(q[:1], tip[0], sclera[0], temperature_change=2.5)[0])


def test_geometry_of_one_configuration_equals_its_batch_row(any_robot, cases):
    kinematics = ShaftKinematics(any_robot)
    q = cases[0]
    batch = kinematics.geometry(q)
    for i in (0, 25, N - 1):
        for one in (kinematics.geometry(q[i]), kinematics.geometry(q[i:i + 1])):
            for f in dataclasses.fields(ShaftGeometry):
                a = getattr(one, f.name)
                same(a, getattr(batch, f.name)[i:i + 1], f.name)
                assert not a.flags.writeable, f.name


@pytest.mark.parametrize("kw", [{"n_averaged": 200}, {"n_averaged": 1, "dead_gratings": [4]}])
def test_estimate_one_sample_equals_its_batch_row(estimator, cases, kw):
    q, _, _, _, shifts = cases
    batch = estimator.estimate(shifts, q, **kw)
    assert len({int(s) for s in batch.status}) > 5  # the cases reach many kinds of sample
    for i in range(N):
        one = estimator.estimate(shifts[i], q[i], **kw)
        for f in dataclasses.fields(batch):
            same(getattr(one, f.name), getattr(batch, f.name)[i:i + 1], f.name)
    row = estimator.estimate(shifts[:1], q[:1], **kw)  # (1, 9) and (1, 7): floats too
    for f in dataclasses.fields(batch):
        same(getattr(row, f.name), getattr(batch, f.name)[:1], f.name)


def test_one_configuration_for_many_samples_equals_one_by_one(estimator, cases):
    q, _, _, _, shifts = cases
    many = estimator.estimate(shifts[:40], q[7], n_averaged=200)
    for i in (0, 13, 39):
        one = estimator.estimate(shifts[i], q[7], n_averaged=200)
        for f in dataclasses.fields(many):
            same(getattr(one, f.name), getattr(many, f.name)[i:i + 1], f.name)


def test_float_division_by_zero_falls_back_to_numpy(robot, estimator):
    """A geometry whose tip sits level with segment I (lever p_z + a_I = 0) divides by zero:
    floats raise, so the sample is solved on arrays, with numpy's inf/NaN as in a batch."""
    a_I = estimator.params.segment_positions[0]
    rows = 2
    g = ShaftGeometry(np.tile([0.0, 0.0, -a_I], (rows, 1)), np.tile(np.eye(3), (rows, 1, 1)),
                      np.tile(np.eye(3), (rows, 1, 1)), np.zeros((rows, 3)),
                      np.full(rows, 0.012))
    one_row = ShaftGeometry(*(getattr(g, f.name)[:1] for f in dataclasses.fields(g)))
    shifts = np.full((rows, 9), 1e-12)
    with np.errstate(divide="ignore", invalid="ignore"):
        batch = estimator.estimate_from_geometry(shifts, g)
        one = estimator.estimate_from_geometry(shifts[0], one_row)
    assert np.isnan(batch.tip_force_in_tip).any() or np.isinf(batch.tip_force_in_tip).any()
    for f in dataclasses.fields(batch):
        same(getattr(one, f.name), getattr(batch, f.name)[:1], f.name)
