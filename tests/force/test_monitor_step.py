"""ForceMonitor's step in the C++ core against the Python step it replaced
(:class:`~sheris.force.monitor.PythonStepMonitor`, the oracle): on fuzzed streams with faults
injected mid-run (every kind, several at once, NaN/inf/saturated readings, configurations out
of the joint limits, declared-dead gratings, averaged samples, resets), every field of every
estimate, the faults (kind, sample, statistic), the statistics and the whole state are equal
bit for bit, sample by sample."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sheris.force import ForceMonitor
from sheris.force.campaign import FAULT_KINDS, fault_run
from sheris.force.estimator import ForceEstimate
from sheris.force.monitor import PythonStepMonitor

FIELDS = [f.name for f in dataclasses.fields(ForceEstimate)]
STATE = ("_A", "_C", "_level", "_trend", "_seen", "_sums", "_repeats", "_faulty")


def same(a, b, what):
    a, b = np.asarray(a), np.asarray(b)
    assert a.shape == b.shape and a.dtype == b.dtype, what
    # bit for bit: the same bytes (NaN payloads and signed zeros included)
    assert a.tobytes() == b.tobytes(), (what, a, b)


def check_stream(core, oracle, shifts, q, n_averaged=1):
    """Step both monitors through the stream (q one per sample or one for all)."""
    assert core._native and not oracle._native
    for i in range(len(shifts)):
        qi = q[i] if q.ndim == 2 else q
        a, b = core.step(shifts[i], qi, n_averaged), oracle.step(shifts[i], qi, n_averaged)
        for name in FIELDS:
            same(getattr(a, name), getattr(b, name), f"{name} at sample {i}")
        for name in STATE:
            same(getattr(core, name), getattr(oracle, name), f"{name} at sample {i}")
        same(np.array(core._previous), np.array(oracle._previous), f"previous at sample {i}")
        assert core.samples == oracle.samples
    assert list(core.faults.items()) == list(oracle.faults.items())
    same(core.statistics, oracle.statistics, "statistics")
    return core.faults


def faulty_stream(sensor, rng, samples=240, n_averaged=1):
    """A fault run of a random kind and grating, with up to two more faults of other gratings
    at later onsets, and a few NaN, inf and saturated readings."""
    kind = FAULT_KINDS[rng.integers(len(FAULT_KINDS))]
    run = fault_run(sensor, rng, kind, int(rng.integers(9)), samples=samples,
                    onset=int(rng.integers(20, samples // 2)), n_averaged=n_averaged)
    x = run.shifts.copy()
    sigma = sensor.params.averaged_noise_std(n_averaged)
    for _ in range(int(rng.integers(0, 3))):
        k, t0 = int(rng.integers(9)), int(rng.integers(30, samples))
        what = rng.integers(4)
        if what == 0:
            x[t0:, k] = 0.0
        elif what == 1:
            x[t0:, k] = x[t0, k]
        elif what == 2:
            x[t0:, k] += rng.choice([-1, 1]) * sigma * rng.uniform(5, 500)
        else:
            x[t0:, k] += sigma * rng.uniform(-2, 2) * np.arange(1, samples - t0 + 1)
    glitches = rng.random(x.shape) < 0.004
    x[glitches] = rng.choice([np.nan, np.inf, -np.inf, 1.0, -1.0], glitches.sum())
    return run, x


@pytest.mark.parametrize("seed", range(6))
def test_the_core_step_equals_the_python_step_on_faulty_streams(sensor, estimator, seed):
    rng = np.random.default_rng([2026, seed])
    core, oracle = ForceMonitor(estimator), PythonStepMonitor(estimator)
    kinds = set()
    for _ in range(2):  # a reset between streams forgets alike
        run, x = faulty_stream(sensor, rng)
        kinds |= {f.kind for f in check_stream(core, oracle, x, run.q).values()}
        core.reset(), oracle.reset()
    assert kinds  # the streams did declare faults


def test_moving_configurations_out_of_the_limits_and_dead_gratings(robot, sensor, estimator):
    """The configuration changes every sample, some samples past a joint limit (no evidence
    there), two gratings declared dead, and 5-sample means (another sigma)."""
    rng = np.random.default_rng(77)
    run, x = faulty_stream(sensor, rng, samples=200, n_averaged=5)
    q = np.tile(run.q, (len(x), 1)) + rng.normal(0.0, 1e-4, (len(x), 7))
    out = rng.random(len(x)) < 0.05
    q[out, 0] = robot.upper[0] + 1e-3
    kwargs = dict(dead_gratings=[2, 7], window=20.0, threshold=30.0, warmup=10)
    check_stream(ForceMonitor(estimator, **kwargs), PythonStepMonitor(estimator, **kwargs),
                 x, q, n_averaged=5)


@settings(max_examples=12, deadline=None)
@given(seed=st.integers(0, 2 ** 32 - 1), stuck=st.integers(2, 8),
       isolation=st.floats(0.0, 8.0), baseline=st.floats(5.0, 100.0))
def test_property_any_stream_any_settings(sensor, estimator, seed, stuck, isolation, baseline):
    rng = np.random.default_rng(seed)
    run, x = faulty_stream(sensor, rng, samples=120)
    kwargs = dict(stuck_samples=stuck, isolation=isolation, baseline=baseline)
    check_stream(ForceMonitor(estimator, **kwargs), PythonStepMonitor(estimator, **kwargs),
                 x, run.q)


def test_a_subclass_overriding_a_stage_runs_the_python_step(estimator):
    class Custom(ForceMonitor):
        def _evidence(self, x, q, sigma, bad):
            super()._evidence(x, q, sigma, bad)

    assert ForceMonitor(estimator)._native
    assert not Custom(estimator)._native and not PythonStepMonitor(estimator)._native


def test_bad_input_is_named_and_leaves_the_state_alone(sensor, estimator):
    rng = np.random.default_rng(5)
    run, x = faulty_stream(sensor, rng, samples=60)
    m = ForceMonitor(estimator)
    for i in range(40):
        m.step(x[i], run.q)
    before = {name: getattr(m, name).copy() for name in STATE}
    q_nan = run.q.copy()
    q_nan[3] = np.nan
    for shifts, q, match in ((x[0], q_nan, "q"), (x[0][:8], run.q, "shifts"),
                             (x[0], run.q[:6], "q"), (list(x[0][:3]), run.q, "shifts")):
        with pytest.raises(ValueError, match=match):
            m.step(shifts, q)
    with pytest.raises(ValueError, match="n_averaged"):
        m.step(x[0], run.q, 0)
    assert m.samples == 40
    for name in STATE:
        same(getattr(m, name), before[name], name)
    # lists and (1, 9) rows are taken, as before, with the arrays' numbers
    oracle = PythonStepMonitor(estimator)
    for i in range(40):
        oracle.step(x[i], run.q)
    a = m.step(x[40 - 1].tolist(), run.q.tolist())
    b = oracle.step(x[40 - 1][None], run.q)
    for name in FIELDS:
        same(getattr(a, name), getattr(b, name), name)
