"""Trajectories: Ruckig timing within its limits, consistent derivatives, sampling; the
standard set reachable (inverse kinematics) within the joint speed budget."""

import numpy as np
import pytest

from sheris.trajectories import (STANDARD, Path, TimingLimits, build, curve, line,
                                 time_parameterise)
from sheris.trajectories.standard import SPEED_BUDGET


def _path():
    d = np.array([0.0, 0.0, -1.0])
    d2 = np.array([0.3, 0.0, -1.0]) / np.linalg.norm([0.3, 0.0, -1.0])
    a = line([0, 0, 0], [0.002, 0, 0], d, label="a")
    b = line([0.002, 0, 0], [0.002, 0.001, 0], d, d2, label="b")
    c = curve(lambda s: np.stack((0.002 + 0.001 * np.sin(np.pi * s), 0.001 + 0 * s,
                                  -0.001 * s), 1), lambda s: np.tile(d2, (len(s), 1)), "c")
    return Path((a, b, c))


def test_timing_respects_its_limits_and_derivatives():
    lim = TimingLimits(speed=1e-3, acceleration=4e-3, jerk=4e-2, direction_length=3e-3,
                       dwell=0.1)
    s = time_parameterise(_path(), lim, dt=1e-3)
    assert np.allclose(np.diff(s.t), 1e-3)
    # generalised speed: |v|^2 + (L |w|)^2 <= speed^2
    gen = np.hypot(np.linalg.norm(s.velocity, axis=1),
                   lim.direction_length * np.linalg.norm(s.angular_velocity, axis=1))
    assert gen.max() <= lim.speed * (1 + 1e-3)
    # the velocity is the derivative of the position (away from segment joints)
    fd = np.gradient(s.position, s.t, axis=0)
    assert np.allclose(fd[5:-5], s.velocity[5:-5], atol=2e-5)
    acc = np.gradient(np.linalg.norm(s.velocity, axis=1), s.t)
    assert np.abs(acc).max() <= lim.acceleration * 1.05
    # at rest at every segment's end, and continuous
    ends = np.flatnonzero(np.diff(s.segment))
    assert np.allclose(s.velocity[ends], 0.0, atol=1e-12)
    assert np.max(np.linalg.norm(np.diff(s.position, axis=0), axis=1)) <= lim.speed * 1e-3 * 1.01
    assert np.allclose(np.linalg.norm(s.direction, axis=1), 1.0)
    assert np.allclose(s.position[-1], [0.002, 0.001, -0.001], atol=1e-9)


def test_path_segments_must_join():
    d = [0.0, 0.0, -1.0]
    with pytest.raises(ValueError, match=r"segments\[1\] \('b'\): starts"):
        Path((line([0, 0, 0], [1e-3, 0, 0], d, label="a"),
              line([2e-3, 0, 0], [3e-3, 0, 0], d, label="b")))
    with pytest.raises(ValueError, match="at least one segment"):
        Path(())
    with pytest.raises(ValueError, match="dwell"):
        TimingLimits(dwell=-1.0)


ik = pytest.mark.skipif(not hasattr(__import__("sheris").Robot, "solve_ik"),
                        reason="needs the inverse kinematics (Robot.solve_ik)")


@ik
@pytest.mark.parametrize("name", STANDARD)
def test_standard_trajectories_are_reachable_within_budget(robot, name):
    tr = build(robot, name)
    T = robot.forward(tr.q_start)
    assert np.allclose(T[:3, 3] - robot.eye.centre_in_base, tr.samples.position[0], atol=1e-6)
    assert T[:3, 2] @ tr.samples.direction[0] > np.cos(1e-4)
    qd = np.gradient(tr.q_reference, tr.q_reference_t, axis=0)
    assert np.max(np.abs(qd) / robot.velocity_limit) <= SPEED_BUDGET * 1.05
    assert 3.0 < tr.duration < 30.0
    # the sampled target interpolates the samples and holds at the ends
    mid = tr.target(tr.duration / 2)
    p, _ = tr.reference([tr.duration / 2])
    assert np.allclose(mid.position_in_eye, p[0], atol=1e-9)
    end = tr.target(tr.duration + 5.0)
    assert np.allclose(end.velocity_in_eye, 0.0)


@ik
def test_anterior_target_is_approached_along_three_directions(robot):
    tr = build(robot, "anterior_three_directions")
    seg = tr.samples.segment
    labels = tr.segment_labels
    ends = [np.flatnonzero(seg == i)[-1] for i, l in enumerate(labels) if l.startswith("approach")]
    points = tr.samples.position[ends]
    dirs = tr.samples.direction[ends]
    assert np.ptp(points, axis=0).max() < 1e-9  # the same target
    angles = np.degrees(np.arccos(np.clip(dirs @ dirs.T, -1, 1)))
    assert angles[0, 1] == pytest.approx(25.0, abs=0.1) and angles[0, 2] == pytest.approx(50.0, abs=0.1)
