"""Faults never give a silent wrong number: non-finite, saturated and dead gratings, drift, the
trocar outside the segments' layout, a contact where the kinematics does not put it; status
names; input errors."""

from __future__ import annotations

import numpy as np
import pytest

from sheris.force import ForceEstimate, Status, format_status, status_names
from sheris.force.campaign import random_configurations, random_loads
from sheris.force.geometry import ShaftGeometry
from sheris.force.params import SEGMENT_GRATINGS
from sheris.force.status import detect_dead_gratings

from .conftest import PM, lateral_part

TIP = np.array([0.003, -0.002, 0.004])
SCLERA = np.array([0.03, 0.05, 0.0])


@pytest.fixture(scope="module")
def case(robot, sensor):
    q = robot.from_eye([0.012, 0.1, -0.2, 0.2, 0.5])
    return q, sensor.wavelength_shifts(q, TIP, SCLERA)


def estimate(estimator, q, rows, **kw):
    return estimator.estimate(np.array(rows), q, n_averaged=200, **kw)


def assert_tip(e, i, known):
    assert np.isfinite(e.tip_force_in_tip[i]).all() == known
    assert bool(e.status[i] & Status.TIP_UNKNOWN) != known


def assert_sclera(e, i, known):
    assert np.isfinite(e.sclera_force_in_base[i]).all() == known
    assert bool(e.status[i] & Status.SCLERA_UNKNOWN) != known
    if not known:
        assert e.status[i] & Status.DEPTH_UNKNOWN and np.isnan(e.insertion_depth[i])
        assert e.status[i] & Status.AXIAL_UNOBSERVABLE


@pytest.mark.parametrize("value, flag", [(np.nan, Status.NONFINITE), (np.inf, Status.NONFINITE),
                                         (-np.inf, Status.NONFINITE),
                                         (2.0e-9, Status.SATURATED), (-2.5e-9, Status.SATURATED)])
def test_bad_grating_invalidates_what_depends_on_it(estimator, case, value, flag):
    q, good = case
    rows = np.tile(good, (4, 1))
    rows[1, 3] = value  # segment I (grating 3): nothing can be estimated
    rows[2, 4] = value  # segment II: the tip's lateral part still holds
    rows[3, 8] = value  # segment III
    e = estimate(estimator, q, rows)
    ok = estimate(estimator, q, rows[:1])
    assert e.status[0] == ok.status[0] and not (e.status[0] & flag)
    assert all(e.status[i] & flag for i in (1, 2, 3))
    assert e.bad_gratings[1].tolist() == [k == 3 for k in range(9)]
    assert_tip(e, 1, False)
    assert_sclera(e, 1, False)
    for i in (2, 3):
        assert_tip(e, i, True)
        assert_sclera(e, i, False)
        np.testing.assert_allclose(e.tip_force_in_tip[i], projected(ok, 0), atol=1e-12)


def projected(e, i):
    tip, lever = TIP, e.lever_direction_in_tip[i]
    return tip - tip @ lever * lever


def test_dead_grating_mask_and_detection(sensor, estimator, case):
    q, good = case
    e = estimate(estimator, q, [good], dead_gratings=[7])
    assert e.status[0] & Status.DEAD_GRATING
    assert_tip(e, 0, True)
    assert_sclera(e, 0, False)
    mask = np.zeros(9, dtype=bool)
    mask[0] = True
    e = estimate(estimator, q, [good], dead_gratings=mask)
    assert_tip(e, 0, False)
    # a stuck grating shows no interrogator noise in a window of raw samples
    window = sensor.wavelength_shifts_batch(np.tile(q, (50, 1)), TIP, SCLERA, noise=True,
                                            rng=np.random.default_rng(2))
    window[:, 5] = 1.234e-10
    window[:, 2] = np.nan
    dead = detect_dead_gratings(window, sensor.params.noise_std)
    assert dead.tolist() == [k in (2, 5) for k in range(9)]


