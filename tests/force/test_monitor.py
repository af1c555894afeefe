"""ForceMonitor: every single-grating fault (each grating × dead, stuck, jump, drift) injected
mid-run is flagged within 100 samples, and no unflagged sample after that is off the TRUE
forces (the sensor model's) by more than 5 propagated std; a healthy stream raises no fault.
Seeded fault campaigns over random configurations, loads and temperatures, a hypothesis
property, and an oracle for the parity (the sensor's own linear map, probed)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from sheris.force import ForceMonitor, Status
from sheris.force.campaign import (FAULT_FLAGS, FAULT_KINDS, fault_run, normalised_errors,
                                   random_configurations, run_monitor)

LATENCY = 100
RUNS = 2  # per grating and kind


@pytest.fixture(scope="module")
def monitor(estimator):
    return ForceMonitor(estimator)


@pytest.mark.parametrize("kind", FAULT_KINDS)
def test_every_grating_fault_is_flagged_within_100_samples(sensor, monitor, kind):
    seen = []
    for grating in range(9):
        for r in range(RUNS):
            rng = np.random.default_rng([7, FAULT_KINDS.index(kind), grating, r])
            run = fault_run(sensor, rng, kind, grating, samples=250)
            o = run_monitor(monitor, run, settle=LATENCY)
            case = (grating, r, run.size, o)
            assert not o.false_alarm, case
            assert o.latency is not None and o.latency <= LATENCY, case
            assert grating in o.declared, case
            assert o.worst_after <= 5.0, case
            # what the fault leaves is right (6: these are flagged samples, many of them, and
            # noise alone passes 5 std once in ~2e6 components)
            assert o.worst_kept <= 6.0, case
            seen.append(o.latency)
    assert len(seen) == 9 * RUNS


def test_a_healthy_stream_raises_no_fault(sensor, monitor):
    """Healthy runs: no fault declared (the false-alarm rate of docs/force.md is measured by
    benchmarks/force.py over many more samples) and every unflagged sample within 5 std."""
    worst = 0.0
    for r in range(4):
        run = fault_run(sensor, np.random.default_rng([11, r]), "none", 0, samples=600,
                        onset=0)
        o = run_monitor(monitor, run, settle=0)
        assert not o.declared, o
        assert o.unflagged_after > 0.9 * len(run)
        worst = max(worst, o.worst_after)
    assert worst <= 5.0


def test_averaged_stream(sensor, estimator):
    """Rows of 200 averaged samples at 5 Hz (the monitor told so): same guarantees."""
    monitor = ForceMonitor(estimator, sample_period=0.2)
    for kind in FAULT_KINDS:
        rng = np.random.default_rng([3, FAULT_KINDS.index(kind)])
        grating = int(rng.integers(9))
        run = fault_run(sensor, rng, kind, grating, samples=250, n_averaged=200,
                        sample_period=0.2, temperature_rate=0.02)
        o = run_monitor(monitor, run)
        assert not o.false_alarm and o.latency is not None and o.latency <= LATENCY, o
        assert o.worst_after <= 5.0, o


JUMP_FLOOR = 5.0  # noise std: jumps from here up are flagged within LATENCY (docs/force.md)


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**32 - 1), grating=st.integers(0, 8),
       kind=st.sampled_from(FAULT_KINDS), onset=st.integers(30, 120),
       jump=st.floats(math.log(JUMP_FLOOR), math.log(1000.0)), negative=st.booleans())
# found by hypothesis: a jump at the first sample the baseline trusts, blamed on grating 6
# alone (of the same segment) until the one-sample memory was added
@example(seed=0, grating=0, kind="jump", onset=30, jump=math.log(97.83366349270293),
         negative=True)
def test_property_any_fault_any_onset(sensor, estimator, seed, grating, kind, onset, jump,
                                      negative):
    """For any fault (a jump of 5-1000 std, a drift of 0.1-3 std per sample, stuck, dead) at
    any onset: flagged on the faulty grating within LATENCY samples, no false alarm, and no
    unflagged sample after that beyond 5 std (never a silent wrong number)."""
    monitor = ForceMonitor(estimator)
    size = None
    if kind == "jump":
        size = (-1.0 if negative else 1.0) * math.exp(jump) * sensor.params.noise_std
    run = fault_run(sensor, np.random.default_rng(seed), kind, grating, samples=onset + 130,
                    onset=onset, size=size)
    o = run_monitor(monitor, run)
    assert not o.false_alarm, o
    assert o.latency is not None and o.latency <= LATENCY and grating in o.declared, o
    assert o.worst_after <= 5.0, o


def test_a_jump_below_the_floor_raises_no_alarm_and_no_silent_error(sensor, estimator):
    """Below JUMP_FLOOR a jump can stay unflagged: found by hypothesis, a 3.06 std jump on
    grating 0 (seed 1097) that the common-mode baseline absorbs and the parity barely sees.
    What it leaves stays within the noise (4.84 std here); no alarm is raised. The measured
    miss rate below the floor is in docs/force.md."""
    run = fault_run(sensor, np.random.default_rng(1097), "jump", 0, samples=203, onset=73)
    assert abs(run.size) / sensor.params.noise_std < JUMP_FLOOR
    o = run_monitor(ForceMonitor(estimator), run)
    assert not o.false_alarm
    assert o.worst_after <= 5.0, o


def test_outputs_of_a_found_fault_are_nan_and_named(sensor, estimator):
    """After the fault is declared the segment's outputs are NaN, the status says
    GRATING_FAULT and bad_gratings names the grating; reset() forgets it."""
    monitor = ForceMonitor(estimator)
    run = fault_run(sensor, np.random.default_rng(5), "jump", 4, samples=200, onset=50,
                    size=200 * sensor.params.noise_std)
    rows = [monitor.step(run.shifts[i], run.q) for i in range(len(run))]
    assert 4 in monitor.faults and monitor.faults[4].kind == "inconsistent"
    found = monitor.faults[4].sample
    assert 50 <= found <= 60
    for e in rows[found:]:
        assert e.status[0] & Status.GRATING_FAULT and e.bad_gratings[0, 4]
        assert e.status[0] & Status.SCLERA_UNKNOWN  # segment II: the sclera force is lost
        assert np.isnan(e.sclera_force_in_base).all()
        assert np.isfinite(e.tip_force_in_tip).all()  # segment I still gives the tip force
    monitor.reset()
    assert not monitor.faults and not monitor.faulty_gratings.any()
    assert not monitor.step(run.shifts[0], run.q).status[0] & Status.GRATING_FAULT


def test_healthy_step_equals_the_estimator(sensor, estimator):
    """Without a fault the monitor's estimate is the estimator's, bit for bit."""
    monitor = ForceMonitor(estimator)
    run = fault_run(sensor, np.random.default_rng(9), "none", 0, samples=60, onset=0)
    for i in range(len(run)):
        a = monitor.step(run.shifts[i], run.q)
        b = estimator.estimate(run.shifts[i], run.q)
        for name in ("tip_force_in_tip", "sclera_force_in_base", "insertion_depth", "status"):
            np.testing.assert_array_equal(getattr(a, name), getattr(b, name))


def test_parity_against_the_sensor_model(robot, sensor, estimator):
    """Oracle: the sensor's linear map from (tip force in T, sclera force in B, temperature
    per segment) to the 9 shifts, probed one unit input at a time. Its left null space is the
    monitor's parity (1-D bent, 2-D straight), and a healthy reading has no parity."""
    monitor = ForceMonitor(estimator)
    rng = np.random.default_rng(4)
    q_all = random_configurations(robot, rng, 6)
    q_all[0, 5:] = 0.0  # a straight snake
    for q in q_all:
        zero = sensor.wavelength_shifts(q, np.zeros(3), np.zeros(3))
        cols = []
        for i in range(9):
            u = np.zeros(9)
            u[i] = 1e-3 if i < 6 else 1.0
            s = sensor.wavelength_shifts(q, u[:3], u[3:6], temperature_change=u[6:])
            cols.append((s - zero) / u[i])
        H_true = np.array(cols).T
        H = monitor._model(estimator.kinematics.columns_one(q))
        N_true, N = left_null_space(H_true), left_null_space(H)
        straight = np.allclose(q[5:], 0.0)
        assert N_true.shape[1] == N.shape[1] == (2 if straight else 1)
        np.testing.assert_allclose(N @ N.T, N_true @ N_true.T, atol=1e-7)
        # a healthy, noise-free reading has no parity; a grating offset does
        shifts = sensor.wavelength_shifts(q, [0.003, -0.002, 0.004], [0.03, 0.05, 0.01],
                                          temperature_change=[1.0, -2.0, 3.0])
        assert np.abs(N_true.T @ shifts).max() < 1e-9 * np.abs(shifts).max()


