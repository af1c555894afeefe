"""Timed trajectories: within the joint limits, on the validated path, consistent derivatives."""

import numpy as np
import pytest

from sheris.planning import time_path

from .conftest import LENS_BEHIND, LENS_FRONT


@pytest.fixture(scope="module")
def around_the_lens(roadmap):
    path = roadmap.query(LENS_FRONT, LENS_BEHIND)
    assert path.ok
    return path.waypoints


@pytest.fixture(scope="module")
def trajectory(robot, around_the_lens):
    return time_path(robot, around_the_lens, rate=1000.0)


def test_limits_hold_on_every_sample(robot, trajectory):
    v, a = trajectory.limit_ratios()
    assert v <= 1.0 and a <= 1.0
    assert v > 0.5 and a > 0.5  # and the limits are used, not a crawl
    assert np.all(np.abs(trajectory.qd) <= robot.velocity_limit)
    assert np.all(np.abs(trajectory.qdd) <= robot.acceleration_limit)


def test_samples_are_uniform_and_end_at_rest_on_the_goal(robot, trajectory, around_the_lens):
    dt = np.diff(trajectory.t)
    assert np.allclose(dt[:-1], 1e-3) and 0.0 < dt[-1] <= 1e-3 + 1e-12
    assert trajectory.t[-1] == pytest.approx(trajectory.duration)
    assert np.allclose(trajectory.q[0], robot.from_eye(around_the_lens[0]), atol=1e-12)
    assert np.allclose(trajectory.q[-1], robot.from_eye(around_the_lens[-1]), atol=1e-12)
    assert np.allclose(trajectory.qd[[0, -1]], 0.0, atol=1e-12)


def test_the_trajectory_stays_on_the_validated_path(robot, checker, motion, trajectory,
                                                    around_the_lens):
    assert checker.check_eye(trajectory.q_eye).valid.all()
    assert np.allclose(robot.from_eye_batch(trajectory.q_eye), trajectory.q, atol=1e-12)
    # every sample lies on the polyline in eye coordinates (within rounding)
    units = np.array([100.0, 1, 1, 1, 1])
    w = around_the_lens * units
    x = trajectory.q_eye * units
    best = np.full(len(x), np.inf)
    for a, b in zip(w[:-1], w[1:]):
        d = b - a
        t = np.clip((x - a) @ d / (d @ d), 0.0, 1.0)
        best = np.minimum(best, np.linalg.norm(a + t[:, None] * d - x, axis=1))
    assert best.max() < 1e-9


def test_speeds_match_the_eye_jacobian(robot, trajectory):
    """qd = (d q / d q_eye) q_eye_dot, the Jacobian from the C++ core, q_eye_dot by central
    differences of the samples (the eye coordinates move on straight lines)."""
    t, qe = trajectory.t, trajectory.q_eye
    for k in range(5, len(t) - 5, 97):
        qe_dot = (qe[k + 1] - qe[k - 1]) / (t[k + 1] - t[k - 1])
        expected = robot.from_eye_jacobian(qe[k]) @ qe_dot
        assert np.allclose(trajectory.qd[k], expected, atol=2e-3 * robot.velocity_limit), k