def test_drift_beyond_the_limit_is_flagged(sensor, estimator, case):
    q, _ = case
    limit = estimator.params.estimator.drift_limit
    t = limit / sensor.params.temperature_coefficient
    rows = [sensor.wavelength_shifts(q, TIP, SCLERA, temperature_change=[0.0, 0.9 * t, 0.0]),
            sensor.wavelength_shifts(q, TIP, SCLERA, temperature_change=[0.0, 1.1 * t, 0.0])]
    e = estimate(estimator, q, rows)
    assert not e.status[0] & Status.DRIFT and e.status[1] & Status.DRIFT
    # drift is a warning: the common mode is still removed exactly
    np.testing.assert_allclose(e.sclera_force_in_base[1], e.sclera_force_in_base[0], atol=1e-12)


def test_a_faulty_grating_is_not_read_as_drift(robot, sensor, estimator):
    """The common mode of a segment with a faulty grating is unknown: its two good gratings'
    lateral signal must not raise DRIFT, while a real drift elsewhere still does."""
    q = robot.from_eye([0.004, 0.0, 0.0, 0.0, 0.0])
    x_s = estimator.kinematics.geometry(q).R_base_snake_base[0, :, 0]
    big = sensor.wavelength_shifts(q, TIP, 0.15 * x_s)  # M_y: fibre 0 +1, fibres 1, 2 -1/2
    rows = np.tile(big, (2, 1))
    rows[:, 2] = np.nan  # segment III (gratings 2, 5, 8) loses fibre 0
    assert abs(np.mean(np.nan_to_num(rows[0, [2, 5, 8]]))) > estimator.params.estimator.drift_limit
    t = 1.1 * estimator.params.estimator.drift_limit / sensor.params.temperature_coefficient
    rows[1] += sensor.wavelength_shifts(q, np.zeros(3), np.zeros(3), temperature_change=[t, 0, 0])
    e = estimate(estimator, q, rows)
    assert e.status[0] & Status.NONFINITE and not e.status[0] & Status.DRIFT
    assert e.status[1] & Status.DRIFT


def test_trocar_outside_the_segment_layout(robot, sensor, estimator):
    # barely inserted: the trocar is distal of segment I, which the sclera then loads
    shallow = robot.from_eye([0.001, 0.1, -0.2, 0.2, 0.5])
    e = estimate(estimator, shallow, [sensor.wavelength_shifts(shallow, TIP, SCLERA)])
    assert e.status[0] & Status.SEGMENT_I_OUTSIDE_EYE
    assert_tip(e, 0, False)
    assert_sclera(e, 0, False)
    # the trocar proximal of segment II: the sclera force loads only segment III
    deep = robot.from_eye([0.027, 0.0, 0.0, 0.2, 0.5])
    e = estimate(estimator, deep, [sensor.wavelength_shifts(deep, TIP, SCLERA)])
    assert e.status[0] & Status.SEGMENT_II_INSIDE_EYE
    assert_tip(e, 0, True)
    assert_sclera(e, 0, False)


def test_contact_away_from_the_kinematic_trocar_is_flagged(robot, sensor, estimator):
    snake = robot.params.snake.length
    real = ShaftGeometry.straight(snake, [0.012, 0.012])
    shifts = sensor.shifts_from_geometry(real, TIP, SCLERA, noise=True,
                                         rng=np.random.default_rng(1), n_averaged=200)
    e = estimator.estimate_from_geometry(shifts, ShaftGeometry.straight(snake, [0.012, 0.014]),
                                         n_averaged=200)
    assert not e.status[0] & Status.CONTACT_MISMATCH
    assert e.status[1] & Status.CONTACT_MISMATCH
    # the sensed depth is the real one either way
    np.testing.assert_allclose(e.insertion_depth, 0.012, atol=5 * e.insertion_depth_std.max())


def test_status_names():
    assert status_names(0) == () and format_status(0) == "OK"
    code = Status.NONFINITE | Status.DEPTH_UNKNOWN | Status.SCLERA_UNKNOWN
    assert status_names(code) == ("NONFINITE", "DEPTH_UNKNOWN", "SCLERA_UNKNOWN")
    assert format_status(int(code)) == "NONFINITE|DEPTH_UNKNOWN|SCLERA_UNKNOWN"
    assert len({int(f) for f in Status}) == len(Status)  # one bit each