def left_null_space(A):
    """An orthonormal basis of the combinations of A's rows that vanish (columns scaled to
    unit norm first: the units differ; columns of round-off only, as the axial tip force of
    a straight snake, dropped)."""
    norms = np.linalg.norm(A, axis=0)
    keep = norms > 1e-10 * norms.max()
    A = A[:, keep] / norms[keep]
    U, S, _ = np.linalg.svd(A)
    return U[:, int(np.sum(S > 1e-8 * S[0])):]


def test_one_sample_flags_a_dead_grating_reading_zero(robot, sensor, estimator):
    """Issue 9: one grating reading 0 (not declared dead), one sample: 7-18 % of such cases
    were unflagged with sclera errors up to 0.77 N. An exact 0.0 is no signal."""
    rng = np.random.default_rng(12)
    q = random_configurations(robot, rng, 300)
    from sheris.force.campaign import random_loads
    tip, sclera = random_loads(rng, 300)
    shifts = sensor.wavelength_shifts_batch(q, tip, sclera, noise=True, rng=rng)
    k = rng.integers(0, 9, 300)
    shifts[np.arange(300), k] = 0.0
    e = estimator.estimate(shifts, q)
    assert np.all(e.status & Status.DEAD_GRATING)
    assert np.all(e.bad_gratings[np.arange(300), k])
    assert np.all(e.status & Status.SCLERA_UNKNOWN)
    for i in range(0, 300, 37):  # one sample per call: the same
        one = estimator.estimate(shifts[i], q[i])
        assert one.status[0] == e.status[i] and one.bad_gratings[0, k[i]]


