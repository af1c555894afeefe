"""ForceMonitor's evidence in the C++ core against its numpy oracle (``evidence_numpy``): the
same increments, common modes and usable segments to round-off on random samples, bad-grating
sets and baseline states; and monitors built on each flag the same faults at the same samples
on fault runs of every kind."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sheris import _core
from sheris.force import ForceMonitor
from sheris.force.campaign import FAULT_KINDS, fault_run, random_configurations, random_loads
from sheris.force.estimator import dead_bits


class NumpyEvidenceMonitor(ForceMonitor):
    """The monitor with the numpy evidence: the oracle."""

    def _evidence(self, x, q, sigma, bad):
        self._update(~bad, *self.evidence_numpy(x, self.estimator.kinematics.columns_one(q),
                                                sigma, bad))


def core_evidence(monitor, x, q, sigma, bad):
    seen = monitor._seen
    warm = sum(1 << j for j in range(3) if seen[j] >= monitor.warmup)
    out = np.empty(24)
    ok = _core.fbg_monitor_evidence(
        monitor.estimator._core, monitor._core, out, x, q, sigma, dead_bits(bad), warm,
        *(monitor._level + monitor._trend).tolist(),
        *np.minimum(seen, monitor.baseline).tolist())
    assert ok
    good = ~bad
    return out[:9][good], out[9:18][good], out[18:21], [j for j in range(3) if out[21 + j]]


def check_same(monitor, x, q, sigma, bad):
    dA, dC, c, usable = core_evidence(monitor, x, q, sigma, bad)
    rA, rC, rc, rusable = monitor.evidence_numpy(
        x, monitor.estimator.kinematics.columns_one(q), sigma, bad)
    assert usable == rusable
    scale = max(1.0, float(np.abs(rA).max(initial=0.0)))
    np.testing.assert_allclose(dA, rA, rtol=1e-9, atol=1e-9 * scale)
    np.testing.assert_allclose(dC, rC, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(c, rc, rtol=1e-9, atol=1e-21)


@pytest.fixture(scope="module")
def monitor(estimator):
    return ForceMonitor(estimator)


@settings(max_examples=120, deadline=None)
@given(seed=st.integers(0, 2 ** 32 - 1), n_bad=st.integers(0, 4), straight=st.booleans(),
       seen=st.lists(st.integers(0, 200), min_size=3, max_size=3))
def test_core_evidence_equals_numpy(robot, sensor, monitor, seed, n_bad, straight, seen):
    rng = np.random.default_rng(seed)
    q = random_configurations(robot, rng, 1, dist=(0.0005, 0.03))[0]
    if straight:
        q[5:] = 0.0
    tip, sclera = random_loads(rng, 1)
    x = sensor.wavelength_shifts(q, tip[0], sclera[0], temperature_change=rng.uniform(-5, 5, 3),
                                 noise=True, rng=rng)
    x[rng.integers(9)] += rng.choice([0.0, 30e-12])  # sometimes a jump
    bad = np.zeros(9, dtype=bool)
    bad[rng.choice(9, n_bad, replace=False)] = True
    monitor.reset()
    monitor._seen[:] = seen
    monitor._level[:] = rng.normal(0.0, 1e-11, 3)
    monitor._trend[:] = rng.normal(0.0, 1e-14, 3)
    check_same(monitor, x, q, 1.5e-12, bad)


@pytest.mark.parametrize("kind", FAULT_KINDS)
def test_core_and_numpy_monitors_flag_alike(sensor, estimator, kind):
    core, oracle = ForceMonitor(estimator), NumpyEvidenceMonitor(estimator)
    for grating in (0, 4, 8):
        rng = np.random.default_rng([7, FAULT_KINDS.index(kind), grating])
        run = fault_run(sensor, rng, kind, grating, samples=200, onset=int(rng.integers(30, 120)))
        core.reset(), oracle.reset()
        for i in range(len(run.shifts)):
            a, b = core.step(run.shifts[i], run.q), oracle.step(run.shifts[i], run.q)
            assert int(a.status[0]) == int(b.status[0]), i
            np.testing.assert_array_equal(a.bad_gratings, b.bad_gratings)
        assert {k: (f.kind, f.sample) for k, f in core.faults.items()} == \
            {k: (f.kind, f.sample) for k, f in oracle.faults.items()}
        np.testing.assert_allclose(core.statistics, oracle.statistics, rtol=1e-7, atol=1e-9)
