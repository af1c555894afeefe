"""Sensors: the FBG wavelengths of the force area's sensor model, read back by its estimator;
the sample rate; recordings; determinism for a seed."""

from __future__ import annotations

import numpy as np
import pytest

from sheris.force import FbgSensor, ForceEstimator
from sheris.sim import Recording, SimOptions, Simulation
from sheris.sim.scripted import retina_contact_configuration


def _loaded_configuration(robot, depth=0.0005, offset=0.0003):
    """Bent snake pressing `depth` into the retina (a bent snake makes the axial tip force
    observable), the stages `offset` off the RCM along x: both the tip and the sclera forces
    are on."""
    q = retina_contact_configuration(robot, depth, bend=(-0.25, 0.35))
    q[0] += offset
    return q


@pytest.fixture(scope="module")
def loaded_recording(robot):
    sim = Simulation(robot, SimOptions(seed=7))
    sim.reset(_loaded_configuration(robot))
    return sim.run(0.3)


def test_fbg_shifts_are_the_sensor_model_of_the_true_forces(robot, loaded_recording):
    """Noise off, the recorded shifts are exactly FbgSensor's for the recorded joints and true
    forces (tip force in the tip frame)."""
    rec = loaded_recording
    sim = Simulation(robot, SimOptions(fbg_noise=False))
    sim.reset(rec.q[0])
    s = sim.state()
    expected = FbgSensor.from_robot(robot).wavelength_shifts(
        s.q, s.tip_force_in_tip, s.sclera_force_in_base, noise=False)
    np.testing.assert_allclose(s.fbg_shifts, expected, rtol=1e-12, atol=1e-20)
    assert np.abs(s.fbg_shifts).max() > 1e-11  # > 10 pm: the forces are felt


def _perpendicular(v, direction):
    return v - np.sum(v * direction, axis=-1, keepdims=True) * direction


def test_fbg_readings_fed_to_the_estimator_give_back_the_true_forces(robot, loaded_recording):
    """Noise on: per sample, the estimator recovers the true lateral sclera force and the tip
    force's observable part (across segment I's lever: one sample cannot resolve the axial
    part, and the estimator says so) within 5 of its standard deviations, without bias over
    the run; the mean of the run's 301 readings gives the whole 3-D tip force."""
    rec = loaded_recording
    estimator = ForceEstimator.from_robot(robot)
    est = estimator.estimate(rec.fbg, rec.q)
    R = rec.tip_pose[:, :3, :3]
    true_tip = np.einsum("nji,nj->ni", R, rec.tip_force_in_base)
    true_sclera = rec.sclera_force_in_base
    assert np.linalg.norm(true_tip, axis=1).min() > 0.008       # ~10 mN on the retina
    assert np.linalg.norm(true_sclera, axis=1).min() > 0.04     # ~45 mN from the offset
    lever = est.lever_direction_in_tip
    observable_tip = np.where(est.axial_observable[:, None], true_tip,
                              _perpendicular(true_tip, lever))
    for name, got, true, std in (
            ("tip", est.tip_force_in_tip, observable_tip, est.tip_force_std_in_tip),
            ("sclera", est.sclera_force_in_base, true_sclera, est.sclera_force_std_in_base)):
        assert np.all(np.isfinite(got)), name
        err = got - true
        sigma = np.maximum(std, 1e-9)
        assert np.mean(np.all(np.abs(err) <= 5 * sigma, axis=1)) > 0.99, name
        n = len(err)
        assert np.all(np.abs(err.mean(axis=0)) <= 5 * sigma.mean(axis=0) / np.sqrt(n)), name
    # The sensed insertion depth agrees with the kinematic one.
    q_eye, _ = robot.to_eye_batch(rec.q)
    ok = np.isfinite(est.insertion_depth)
    assert ok.mean() > 0.95
    assert np.all(np.abs(est.insertion_depth[ok] - q_eye[ok, 0])
                  <= 5 * est.insertion_depth_std[ok])
    # At rest (the loads make the velocity loops yield by ~F / kv: microns over the run), the
    # mean of all readings is one low-noise reading: the axial part resolves.
    assert np.ptp(rec.q, axis=0).max() < 1e-5
    mean = estimator.estimate(rec.fbg.mean(axis=0), rec.q.mean(axis=0), n_averaged=len(rec))
    assert mean.axial_observable[0]
    np.testing.assert_array_less(np.abs(mean.tip_force_in_tip[0] - true_tip.mean(axis=0)),
                                 5 * mean.tip_force_std_in_tip[0])
    np.testing.assert_array_less(np.abs(mean.sclera_force_in_base[0] - true_sclera.mean(axis=0)),
                                 5 * mean.sclera_force_std_in_base[0] + 1e-12)


