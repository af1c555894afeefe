"""The estimator: exact noise-free round trips, statistics with 1.5 pm noise and 200-sample
averaging against the propagated std, temperature, observability and depth conditions."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sheris.force import Status
from sheris.force.campaign import random_configurations
from sheris.force.closed_form import RHO_EPS
from sheris.force.geometry import ShaftGeometry
from sheris.force.params import SEGMENT_GRATINGS

from .conftest import PM, lateral_part


def truth(estimator, q, tip, sclera):
    g = estimator.kinematics.geometry(q)
    return g, lateral_part(sclera, g.shaft_axis_in_base)


def projected(tip, lever):
    """The tip force without its component along the lever (what segment I alone gives)."""
    return lateral_part(tip, lever)


# ---- noise-free round trips -----------------------------------------------------------------

eye_coordinates = st.tuples(
    st.floats(0.003, 0.022), st.floats(-0.4, 0.4), st.floats(-0.4, 0.4),
    st.floats(-0.78, 0.78), st.floats(-0.78, 0.78))
force = st.tuples(*[st.floats(-0.01, 0.01)] * 3)
sclera_force = st.tuples(*[st.floats(-0.08, 0.08)] * 3)  # |F| <= 0.14 N: inside the band


@settings(max_examples=200, deadline=None)
@given(q_eye=eye_coordinates, tip=force, sclera=sclera_force)
def test_noise_free_round_trip(robot, sensor, noise_free_input_estimator, exact_estimator, q_eye,
                               tip, sclera):
    estimator = noise_free_input_estimator  # noise-free shifts can read an exact 0.0
    q = robot.from_eye(np.array(q_eye))
    tip, sclera = np.array([tip]), np.array([sclera])
    shifts = sensor.wavelength_shifts(q, tip[0], sclera[0])[None]
    g, sclera_lat = truth(estimator, q[None], tip, sclera)
    e = estimator.estimate(shifts, q)
    assert e.status[0] & (Status.SATURATED | Status.SCLERA_UNKNOWN) == 0
    # a tip within RHO_EPS of the shaft axis is solved as a straight snake: the moment of the
    # tip force about that offset then reads as a lateral force of |F| offset / lever_I
    offset = np.hypot(*g.tip_in_snake_base[0, :2])
    atol = 1e-12 + (2.0 * np.linalg.norm(tip) * offset / estimator.lever_I
                    if offset < RHO_EPS else 0.0)
    np.testing.assert_allclose(e.sclera_force_in_base, sclera_lat, atol=atol)
    if e.axial_observable[0]:
        np.testing.assert_allclose(e.tip_force_in_tip, tip, atol=1e-12)
    else:  # the lateral-only estimate is exactly the part perpendicular to the lever
        assert e.status[0] & Status.AXIAL_UNOBSERVABLE
        np.testing.assert_allclose(e.tip_force_in_tip, projected(tip, e.lever_direction_in_tip),
                                   atol=atol)
    # with a zero noise model every bent configuration (tip off the axis by 10 µm or more)
    # resolves the full tip force
    x = exact_estimator.estimate(shifts, q)
    assert x.axial_observable[0] or offset < 1e-5
    assert not x.axial_observable[0] or offset > 0.0
    if x.axial_observable[0]:
        np.testing.assert_allclose(x.tip_force_in_tip, tip, atol=1e-9)  # round-off / |p_xy|
    if e.depth_known[0]:
        # exact but for the bounded share of the unobserved tip component, inside its std
        err = abs(e.insertion_depth[0] - q_eye[0])
        assert err <= 1e-9 + e.insertion_depth_std[0] * np.linalg.norm(tip) / 0.05
        np.testing.assert_allclose(e.contact_point_in_base[0],
                                   g.point_on_shaft_in_base(q_eye[0])[0], atol=1e-9 + err)
    assert e.kinematic_insertion_depth[0] == pytest.approx(q_eye[0], abs=1e-15)
    for name in ("tip_force_in_tip", "tip_force_std_in_tip", "sclera_force_in_base",
                 "lever_direction_in_tip"):
        assert np.all(np.isfinite(getattr(e, name))), name


def test_batch_over_configurations_equals_one_by_one(sensor, estimator, samples):
    q, tip, sclera = (a[:40] for a in samples)
    shifts = sensor.wavelength_shifts_batch(q, tip, sclera)
    batch = estimator.estimate(shifts, q, n_averaged=200)
    for i in (0, 7, 39):
        one = estimator.estimate(shifts[i], q[i], n_averaged=200)
        for name in ("tip_force_in_tip", "sclera_force_in_base", "insertion_depth",
                     "tip_force_std_in_tip", "axial_std"):
            np.testing.assert_allclose(getattr(one, name)[0], getattr(batch, name)[i],
                                       rtol=1e-12, atol=1e-18, err_msg=name)
        assert one.status[0] == batch.status[i]
    # one configuration for all samples, as (7,) or (1, 7)
    flat, row = (estimator.estimate(shifts, qq, n_averaged=200) for qq in (q[0], q[:1]))
    for name in ("tip_force_in_tip", "sclera_force_in_base", "status"):
        np.testing.assert_array_equal(getattr(flat, name), getattr(row, name), err_msg=name)


def test_seed_no_torsion_equation_is_dependent(estimator, samples):
    """The seed's three equations for the tip force from segment I, (M_I)_x, (M_I)_y measured
    and (p_It x F)_z = 0, have rank 2 for every configuration: p_It . (p_It x F) = 0."""
    g = estimator.kinematics.geometry(samples[0][:50])
    a_I = estimator.params.segment_positions[0]
    for p in g.tip_in_snake_base + [0.0, 0.0, a_I]:
        cross = np.array([[0, -p[2], p[1]], [p[2], 0, -p[0]], [-p[1], p[0], 0]])
        assert np.linalg.matrix_rank(cross, tol=1e-12 * np.abs(cross).max()) == 2


def test_the_tip_force_along_the_lever_is_invisible_to_segment_I(robot, sensor, estimator,
                                                                 samples):
    """``lever_direction_in_tip`` is segment I -> tip (oracle: Robot.link_frames); a tip force
    along it moves no segment I grating and leaves the lateral-only estimate unchanged; the
    seed's torsion row is -(p_x row_x + p_y row_y) / p_z with p_z > 0, and with the seed's
    literal model (segment I reads (F_x, F_y)) its three equations have rank 2 as well."""
    q, tip, sclera = (a[:40] for a in samples)
    a_I = sensor.params.segment_positions[0]
    lever_in_tip = np.empty((len(q), 3))
    for i in range(len(q)):
        frames = robot.link_frames(q[i])
        S = frames[robot.frame_names.index("snake_base")]
        T = frames[robot.frame_names.index("tip")]
        v = T[:3, :3].T @ (T[:3, 3] - (S[:3, 3] - a_I * S[:3, 2]))
        lever_in_tip[i] = v / np.linalg.norm(v)
    e = estimator.estimate(sensor.wavelength_shifts_batch(q, tip, sclera), q, n_averaged=200)
    np.testing.assert_allclose(e.lever_direction_in_tip, lever_in_tip, atol=1e-12)
    pushed = sensor.wavelength_shifts_batch(q, tip + 0.01 * lever_in_tip, sclera)
    clean = sensor.wavelength_shifts_batch(q, tip, sclera)
    seg_I = list(SEGMENT_GRATINGS[0])
    np.testing.assert_allclose(pushed[:, seg_I], clean[:, seg_I], rtol=0, atol=1e-9 * PM)
    assert np.abs(pushed - clean).max() > 10 * PM  # segments II, III do see it
    e2 = estimator.estimate(pushed, q, n_averaged=200)
    np.testing.assert_allclose(projected(e2.tip_force_in_tip, lever_in_tip),
                               projected(e.tip_force_in_tip, lever_in_tip), atol=1e-12)
    g = estimator.kinematics.geometry(q)
    for p in g.tip_in_snake_base + [0.0, 0.0, a_I]:
        cross = np.array([[0, -p[2], p[1]], [p[2], 0, -p[0]], [-p[1], p[0], 0]])
        assert p[2] > 0.004
        np.testing.assert_allclose(cross[2], -(p[0] * cross[0] + p[1] * cross[1]) / p[2],
                                   atol=1e-18)
        literal = np.array([[1.0, 0, 0], [0, 1.0, 0], [-p[1], p[0], 0]])
        assert np.linalg.matrix_rank(literal) == 2


# ---- noise: errors within the propagated std ------------------------------------------------

def test_200_sample_averages_stay_within_the_propagated_std(sensor, estimator, samples):
    q, tip, sclera = (a[:150] for a in samples)
    n, reps = len(q), 200
    rng = np.random.default_rng(11)
    raw = sensor.wavelength_shifts_batch(np.repeat(q, reps, axis=0), np.repeat(tip, reps, 0),
                                         np.repeat(sclera, reps, 0), noise=True, rng=rng)
    shifts = raw.reshape(n, reps, 9).mean(axis=1)  # what the interrogator reports
    e = estimator.estimate(shifts, q, n_averaged=reps)
    clean = estimator.estimate(sensor.wavelength_shifts_batch(q, tip, sclera), q,
                               n_averaged=reps)
    _, sclera_lat = truth(estimator, q, tip, sclera)
    same = e.axial_observable == clean.axial_observable
    assert same.mean() > 0.95
    expected_tip = np.where(e.axial_observable[:, None], tip,
                            projected(tip, e.lever_direction_in_tip))
    z_scores = {
        "tip": ((e.tip_force_in_tip - expected_tip) / e.tip_force_std_in_tip)[same],
        "sclera": (e.sclera_force_in_base - sclera_lat) / e.sclera_force_std_in_base,
    }
    known = e.depth_known & clean.depth_known
    z_scores["depth"] = ((e.insertion_depth - clean.insertion_depth)
                         / e.insertion_depth_std)[known]
    for name, z in z_scores.items():
        z = z[np.isfinite(z)]
        assert len(z) > 100, name
        assert np.abs(z).max() < 5.0, name       # every sample within 5 sigma
        assert 0.85 < np.sqrt(np.mean(z ** 2)) < 1.15, name  # and the std is the right one
    # the accuracy this buys at the nominal numbers
    tip_err = np.linalg.norm(e.tip_force_in_tip - expected_tip, axis=1)
    assert np.sqrt(np.mean(tip_err[~e.axial_observable] ** 2)) < 0.3e-3


def test_temperature_change_has_no_effect(sensor, estimator, samples):
    q, tip, sclera = (a[:50] for a in samples)
    base = estimator.estimate(sensor.wavelength_shifts_batch(q, tip, sclera), q)
    for dT in (5.0, -5.0, np.array([5.0, -5.0, 2.0])):
        hot = estimator.estimate(sensor.wavelength_shifts_batch(
            q, tip, sclera, temperature_change=np.broadcast_to(dT, (50, 3))), q)
        for name in ("tip_force_in_tip", "sclera_force_in_base", "insertion_depth",
                     "tip_force_std_in_tip", "insertion_depth_std", "contact_point_in_base"):
            np.testing.assert_allclose(getattr(hot, name), getattr(base, name),
                                       rtol=1e-9, atol=1e-15, err_msg=name)
        np.testing.assert_array_equal(hot.status, base.status)


# ---- observability and the depth threshold --------------------------------------------------

def test_straight_snake_reports_the_axial_component_as_unobservable(robot, sensor, estimator,
                                                                   exact_estimator):
    q = robot.from_eye([0.012, 0.1, -0.2, 0.0, 0.0])
    tip = np.array([0.004, -0.003, 0.008])
    shifts = sensor.wavelength_shifts(q, tip, np.zeros(3))
    for est in (estimator, exact_estimator):
        e = est.estimate(shifts, q, n_averaged=10**6)
        assert not e.axial_observable[0]
        assert e.status[0] & Status.AXIAL_UNOBSERVABLE
        assert e.axial_std[0] == np.inf
        np.testing.assert_allclose(e.lever_direction_in_tip[0], [0, 0, 1], atol=1e-15)
        np.testing.assert_allclose(e.tip_force_in_tip[0], [0.004, -0.003, 0.0], atol=1e-12)
        assert e.tip_force_std_in_tip[0, 2] <= 1e-12 * e.tip_force_std_in_tip[0, 0]


def test_axial_observability_grows_with_the_bend(robot, sensor, noise_free_input_estimator):
    estimator = noise_free_input_estimator  # an axial tip force leaves gratings at exactly 0
    bends = np.array([0.0, 0.02, 0.1, 0.3, 0.5, 0.78])
    q = robot.from_eye_batch(np.column_stack([np.full(6, 0.015), np.zeros(6), np.zeros(6),
                                              np.zeros(6), bends]))
    e = estimator.estimate(sensor.wavelength_shifts_batch(q, [0.0, 0.0, 0.005], np.zeros(3)),
                           q, n_averaged=200)
    assert np.all(np.diff(e.axial_std) < 0)
    limit = estimator.params.estimator.axial_std_limit
    np.testing.assert_array_equal(e.axial_observable, e.axial_std <= limit)
    assert not e.axial_observable[:2].any() and e.axial_observable[-1]


def test_depth_unknown_below_the_force_threshold(robot, sensor, estimator):
    q = robot.from_eye([0.012, 0.1, -0.2, 0.0, 0.0])
    z = estimator.kinematics.geometry(q).shaft_axis_in_base[0]
    lateral = np.cross(z, [1.0, 0.0, 0.0])
    lateral /= np.linalg.norm(lateral)
    tip = np.array([0.002, 0.001, 0.0])
    for magnitude, known in ((0.003, False), (0.0049, False), (0.006, True), (0.1, True)):
        e = estimator.estimate(sensor.wavelength_shifts(q, tip, magnitude * lateral), q,
                               n_averaged=200)
        assert e.depth_known[0] == known
        assert e.locating_force[0] == pytest.approx(magnitude, rel=1e-9)
        if known:
            assert e.insertion_depth[0] == pytest.approx(0.012, abs=1e-12)
            assert e.status[0] & Status.DEPTH_UNKNOWN == 0
        else:
            assert np.isnan(e.insertion_depth[0]) and np.isnan(e.contact_point_in_base[0]).all()
            assert e.status[0] & Status.DEPTH_UNKNOWN


def test_sclera_force_in_the_bend_plane_does_not_locate_the_contact(robot, sensor, estimator):
    """With a bent snake an unobserved tip force along the lever looks like a force at segment
    I in the bend plane, so only the sclera force across that plane locates the contact."""
    q = robot.from_eye([0.012, 0.0, 0.0, 0.0, 0.6])  # yaw: bends in the x-z plane of S
    g = estimator.kinematics.geometry(q)
    x_s, y_s = g.R_base_snake_base[0, :, 0], g.R_base_snake_base[0, :, 1]
    tip = np.array([0.0, 0.0, 0.005])
    along = estimator.estimate(sensor.wavelength_shifts(q, tip, 0.05 * x_s), q, n_averaged=200)
    across = estimator.estimate(sensor.wavelength_shifts(q, tip, 0.05 * y_s), q, n_averaged=200)
    assert not along.depth_known[0] and along.locating_force[0] < 0.005
    assert across.depth_known[0]
    assert across.insertion_depth[0] == pytest.approx(0.012, abs=1e-9)


def test_rig_geometry(robot, sensor, estimator):
    """A straight tool with S = B at an arbitrary contact location (calibration rigs)."""
    g = ShaftGeometry.straight(robot.params.snake.length, [0.005, 0.018])
    shifts = sensor.shifts_from_geometry(g, [[0.003, 0.001, 0.0]] * 2, [[0.0, 0.04, 0.0]] * 2)
    e = estimator.estimate_from_geometry(shifts, g)
    np.testing.assert_allclose(e.tip_force_in_tip, [[0.003, 0.001, 0.0]] * 2, atol=1e-12)
    np.testing.assert_allclose(e.sclera_force_in_base, [[0.0, 0.04, 0.0]] * 2, atol=1e-12)
    np.testing.assert_allclose(e.insertion_depth, [0.005, 0.018], atol=1e-12)
    assert 20 * PM < np.abs(shifts).max() < 2000 * PM


def test_random_configurations_errors(robot):
    rng = np.random.default_rng(0)
    with pytest.raises(ValueError, match=r"^random_configurations: none of \d+ draws with dist "
                                         r"in \(0\.05, 0\.06\)"):
        random_configurations(robot, rng, 10, dist=(0.05, 0.06))  # beyond the stages' travel
    with pytest.raises(ValueError, match=r"^count: expected an integer >= 1 \(got 0\)"):
        random_configurations(robot, rng, 0)
    q = random_configurations(robot, rng, 50, dist=(0.005, 0.006))
    assert q.shape == (50, 7) and robot.within_limits(q[0], 0.0)
    assert np.all(np.abs(robot.to_eye_batch(q)[0][:, 0] - 0.0055) <= 0.0005 + 1e-12)