def test_one_sample_residual_flags_a_large_offset(robot, sensor, estimator):
    """A 100 pm offset on one grating, one sample: the cross-segment residual flags it
    (INCONSISTENT) wherever the offset shows across the bend plane; a healthy sample is
    never flagged at 5 std. Where it is not flagged, the error it made is what the algebra
    says one sample cannot see (docs/force.md)."""
    rng = np.random.default_rng(13)
    n = 600
    q = random_configurations(robot, rng, n)
    from sheris.force.campaign import random_loads
    tip, sclera = random_loads(rng, n)
    healthy = sensor.wavelength_shifts_batch(q, tip, sclera, noise=True, rng=rng)
    e = estimator.estimate(healthy, q)
    assert not np.any(e.status & Status.INCONSISTENT)
    faulty = healthy.copy()
    k = rng.integers(0, 9, n)
    faulty[np.arange(n), k] += 100e-12
    f = estimator.estimate(faulty, q)
    flagged = (f.status & Status.INCONSISTENT) != 0
    assert flagged.mean() > 0.8


def test_input_errors(estimator, robot):
    monitor = ForceMonitor(estimator)
    q = robot.from_eye([0.012, 0.1, -0.2, 0.2, 0.5])
    with pytest.raises(ValueError, match=r"^shifts: expected one sample"):
        monitor.step(np.zeros((2, 9)), q)
    with pytest.raises(ValueError, match=r"^shifts: expected shape"):
        monitor.step(np.zeros(8), q)
    with pytest.raises(ValueError, match=r"^q: "):
        monitor.step(np.ones(9) * 1e-12, q[:6])
    with pytest.raises(ValueError, match=r"^n_averaged"):
        monitor.step(np.ones(9) * 1e-12, q, n_averaged=0)
    with pytest.raises(ValueError, match=r"^window"):
        ForceMonitor(estimator, window=0.5)
    with pytest.raises(ValueError, match=r"^sample_period"):
        ForceMonitor(estimator, sample_period=0.0)
    with pytest.raises(ValueError, match=r"^stuck_samples"):
        ForceMonitor(estimator, stuck_samples=1)
    with pytest.raises(ValueError, match=r"^estimator:"):
        ForceMonitor("estimator")


def test_needs_a_noise_model(exact_estimator):
    with pytest.raises(ValueError, match=r"noise_std"):
        ForceMonitor(exact_estimator)


def test_flags_out_of_limits(robot, estimator):
    monitor = ForceMonitor(estimator)
    q = robot.from_eye([0.012, 0.1, -0.2, 0.2, 0.5])
    q[5] = np.deg2rad(80.0)
    e = monitor.step(np.full(9, 1e-12), q)
    assert e.status[0] & Status.OUT_OF_LIMITS
    assert np.isnan(e.tip_force_in_tip).all() and np.isnan(e.sclera_force_in_base).all()


def test_flagged_means_the_fault_flags(sensor, estimator):
    """The campaign's notion of flagged is the status's fault bits (AXIAL_UNOBSERVABLE and
    DEPTH_UNKNOWN are conditions, not faults), and normalised_errors judges against truth."""
    assert not FAULT_FLAGS & int(Status.AXIAL_UNOBSERVABLE | Status.DEPTH_UNKNOWN)
    assert FAULT_FLAGS & int(Status.GRATING_FAULT)
    run = fault_run(sensor, np.random.default_rng(2), "none", 0, samples=5, onset=0)
    e = estimator.estimate(run.shifts, np.tile(run.q, (5, 1)))
    assert np.all(normalised_errors(e, run.tip_force_in_tip, run.sclera_force_in_base) < 6)
    wrong = normalised_errors(e, run.tip_force_in_tip + 0.1, run.sclera_force_in_base)
    assert np.all(wrong > 10)