@pytest.mark.parametrize("call, match", [
    (lambda e, q: e.estimate(np.zeros(8), q), r"^shifts: expected shape"),
    (lambda e, q: e.estimate([["a"] * 9], q), r"^shifts: expected an \(N, 9\) array"),
    (lambda e, q: e.estimate(np.zeros((3, 9)), np.tile(q, (2, 1))),
     r"^q: expected one configuration, \(7,\) or \(1, 7\), or one per sample, \(3, 7\) "
     r"\(got 2 configurations for 3 samples\)$"),
    (lambda e, q: e.estimate(np.zeros((1, 9)), np.tile(q, (2, 1))),
     r"^q: expected one configuration, \(7,\) or \(1, 7\), or one per sample, \(1, 7\) "
     r"\(got 2 configurations for 1 sample\)$"),
    (lambda e, q: e.estimate_from_geometry(np.zeros((3, 9)), e.kinematics.geometry(
        np.tile(q, (2, 1)))), r"^geometry: expected one row or one per sample \(3\) "
     r"\(got 2 rows for 3 samples\)$"),
    (lambda e, q: e.estimate(np.zeros((0, 9)), q), r"^shifts: expected at least one sample"),
    (lambda e, q: e.estimate(np.zeros(9), q, n_averaged=0), r"^n_averaged"),
    (lambda e, q: e.estimate(np.zeros(9), q, n_averaged=2.5), r"^n_averaged"),
    (lambda e, q: e.estimate(np.zeros(9), q, dead_gratings=[9]), r"^dead_gratings"),
    (lambda e, q: e.estimate(np.zeros(9), q, dead_gratings=np.ones(8, bool)), r"^dead_gratings"),
    (lambda e, q: e.estimate(np.zeros(9), np.r_[q[:6], np.nan]), r"^q: must be finite"),
])
def test_input_errors(estimator, case, call, match):
    with pytest.raises(ValueError, match=match):
        call(estimator, case[0])


def test_detect_dead_gratings_errors():
    with pytest.raises(ValueError, match="samples"):
        detect_dead_gratings(np.zeros((1, 9)), 1.5 * PM)
    with pytest.raises(ValueError, match="noise_std"):
        detect_dead_gratings(np.zeros((5, 9)), 0.0)


