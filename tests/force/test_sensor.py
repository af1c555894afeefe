"""The forward model against an oracle built from Robot.link_frames and Robot.to_eye, and its
physics: what each segment sees, temperature, noise, saturation; input errors."""

from __future__ import annotations

import numpy as np
import pytest

from sheris.force import FbgSensor
from sheris.force.geometry import ShaftGeometry, ShaftKinematics
from sheris.force.params import SEGMENT_GRATINGS

from .conftest import PM


def oracle_shifts(robot, sensor, q, tip_in_tip, sclera_in_base, dT=0.0):
    """M_j = sum (p_i - p_j) x F_i from the chain's frames, then K_j (load) + bias + c_T dT."""
    frames = robot.link_frames(q)
    S = frames[robot.frame_names.index("snake_base")]
    T = frames[robot.frame_names.index("tip")]
    R_bs, p_s, z = S[:3, :3], S[:3, 3], S[:3, 2]
    dist = robot.to_eye(q)[0][0]
    contact = p_s - dist * z
    f_tip = T[:3, :3] @ tip_in_tip
    p = sensor.params
    lever = p.segment_positions[0] + robot.params.snake.length
    out = np.zeros(9)
    for j, a in enumerate(p.segment_positions):
        section = p_s - a * z
        M = np.cross(T[:3, 3] - section, f_tip)
        if a > dist:
            M += np.cross(contact - section, sclera_in_base)
        M = R_bs.T @ M
        load = np.array([M[1], -M[0]]) / lever if j == 0 else M[:2]
        idx = list(SEGMENT_GRATINGS[j])
        out[idx] = p.calibration.matrices[j] @ load + p.temperature_coefficient * dT
    return out + p.calibration.bias


def test_matches_the_frame_oracle(any_robot, samples):
    sensor = FbgSensor.from_robot(any_robot)
    q, tip, sclera = samples
    q = q[:20]
    got = sensor.wavelength_shifts_batch(q, tip[:20], sclera[:20])
    for i in range(20):
        want = oracle_shifts(any_robot, sensor, q[i], tip[i], sclera[i])
        np.testing.assert_allclose(got[i], want, rtol=1e-9, atol=1e-9 * PM)
        np.testing.assert_allclose(sensor.wavelength_shifts(q[i], tip[i], sclera[i]), got[i],
                                   rtol=1e-13, atol=1e-13 * PM)


def test_geometry_against_link_frames_and_to_eye(any_robot, samples):
    q = samples[0][:30]
    g = ShaftKinematics(any_robot).geometry(q)
    for i in range(len(q)):
        frames = any_robot.link_frames(q[i])
        S = frames[any_robot.frame_names.index("snake_base")]
        T_st = np.linalg.inv(S) @ frames[-1]
        np.testing.assert_allclose(g.tip_in_snake_base[i], T_st[:3, 3], atol=1e-15)
        np.testing.assert_allclose(g.R_snake_base_tip[i], T_st[:3, :3], atol=1e-14)
        np.testing.assert_allclose(g.R_base_snake_base[i], S[:3, :3], atol=1e-14)
        np.testing.assert_allclose(g.snake_base_in_base[i], S[:3, 3], atol=1e-15)
        assert g.dist[i] == pytest.approx(any_robot.to_eye(q[i])[0][0], abs=1e-15)


def test_geometry_is_read_only_and_leaves_the_caller_s_arrays_alone(robot):
    dist = np.array([0.005, 0.012])
    g = ShaftGeometry.straight(robot.params.snake.length, dist)
    assert dist.flags.writeable  # a rig's positions stay the caller's to change
    dist[0] = 0.007
    assert g.dist[0] == 0.005
    q = np.tile(straight_q(robot), (2, 1))
    for geometry in (g, ShaftKinematics(robot).geometry(q)):
        for name in ("tip_in_snake_base", "R_snake_base_tip", "R_base_snake_base",
                     "snake_base_in_base", "dist"):
            assert not getattr(geometry, name).flags.writeable, name


def straight_q(robot, dist=0.010):
    return robot.from_eye([dist, 0.2, -0.1, 0.0, 0.0])


def test_straight_snake_segment_I_reads_the_lateral_tip_force(robot, sensor):
    """The seed's model: segment I senses the tip's lateral force through K_I."""
    F = np.array([0.003, -0.002, 0.007])
    shifts = sensor.wavelength_shifts(straight_q(robot), F, np.zeros(3))
    np.testing.assert_allclose(shifts[[0, 3, 6]], sensor.params.calibration.K_I @ F[:2],
                               rtol=1e-12)
    # the tip's moment grows with the lever: II and III see it in the ratio of their levers
    L = robot.params.snake.length
    a = sensor.params.segment_positions
    np.testing.assert_allclose(shifts[[2, 5, 8]], shifts[[1, 4, 7]] * (a[2] + L) / (a[1] + L),
                               rtol=1e-12)