def test_sample_is_exact_and_consistent(robot, trajectory):
    for k in (0, 17, len(trajectory.t) // 2, len(trajectory.t) - 1):
        q, qd, qdd = trajectory.sample(trajectory.t[k])
        assert np.allclose(q, trajectory.q[k], atol=1e-12)
        assert np.allclose(qd, trajectory.qd[k], atol=1e-12)
    h = 1e-6
    for t in np.linspace(0.05, trajectory.duration - 0.05, 7):
        q0, qd0, qdd0 = trajectory.sample(t)
        qp, qdp, _ = trajectory.sample(t + h)
        qm, qdm, _ = trajectory.sample(t - h)
        assert np.allclose((qp - qm) / (2 * h), qd0, atol=1e-6 * robot.velocity_limit)
        assert np.allclose((qdp - qdm) / (2 * h), qdd0, atol=1e-3 * robot.acceleration_limit)
    assert np.allclose(trajectory.sample(-1.0)[0], trajectory.q[0])
    assert np.allclose(trajectory.sample(1e9)[0], trajectory.q[-1])


def test_the_trajectory_runs_in_the_simulation(robot, checker, trajectory):
    """Executed by the MuJoCo simulation's velocity-controlled joints, commanded at 1 kHz with
    the trajectory's speeds plus a joint feedback (scaled down together if it would pass a
    speed limit): the recorded motion follows the plan and every recorded configuration is
    valid."""
    from sheris.sim import SimOptions, Simulation

    sim = Simulation(robot, SimOptions(control_rate=1000.0))
    sim.reset(trajectory.q[0])

    def follow(state):
        q, qd, _ = trajectory.sample(state.t)
        command = qd + 50.0 * (q - state.q)
        over = float(np.max(np.abs(command) / robot.velocity_limit))
        return command / over if over > 1.0 else command

    rec = sim.run(round(trajectory.duration + 0.1, 3), follow)
    q = np.asarray(rec.q)
    planned = np.array([trajectory.sample(t)[0] for t in rec.t])
    assert np.abs(q - planned)[:, :3].max() < 2e-5          # m
    assert np.abs(q - planned)[:, 3:].max() < 5e-4          # rad
    assert np.allclose(q[-1], trajectory.q[-1], atol=1e-9)  # at rest on the goal
    assert checker.check_q(q).valid.all()


def test_stops_at_each_corner(robot, trajectory, around_the_lens):
    assert len(around_the_lens) >= 3
    for corner in around_the_lens[1:-1]:
        k = np.argmin(np.max(np.abs(trajectory.q_eye - corner), axis=1))
        assert np.max(np.abs(trajectory.qd[k]) / robot.velocity_limit) < 0.05


def test_faster_with_a_smaller_ramp_and_other_rates(robot, around_the_lens):
    sharp = time_path(robot, around_the_lens, rate=250.0, ramp_time=0.0)
    smooth = time_path(robot, around_the_lens, rate=250.0, ramp_time=0.2)
    assert sharp.duration < smooth.duration
    assert np.allclose(np.diff(sharp.t)[:-1], 4e-3)
    assert max(smooth.limit_ratios()) <= 1.0 and max(sharp.limit_ratios()) <= 1.0


def test_a_single_configuration_is_a_still_trajectory(robot):
    still = time_path(robot, LENS_FRONT[None])
    assert still.duration == 0.0 and len(still.t) == 1 and np.all(still.qd == 0.0)
    assert np.allclose(still.sample(0.3)[0], robot.from_eye(LENS_FRONT))


def test_bad_timing_input(robot):
    with pytest.raises(ValueError, match="rate"):
        time_path(robot, np.vstack((LENS_FRONT, LENS_BEHIND)), rate=0.0)
    with pytest.raises(ValueError, match="ramp_time"):
        time_path(robot, np.vstack((LENS_FRONT, LENS_BEHIND)), ramp_time=-1.0)
    for bad in (float("nan"), "1000", None):
        with pytest.raises(ValueError, match=r"rate: must be a finite number > 0 \(got "):
            time_path(robot, np.vstack((LENS_FRONT, LENS_BEHIND)), rate=bad)
    with pytest.raises(ValueError, match=r"waypoints\[1\]: must be finite"):
        time_path(robot, np.vstack((LENS_FRONT, [np.nan] * 5)))


def test_limit_fraction_scales_the_limits(robot):
    full = time_path(robot, np.vstack((LENS_FRONT, LENS_BEHIND)))
    half = time_path(robot, np.vstack((LENS_FRONT, LENS_BEHIND)), limit_fraction=0.5)
    speed, accel = half.limit_ratios()
    assert speed <= 0.5 + 1e-9 and accel <= 0.5 + 1e-9
    assert half.duration > full.duration
    for bad in (0.0, -0.1, 1.5, float("nan")):
        with pytest.raises(ValueError, match="limit_fraction"):
            time_path(robot, np.vstack((LENS_FRONT, LENS_BEHIND)), limit_fraction=bad)


def test_tip_trajectory_is_the_forward_kinematics_of_the_samples(robot):
    timed = time_path(robot, np.vstack((LENS_FRONT, LENS_BEHIND)), rate=500.0)
    traj = timed.tip_trajectory("p")
    s = traj.samples
    assert traj.dt == pytest.approx(1 / 500.0) and np.allclose(np.diff(s.t), traj.dt)
    assert s.t[-1] >= timed.duration - 1e-12
    for k in np.linspace(0, len(s.t) - 1, 7).astype(int):
        q, qd, _ = timed.sample(s.t[k])
        T = robot.forward(q)
        assert np.allclose(s.position[k], robot.eye.to_eye(T[:3, 3]), atol=1e-15)
        assert np.allclose(s.direction[k], T[:3, 2], atol=1e-15)
        twist = robot.jacobian(q) @ qd
        assert np.allclose(s.velocity[k], twist[:3], atol=1e-15)
        assert np.allclose(s.angular_velocity[k], twist[3:], atol=1e-15)
    assert np.array_equal(traj.q_start, robot.from_eye(LENS_FRONT))
    # the reference's feed-forward velocity matches the rate of its positions
    v_fd = np.gradient(s.position, s.t, axis=0)
    assert np.max(np.abs(v_fd - s.velocity)[5:-5]) < 1e-2 * np.max(np.abs(s.velocity))


def test_trajectory_from_joints_rejects_bad_input(robot):
    from sheris.trajectories import Trajectory

    t = np.arange(4) * 1e-3
    q = np.zeros((4, 7))
    with pytest.raises(ValueError, match="t: expected uniform"):
        Trajectory.from_joints(robot, "x", [0.0, 1e-3, 3e-3, 4e-3], q, q)
    with pytest.raises(ValueError, match="t: expected M >= 2"):
        Trajectory.from_joints(robot, "x", t[:3], q, q)
    bad = q.copy()
    bad[2, 3] = np.nan
    with pytest.raises(ValueError, match=r"q\[2\]: must be finite"):
        Trajectory.from_joints(robot, "x", t, bad, q)