def test_noise_is_the_sensor_models(robot, loaded_recording):
    """At rest the shifts scatter about the noise-free reading by the sensor's noise_std."""
    rec = loaded_recording
    sensor = FbgSensor.from_robot(robot)
    clean = sensor.wavelength_shifts_batch(
        rec.q, np.einsum("nji,nj->ni", rec.tip_pose[:, :3, :3], rec.tip_force_in_base),
        rec.sclera_force_in_base)
    residual = rec.fbg - clean
    assert residual.std() == pytest.approx(sensor.params.noise_std, rel=0.1)
    assert abs(residual.mean()) < 4 * sensor.params.noise_std / np.sqrt(residual.size)


def test_temperature_change_shifts_every_grating_by_the_common_mode(robot, q_start):
    dT = 2.5
    base = Simulation(robot, SimOptions(fbg_noise=False))
    warm = Simulation(robot, SimOptions(fbg_noise=False, temperature_change=dT))
    for sim in (base, warm):
        sim.reset(q_start)
    coefficient = FbgSensor.from_robot(robot).params.temperature_coefficient
    np.testing.assert_allclose(warm.state().fbg_shifts - base.state().fbg_shifts,
                               np.full(9, coefficient * dT), rtol=1e-9)


@pytest.mark.parametrize("rate", [1000.0, 250.0, 100.0])
def test_sensor_rate_sets_the_samples(robot, q_start, rate):
    sim = Simulation(robot, SimOptions(sensor_rate=rate))
    sim.reset(q_start)
    sim.command_velocity([0.001, 0, 0, 0, 0, 0.1, 0])
    rec = sim.run(0.2)
    assert len(rec) == round(0.2 * rate) + 1
    np.testing.assert_allclose(np.diff(rec.t), 1.0 / rate, rtol=1e-9)
    # Each sample is the state at its time: the tip pose is the core's at the sampled joints.
    np.testing.assert_allclose(rec.tip_pose, robot.forward_batch(rec.q), atol=1e-12)
    np.testing.assert_allclose(rec.rcm_error, robot.to_eye_batch(rec.q)[1], atol=1e-12)


def test_recording_round_trips_through_a_file(robot, loaded_recording, tmp_path):
    rec = loaded_recording
    path = rec.save(tmp_path / "run")
    assert path.suffix == ".npz"
    back = Recording.load(path)
    for name in ("t", "q", "qd", "q_cmd", "tip_pose", "rcm_error", "tip_force_in_base",
                 "sclera_force_in_base", "fbg", "eye_rotation"):
        np.testing.assert_array_equal(getattr(back, name), getattr(rec, name), err_msg=name)
    assert back.meta == rec.meta
    assert back.meta["options"]["seed"] == 7 and back.meta["joint_names"] == list(robot.joint_names)
    s = back.state(10)
    assert s.t == rec.t[10] and np.array_equal(s.fbg_shifts, rec.fbg[10])


def test_recording_files_are_checked(tmp_path, loaded_recording):
    bad = tmp_path / "other.npz"
    np.savez(bad, x=np.zeros(3))
    with pytest.raises(ValueError, match="format"):
        Recording.load(bad)
    with pytest.raises(ValueError, match="not a readable recording: cannot open"):
        Recording.load(tmp_path / "missing.npz")
    (tmp_path / "text.npz").write_text("not a zip")
    with pytest.raises(ValueError, match="not a readable recording: not an .npz"):
        Recording.load(tmp_path / "text.npz")
    arrays = {k: getattr(loaded_recording, k) for k in ("t", "q", "qd", "q_cmd", "tip_pose",
                                                       "rcm_error", "tip_force_in_base",
                                                       "sclera_force_in_base", "fbg")}
    np.savez(tmp_path / "partial.npz", format=np.array("sheris.recording/1"), **arrays)
    with pytest.raises(ValueError, match="eye_rotation"):
        Recording.load(tmp_path / "partial.npz")
    with pytest.raises(ValueError, match="q: expected shape"):
        Recording(**{**arrays, "q": arrays["q"][:, :6],
                     "eye_rotation": np.zeros((len(arrays["t"]), 3))})


def _scripted_run(robot, q_start, seed, peek=False):
    sim = Simulation(robot, SimOptions(seed=seed))
    sim.reset(q_start)
    sim.start_recording()
    for k in range(40):
        sim.command_velocity(0.3 * robot.velocity_limit * np.sin(0.3 * k + np.arange(7)))
        sim.step(7)
        if peek:
            sim.state()  # reading the state must not change the run
    return sim.stop_recording()