def test_forces_along_the_shaft_are_not_seen(robot, sensor):
    q = straight_q(robot)
    z = sensor.kinematics.geometry(q).shaft_axis_in_base[0]
    assert np.abs(sensor.wavelength_shifts(q, [0.0, 0.0, 0.02], 0.05 * z)).max() < 1e-25


def test_sclera_force_loads_only_sections_proximal_to_the_trocar(robot, sensor):
    F = np.array([0.04, 0.03, 0.0])
    inside = sensor.wavelength_shifts(straight_q(robot, 0.010), np.zeros(3), F)
    assert np.all(inside[[0, 3, 6]] == 0.0) and np.abs(inside[[1, 4, 7]]).max() > 100 * PM
    # barely inserted (trocar distal of segment I): segment I is loaded too
    shallow = sensor.wavelength_shifts(straight_q(robot, 0.001), np.zeros(3), F)
    assert np.abs(shallow[[0, 3, 6]]).max() > 1 * PM
    # the moment grows linearly with the distance from the contact: III/II = (a3-d)/(a2-d)
    a = sensor.params.segment_positions
    np.testing.assert_allclose(inside[[2, 5, 8]], inside[[1, 4, 7]] * (a[2] - 0.01) / (a[1] - 0.01),
                               rtol=1e-9)


def test_temperature_is_a_common_shift_per_segment(robot, sensor, samples):
    q, tip, sclera = samples
    base = sensor.wavelength_shifts(q[0], tip[0], sclera[0])
    dT = np.array([5.0, -3.0, 1.5])
    hot = sensor.wavelength_shifts(q[0], tip[0], sclera[0], temperature_change=dT)
    for j, idx in enumerate(SEGMENT_GRATINGS):
        np.testing.assert_allclose(hot[list(idx)] - base[list(idx)], 10 * PM * dT[j],
                                   rtol=1e-9)
    batch = sensor.wavelength_shifts_batch(q[:3], tip[:3], sclera[:3], temperature_change=2.0)
    np.testing.assert_allclose(batch - sensor.wavelength_shifts_batch(q[:3], tip[:3], sclera[:3]),
                               20 * PM, rtol=1e-9)


def test_noise_level_and_reproducibility(robot, sensor):
    q = np.tile(straight_q(robot), (4000, 1))
    clean = sensor.wavelength_shifts_batch(q, np.zeros(3), np.zeros(3))
    noisy = sensor.wavelength_shifts_batch(q, np.zeros(3), np.zeros(3), noise=True,
                                           rng=np.random.default_rng(4))
    std = (noisy - clean).std(axis=0)
    # 4000 samples: the std of a std estimate is 1.1 %
    np.testing.assert_allclose(std, 1.5 * PM, rtol=0.05)
    avg = sensor.wavelength_shifts_batch(q, np.zeros(3), np.zeros(3), noise=True,
                                         rng=np.random.default_rng(4), n_averaged=200)
    np.testing.assert_allclose((avg - clean).std(axis=0), 1.5 * PM / np.sqrt(200), rtol=0.05)
    again = sensor.wavelength_shifts_batch(q, np.zeros(3), np.zeros(3), noise=True,
                                           rng=np.random.default_rng(4))
    np.testing.assert_array_equal(noisy, again)


def test_out_of_band_reads_as_the_band_edge(robot, sensor):
    shifts = sensor.wavelength_shifts(straight_q(robot), np.zeros(3), [2.0, 0.0, 0.0])
    assert np.abs(shifts).max() == sensor.params.saturation
    assert np.sum(np.abs(shifts) == sensor.params.saturation) >= 2


@pytest.mark.parametrize("call, match", [
    (lambda s, q: s.wavelength_shifts(q[:6], np.zeros(3), np.zeros(3)), r"^q: expected shape"),
    (lambda s, q: s.wavelength_shifts(q, [0, np.nan, 0], np.zeros(3)),
     r"^tip_force_in_tip: must be finite"),
    (lambda s, q: s.wavelength_shifts(q, np.zeros(3), [0, 0]), r"^sclera_force_in_base"),
    (lambda s, q: s.wavelength_shifts(q, np.zeros(3), np.zeros(3), temperature_change=[1, 2]),
     r"^temperature_change"),
    (lambda s, q: s.wavelength_shifts(q, np.zeros(3), np.zeros(3), temperature_change=np.inf),
     r"^temperature_change: must be finite"),
    (lambda s, q: s.wavelength_shifts(q, np.zeros(3), np.zeros(3), n_averaged=0),
     r"^n_averaged"),
    (lambda s, q: s.wavelength_shifts_batch(np.tile(q, (3, 1)), np.zeros((2, 3)), np.zeros(3)),
     r"^tip_force_in_tip: expected 3 rows"),
    (lambda s, q: s.wavelength_shifts_batch(q, np.zeros(3), np.zeros(3)), r"^q: expected shape"),
])
def test_input_errors(robot, sensor, call, match):
    with pytest.raises(ValueError, match=match):
        call(sensor, straight_q(robot))
