"""Motions in eye coordinates: the resolution's displacement bound, discretisation, the linear
planner's failure across the lens."""

import numpy as np
import pytest

from sheris.planning import (MotionChecker, PlanningOptions, ValidityChecker, ValidityOptions,
                             linear_eye)

from .conftest import LENS_BEHIND, LENS_FRONT, eye_samples


def test_step_bound_bounds_every_instrument_point(any_robot):
    """No frame of the instrument travels farther along a line than the bound says (also with
    random offsets between SHER's axes, where roll and tilt are no longer orthogonal)."""
    robot = any_robot
    motion = MotionChecker(ValidityChecker(robot))
    x = eye_samples(robot, motion, 40, seed=21)
    a, b = x[:20], x[20:]
    b = a + (b - a) * np.random.default_rng(22).uniform(0.01, 1.0, (20, 1))
    s = np.linspace(0.0, 1.0, 401)
    first = robot.frame_names.index("snake_base")
    for i in range(len(a)):
        q = robot.from_eye_batch(a[i] + s[:, None] * (b[i] - a[i]))
        pts = robot.link_frames_batch(q)[:, first:, :3, 3]
        travel = np.sum(np.linalg.norm(np.diff(pts, axis=0), axis=-1), axis=0)  # per frame
        assert travel.max() <= motion.step_bound(a[i], b[i]) * (1 + 1e-9)
        assert travel.max() >= 0.3 * motion.step_bound(a[i], b[i])  # and not absurdly loose


def test_nodes_respect_the_resolution(robot, motion):
    x = eye_samples(robot, motion, 6, seed=23)
    nodes, seg = motion.discretise(x)
    assert np.array_equal(nodes[0], x[0]) and np.array_equal(nodes[-1], x[-1])
    for w in x:  # every waypoint is a node
        assert np.min(np.max(np.abs(nodes - w), axis=1)) < 1e-15
    steps = motion.step_bound(nodes[:-1], nodes[1:])
    assert steps.max() <= motion.options.max_step * (1 + 1e-9)
    assert np.max(np.abs(np.diff(nodes[:, 1:], axis=0))) <= motion.options.max_step_angle + 1e-12
    assert np.all(np.diff(seg) >= 0)


def test_coarser_resolution_takes_fewer_nodes(checker):
    fine = MotionChecker(checker, PlanningOptions(max_step=1e-4))
    coarse = MotionChecker(checker, PlanningOptions(max_step=4e-4))
    assert fine.steps(LENS_FRONT, LENS_BEHIND) > 3 * coarse.steps(LENS_FRONT, LENS_BEHIND)


def test_check_edges_agrees_with_check_path(robot, motion):
    x = eye_samples(robot, motion, 400, seed=24)
    x = x[motion.checker.valid_eye(x)][:60]
    a = np.vstack((x[:30], LENS_FRONT))  # random pairs are nearly always joined; add a blocked one
    b = np.vstack((x[30:], LENS_BEHIND))
    edges = motion.check_edges(a, b)
    paths = np.array([motion.check_path(np.vstack((p, q))).valid for p, q in zip(a, b)])
    assert np.array_equal(edges, paths)
    assert np.array_equal(motion.check_edges(a, b, ends=False), edges)  # ends are valid here
    assert np.array_equal(motion.check_edges(a, b, coarse_first=True), edges)
    assert [motion.check_motion(p, q) for p, q in zip(a, b)] == list(paths)  # OMPL's validator
    assert edges.any() and (~edges).any()


def test_linear_planner_fails_across_the_lens(checker, motion):
    assert checker.check_eye(np.vstack((LENS_FRONT, LENS_BEHIND))).valid.all()
    res = linear_eye(motion, LENS_FRONT, LENS_BEHIND)
    assert not res.valid
    assert res.failed_checks == ("lens",)
    assert 0.0 < res.failed_at < 1.0
    # the line really crosses the lens: somewhere the snake's axis is inside it
    assert res.report.checks["lens"].margin.min() < -(checker.radii[1] + checker.options.lens_margin)
    assert "lens" in res.status and "deepest" in res.status
    # the other checks hold all along: the lens alone blocks it
    for name, c in res.report.checks.items():
        if name != "lens":
            assert c.ok.all(), name


def test_valid_line_reports_margins(motion):
    res = linear_eye(motion, LENS_BEHIND, LENS_BEHIND + [0.002, 0.05, 0.05, 0.0, 0.0])
    assert res.valid and res.status == "ok" and res.failed_node is None and res.reasons == []
    assert res.max_step <= motion.options.max_step * (1 + 1e-9)
    assert res.q.shape == (len(res.q_eye), 7)


def test_bad_motion_input(checker, motion):
    with pytest.raises(ValueError, match="options: expected PlanningOptions"):
        MotionChecker(checker, {"max_step": 1e-4})
    with pytest.raises(ValueError, match="options.validity: differs"):
        MotionChecker(checker, PlanningOptions(validity=ValidityOptions(lens_margin=1e-3)))
    with pytest.raises(ValueError, match="start_eye"):
        linear_eye(motion, [0.0] * 4, LENS_BEHIND)
    with pytest.raises(ValueError, match="goal_eye: must be finite"):
        linear_eye(motion, LENS_BEHIND, [np.inf] * 5)
    with pytest.raises(ValueError, match="waypoints"):
        motion.check_path(np.zeros((0, 5)))
