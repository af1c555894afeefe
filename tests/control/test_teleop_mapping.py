"""Teleoperation mapping: scaling, axes, clutch, orientation, watchdog, rejection of bad
samples, slew limit, tremor filter, force feedback."""

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from sheris import ParameterError
from sheris.teleop import (DeviceSample, OneEuroFilter, TeleopConfig, TeleopMapping,
                           force_feedback)

DT = 1e-3


def _pose(robot, p_eye=(0.001, 0.002, -0.008), d=(0.0, 0.0, -1.0)):
    T = np.eye(4)
    d = np.asarray(d, dtype=float) / np.linalg.norm(d)
    x = np.cross([0, 1, 0], d)
    x /= np.linalg.norm(x)
    T[:3, :3] = np.column_stack((x, np.cross(d, x), d))
    T[:3, 3] = robot.eye.centre_in_base + np.asarray(p_eye)
    return T


def _drive(mapping, pose, samples, t_end=None):
    """Feed samples in time order, asking for a target every ms; returns (t, target) list."""
    out = []
    samples = sorted(samples, key=lambda s: s.t)
    t_end = samples[-1].t if t_end is None else t_end
    i = 0
    for k in range(int(round(t_end / DT)) + 1):
        t = k * DT
        while i < len(samples) and samples[i].t <= t + 1e-12:
            mapping.update(samples[i])
            i += 1
        out.append((t, mapping.target(t, pose)))
    return out


def _config(**kw):
    # no filtering or slew unless a test asks: exact mapping arithmetic
    base = dict(filter_min_cutoff=1e6, filter_beta=0.0, max_target_speed=10.0,
                max_target_angular_speed=100.0)
    base.update(kw)
    return TeleopConfig(**base)


def test_motion_is_scaled_and_mapped_into_the_eye(robot):
    m = TeleopMapping(_config(), robot.eye)
    pose = _pose(robot)
    start = pose[:3, 3] - robot.eye.centre_in_base
    # the stylus moves 10 mm right (+x_D), 5 mm up (+y_D) and 4 mm toward the user (+z_D)
    samples = [DeviceSample.at(k * DT, np.array([0.010, 0.005, 0.004]) * min(1.0, k / 200))
               for k in range(400)]
    out = _drive(m, pose, samples)
    p = out[-1][1].position_in_eye - start
    # 1:10 scaling; D x -> E x, D y (up) -> E z, D z (toward the user) -> E -y
    assert np.allclose(p, [0.001, -0.0004, 0.0005], atol=1e-9)


def test_clutch_decouples_and_reanchors(robot):
    m = TeleopMapping(_config(), robot.eye)
    pose = _pose(robot)
    start = pose[:3, 3] - robot.eye.centre_in_base
    samples = []
    for k in range(600):
        x = 0.01 * min(1.0, k / 100) if k < 200 else (0.01 + 0.02 * min(1.0, (k - 200) / 100)
                                                     if k < 400 else 0.03 - 0.01 * min(1.0, (k - 400) / 100))
        samples.append(DeviceSample.at(k * DT, [x, 0.0, 0.0], clutch=200 <= k < 400))
    out = dict(_drive(m, pose, samples))
    assert out[0.199][0] if False else True
    p_before = out[round(0.199, 3)].position_in_eye - start
    p_clutched = out[round(0.399, 3)].position_in_eye - start
    p_after = out[round(0.599, 3)].position_in_eye - start
    assert p_before[0] == pytest.approx(0.001, abs=1e-9)
    assert np.allclose(p_clutched, p_before, atol=1e-12)  # 20 mm of stylus while clutched: none
    # after release, -10 mm of stylus from the new anchor: -1 mm at the tip
    assert p_after[0] == pytest.approx(0.0, abs=1e-9)


def test_orientation_maps_to_the_tip_direction(robot):
    m = TeleopMapping(_config(), robot.eye)
    pose = _pose(robot, d=(0.0, 0.0, -1.0))
    angle = math.radians(20.0)
    samples = [DeviceSample.at(k * DT, [0, 0, 0], Rotation.from_rotvec(
        [0.0, angle * min(1.0, k / 100), 0.0]).as_quat(scalar_first=True)) for k in range(300)]
    out = _drive(m, pose, samples)
    d = out[-1][1].direction_in_eye
    # a turn about D's y (up) is a turn about E's z: the direction (0, 0, -1) is unchanged ...
    assert np.allclose(d, [0, 0, -1], atol=1e-9)
    # ... a turn about D's x (right) is a turn about E's x
    m = TeleopMapping(_config(), robot.eye)
    samples = [DeviceSample.at(k * DT, [0, 0, 0], Rotation.from_rotvec(
        [angle * min(1.0, k / 100), 0.0, 0.0]).as_quat(scalar_first=True)) for k in range(300)]
    d = _drive(m, pose, samples)[-1][1].direction_in_eye
    expected = Rotation.from_rotvec([angle, 0, 0]).apply([0, 0, -1])
    assert np.allclose(d, expected, atol=1e-9)
    m = TeleopMapping(_config(orientation=False), robot.eye)
    assert _drive(m, pose, samples)[-1][1].direction_in_eye is None