def test_deterministic_for_a_seed(robot, q_start):
    a = _scripted_run(robot, q_start, seed=3)
    b = _scripted_run(robot, q_start, seed=3, peek=True)
    c = _scripted_run(robot, q_start, seed=4)
    for name in ("t", "q", "qd", "q_cmd", "tip_pose", "sclera_force_in_base", "fbg"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    np.testing.assert_array_equal(a.q, c.q)  # the physics has no noise
    assert not np.array_equal(a.fbg, c.fbg)  # the FBG noise follows the seed
    # reset restarts the noise too
    sim = Simulation(robot, SimOptions(seed=3))
    sim.reset(q_start)
    first = sim.state().fbg_shifts.copy()
    sim.step(50)
    sim.reset(q_start)
    np.testing.assert_array_equal(sim.state().fbg_shifts, first)


def test_long_runs_are_recorded_across_log_chunks(robot, q_start):
    """More samples than one log chunk (2048): nothing is lost at the seams."""
    sim = Simulation(robot)
    sim.reset(q_start)
    sim.command_velocity([0.0005, 0, 0, 0, 0, 0, 0])
    rec = sim.run(3.0)
    assert len(rec) == 3001
    np.testing.assert_allclose(np.diff(rec.t), 1e-3, rtol=1e-9)
    assert np.all(np.diff(rec.q[:, 0]) > 0)
    assert np.all(rec.fbg != 0.0)


def test_a_state_read_later_keeps_its_own_fbg_sample(robot, q_start):
    """A state's FBG shifts are computed when first read, and are its own sample's even when
    read after thousands of further steps (past a log chunk)."""
    sim = Simulation(robot, SimOptions(seed=5))
    sim.reset(q_start)
    sim.start_recording()
    sim.command_velocity([0.001, 0, 0, 0, 0, 0.2, 0])
    sim.step(5)
    early = sim.state()
    sim.step(3000)
    late = sim.state()
    rec = sim.stop_recording()
    np.testing.assert_array_equal(early.fbg_shifts, rec.fbg[5])
    np.testing.assert_array_equal(late.fbg_shifts, rec.fbg[-1])
    assert early.t == rec.t[5] and not np.array_equal(early.fbg_shifts, late.fbg_shifts)



def _read_in_blocks(robot, q, blocks, seed, noise=True, read=True):
    """A run read (the latest state's FBG) after each block of steps if ``read``; its
    recording."""
    sim = Simulation(robot, SimOptions(seed=seed, fbg_noise=noise))
    sim.reset(q)
    sim.start_recording()
    for k, n in enumerate(blocks):
        sim.command_velocity(0.2 * robot.velocity_limit * np.sin(0.7 * k + np.arange(7)))
        sim.step(n)
        if read:
            sim.state().fbg_shifts
    return sim.stop_recording()


@pytest.mark.parametrize("noise", [True, False])
def test_small_blocks_take_the_core_and_give_the_batch_numbers(robot, monkeypatch, noise):
    """Reads after a few samples compute them one by one in the C++ core (a batch costs a fixed
    ~0.1 ms): the same shifts, noise included, as one batch over the run; blocks above
    SMALL_BLOCK still take the batch."""
    from sheris.sim import sensors

    q = _loaded_configuration(robot)  # tip and sclera forces on
    blocks = [1, 2, 3, 5, 8, 13, sensors.SMALL_BLOCK, sensors.SMALL_BLOCK + 1, 40, 1, 1]
    calls = []
    real = sensors._core.fbg_sim_shifts
    monkeypatch.setattr(sensors._core, "fbg_sim_shifts",
                        lambda *a: calls.append(1) or real(*a))
    read = _read_in_blocks(robot, q, blocks, seed=9, noise=noise)
    monkeypatch.undo()
    # the first read computes the reset's sample too; blocks above SMALL_BLOCK take the batch
    assert len(calls) == 1 + sum(n for n in blocks if n <= sensors.SMALL_BLOCK)
    once = _read_in_blocks(robot, q, blocks, seed=9, noise=noise, read=False)
    assert len(read) == len(once) == 1 + sum(blocks)
    np.testing.assert_array_equal(read.q, once.q)
    np.testing.assert_array_equal(read.fbg, once.fbg)
    assert np.abs(read.fbg).max() > 1e-11
    if not noise:  # and the sensor model's own numbers
        sensor = FbgSensor.from_robot(robot)
        R = read.tip_pose[:, :3, :3]
        tip = np.einsum("nji,nj->ni", R, read.tip_force_in_base)
        expected = sensor.wavelength_shifts_batch(read.q, tip, read.sclera_force_in_base)
        np.testing.assert_array_equal(read.fbg, expected)