def test_flags_and_outputs_agree_on_random_faults(robot, sensor, estimator):
    """Over random configurations (straight snakes, barely and deeply inserted), loads and
    faulty gratings, every documented flag matches the outputs it governs."""
    rng = np.random.default_rng(8)
    n = 600
    q = random_configurations(robot, rng, n, dist=(0.0005, 0.028))
    q[:60, 5:] = 0.0  # straight snakes
    tip, sclera = random_loads(rng, n)
    shifts = sensor.wavelength_shifts_batch(q, tip, sclera)
    faulty = rng.random((n, 9)) < 0.03
    shifts[faulty] = rng.choice([np.nan, np.inf, 3e-9], faulty.sum())
    e = estimator.estimate(shifts, q, n_averaged=200)
    g = estimator.kinematics.geometry(q)

    def has(flag):
        return (e.status & int(flag)) != 0

    a_I, a_II, _ = sensor.params.segment_positions
    seg_bad = np.stack([faulty[:, list(i)].any(1) for i in SEGMENT_GRATINGS], 1)
    np.testing.assert_array_equal(e.bad_gratings, faulty)
    assert not has(Status.DRIFT).any()  # no temperature, zero-sum matrices: no common mode
    np.testing.assert_array_equal(has(Status.SEGMENT_I_OUTSIDE_EYE), g.dist <= a_I)
    np.testing.assert_array_equal(has(Status.SEGMENT_II_INSIDE_EYE), g.dist >= a_II)
    tip_unknown = seg_bad[:, 0] | (g.dist <= a_I)
    sclera_unknown = tip_unknown | seg_bad[:, 1] | seg_bad[:, 2] | (g.dist >= a_II)
    np.testing.assert_array_equal(has(Status.TIP_UNKNOWN), tip_unknown)
    np.testing.assert_array_equal(has(Status.SCLERA_UNKNOWN), sclera_unknown)
    np.testing.assert_array_equal(np.isnan(e.tip_force_in_tip).any(1), tip_unknown)
    np.testing.assert_array_equal(np.isnan(e.sclera_force_in_base).any(1), sclera_unknown)
    np.testing.assert_array_equal(np.isnan(e.insertion_depth), has(Status.DEPTH_UNKNOWN))
    np.testing.assert_array_equal(np.isnan(e.contact_point_in_base).any(1),
                                  has(Status.DEPTH_UNKNOWN))
    assert np.all(has(Status.DEPTH_UNKNOWN)[sclera_unknown])
    np.testing.assert_array_equal(e.axial_observable, ~has(Status.AXIAL_UNOBSERVABLE))
    assert np.all(e.axial_std[e.axial_observable] <= estimator.params.estimator.axial_std_limit)
    straight = np.hypot(*g.tip_in_snake_base[:, :2].T) < 1e-9  # round-off off the axis
    np.testing.assert_array_equal(np.isinf(e.axial_std), straight & ~sclera_unknown)
    np.testing.assert_array_equal(np.isnan(e.axial_std), sclera_unknown)
    assert (straight & ~sclera_unknown).sum() > 10 and e.axial_observable.sum() > 50
    # the values that remain are exact (noise-free): full or lateral-only tip force, sclera
    lever = e.lever_direction_in_tip
    want = np.where(e.axial_observable[:, None], tip, lateral_part(tip, lever))
    known = ~tip_unknown
    np.testing.assert_allclose(e.tip_force_in_tip[known], want[known], atol=1e-12)
    lateral = lateral_part(sclera, g.shaft_axis_in_base)
    np.testing.assert_allclose(e.sclera_force_in_base[~sclera_unknown],
                               lateral[~sclera_unknown], atol=1e-12)


def test_configuration_outside_the_joint_limits_is_flagged(robot, sensor, estimator):
    """Issue 9: the snake at 80° (limit 45°) was estimated without a flag. The estimator runs
    on measured q, so it flags OUT_OF_LIMITS and invents no number; one sample per call, a
    batch and one configuration for many samples agree."""
    q_ok = robot.from_eye([0.012, 0.1, -0.2, 0.2, 0.5])
    shifts = sensor.wavelength_shifts(q_ok, TIP, SCLERA, noise=True, rng=np.random.default_rng(3))
    q_out = q_ok.copy()
    q_out[5] = np.deg2rad(80.0)
    assert q_out[5] > robot.upper[5]
    q_low = q_ok.copy()
    q_low[0] = robot.lower[0] - 1e-3  # a stage past its travel
    for q in (q_out, q_low):
        pair = estimator.estimate(np.tile(shifts, (2, 1)), np.stack([q_ok, q]))
        second = ForceEstimate(**{k: getattr(pair, k)[1:] for k in vars(pair)})
        for e in (estimator.estimate(shifts, q), estimator.estimate(np.tile(shifts, (3, 1)), q),
                  second):
            assert np.all(e.status & Status.OUT_OF_LIMITS)
            assert np.all(e.status & Status.TIP_UNKNOWN) and np.all(e.status & Status.SCLERA_UNKNOWN)
            for name in ("tip_force_in_tip", "tip_force_std_in_tip", "sclera_force_in_base",
                         "insertion_depth", "contact_point_in_base", "axial_std"):
                assert np.isnan(getattr(e, name)).all(), name
            assert not e.axial_observable.any()
    inside = estimator.estimate(np.tile(shifts, (2, 1)), np.stack([q_ok, q_out]))
    assert not inside.status[0] & Status.OUT_OF_LIMITS
    assert np.isfinite(inside.tip_force_in_tip[0]).all()
    at_limit = q_ok.copy()
    at_limit[5] = robot.upper[5]  # the limit itself is inside
    assert not estimator.estimate(shifts, at_limit).status[0] & Status.OUT_OF_LIMITS