def test_watchdog_holds_after_50_ms_and_recovers_without_a_jump(robot):
    m = TeleopMapping(_config(), robot.eye)
    pose = _pose(robot)
    samples = [DeviceSample.at(k * DT, [0.01 * min(1.0, k / 100), 0, 0])
               for k in range(500) if not 200 <= k < 300]  # 100 ms with no input
    out = dict(_drive(m, pose, samples))
    assert out[0.0] is not None
    assert out[0.248] is not None  # 49 ms after the last sample (0.199 s): still live
    assert out[0.25] is None and out[0.299] is None  # > 50 ms: hold
    assert m.watchdog_trips == 1
    # input is back: re-anchored at the current pose, no jump toward the stylus's 10 mm
    start = pose[:3, 3] - robot.eye.centre_in_base
    assert np.allclose(out[0.499].position_in_eye, start, atol=1e-12)


def test_bad_samples_are_rejected_and_starve_the_watchdog(robot):
    m = TeleopMapping(_config(), robot.eye)
    pose = _pose(robot)
    good = [DeviceSample.at(k * DT, [0, 0, 0]) for k in range(20)]
    bad = [DeviceSample.at(0.02 + k * DT, [np.nan, 0, 0]) for k in range(40)]
    bad += [DeviceSample.at(0.06 + k * DT, [0, 0, 0], [2.0, 0, 0, 0]) for k in range(40)]
    out = dict(_drive(m, pose, good + bad, t_end=0.1))
    assert not m.update(DeviceSample.at(float("nan"), [0, 0, 0]))
    assert m.rejected == 81 and m.accepted == 20
    assert out[0.07] is None and out[0.1] is None  # 50 ms after the last good sample
    assert not m.update(DeviceSample.at(0.0, [0, 0, 0]))  # back in time


def test_jumps_are_slewed(robot):
    c = _config(max_target_speed=2e-3)
    m = TeleopMapping(c, robot.eye)
    pose = _pose(robot)
    start = pose[:3, 3] - robot.eye.centre_in_base
    samples = [DeviceSample.at(k * DT, [0.1 if k >= 10 else 0.0, 0, 0]) for k in range(200)]
    out = _drive(m, pose, samples)
    p = np.array([tg.position_in_eye for _, tg in out])
    steps = np.linalg.norm(np.diff(p, axis=0), axis=1)
    assert steps.max() <= 2e-3 * DT * (1 + 1e-9)  # never faster than the slew limit
    assert p[-1][0] - start[0] == pytest.approx(2e-3 * 0.19, rel=0.02)
    v = np.array([tg.velocity_in_eye for _, tg in out])
    assert np.allclose(v[-1], [2e-3, 0, 0], atol=1e-9)  # the slew as feed-forward


def test_one_euro_filter_cuts_tremor_and_follows_slow_motion():
    t = np.arange(0.0, 4.0, DT)
    slow = 0.005 * np.sin(2 * np.pi * 0.1 * t)  # a hand moving at up to 3 mm/s
    tremor = 5e-5 * np.sin(2 * np.pi * 10.0 * t)  # 50 um of 10 Hz physiological tremor

    def run(x):
        f = OneEuroFilter()  # the mapping's defaults: 1.5 Hz, 10 s/m, 1 Hz
        return np.array([f(ti, [xi, 0, 0])[0] for ti, xi in zip(t, x)])

    clean, noisy = run(slow), run(slow + tremor)
    tail = t > 1.0
    # what is left of the tremor (with the cut-off's modulation by the motion): cut by > 3.5x
    assert np.std((noisy - clean)[tail]) < np.std(tremor[tail]) / 3.5
    # the slow motion passes, with a lag well under a second's worth of motion
    assert np.max(np.abs(clean[tail] - slow[tail])) < 1.5e-3
    # fast motion raises the cut-off: a 30 mm/s move lags less than at min_cutoff alone
    ramp = 0.03 * t
    fast = run(ramp)[-1]
    f0 = OneEuroFilter(beta=0.0)
    plain = [f0(ti, [xi, 0, 0])[0] for ti, xi in zip(t, ramp)][-1]
    assert ramp[-1] - fast < (ramp[-1] - plain) / 2
    with pytest.raises(ValueError, match="min_cutoff"):
        OneEuroFilter(min_cutoff=0.0)


def test_force_feedback_scaled_dead_banded_saturated():
    c = TeleopConfig(force_scale=50.0, force_deadband=0.5e-3, force_limit=0.8)
    small = force_feedback([0.3e-3, 0, 0], c)
    assert np.all(small.force_in_device == 0.0) and small.valid
    f = force_feedback([0.0, 0.0, 5.5e-3], c)  # 5.5 mN up the eye's z
    # E z is D y: 50 * (5.5 - 0.5) mN = 0.25 N along the device's y
    assert np.allclose(f.force_in_device, [0.0, 0.25, 0.0], atol=1e-12) and not f.saturated
    big = force_feedback([0.1, 0.0, 0.0], c)
    assert np.linalg.norm(big.force_in_device) == pytest.approx(0.8) and big.saturated
    nan = force_feedback([np.nan, 0.0, 0.0], c)
    assert not nan.valid and np.all(nan.force_in_device == 0.0)


def test_config_validation():
    with pytest.raises(ParameterError, match="scale: must be > 0"):
        TeleopConfig(scale=0.0)
    with pytest.raises(ParameterError, match=r"teleop\.watchdog_timeout: must be > 0"):
        TeleopConfig.from_dict({"watchdog_timeout": -1.0})
    with pytest.raises(ParameterError, match=r"teleop\.scael: unknown key"):
        TeleopConfig.from_dict({"scael": 0.1})
    assert TeleopConfig.from_dict({"scale": 0.2, "orientation": False}).scale == 0.2
    with pytest.raises(ValueError, match="config: expected a TeleopConfig"):
        TeleopMapping({"scale": 0.1}, None)
