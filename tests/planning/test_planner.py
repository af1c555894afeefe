"""The planner's front door: straight lines first, the roadmap around obstacles, statuses."""

import numpy as np
import pytest

from sheris.planning import Planner, PlanningOptions, TipTarget

from .conftest import LENS_BEHIND, LENS_FRONT, tip_of

NEARBY = LENS_BEHIND + np.array([0.002, 0.05, 0.05, 0.1, 0.0])


def test_straight_line_when_it_is_clear(planner):
    res = planner.plan_eye(LENS_BEHIND, NEARBY)
    assert res.ok and res.planner == "linear" and res.attempts == ("linear: ok",)
    assert res.motion.valid and res.roadmap_nodes == 0
    assert np.array_equal(res.waypoints, np.vstack((LENS_BEHIND, NEARBY)))


def test_roadmap_around_the_lens(planner, motion):
    res = planner.plan_eye(LENS_FRONT, LENS_BEHIND)
    assert res.ok and res.planner == "PRM"
    assert res.attempts[0].startswith("linear: invalid") and res.attempts[1] == "PRM: ok"
    assert res.roadmap_nodes == 250 and res.roadmap_edges > 250
    assert motion.check_path(res.waypoints).valid and res.motion.valid
    assert res.motion.report.min_margins()["lens"] >= 0.0


def test_methods(planner):
    blocked = planner.plan_eye(LENS_FRONT, LENS_BEHIND, method="linear")
    assert blocked.status == "linear_blocked" and "lens" in blocked.message
    assert blocked.waypoints.shape == (0, 5) and blocked.motion is None
    forced = planner.plan_eye(LENS_BEHIND, NEARBY, method="PRM")
    assert forced.ok and forced.planner == "PRM" and forced.attempts == ("PRM: ok",)
    with pytest.raises(ValueError, match="method"):
        planner.plan_eye(LENS_BEHIND, NEARBY, method="RRT")


def test_joint_space_ends(robot, planner):
    a, b = robot.from_eye(LENS_FRONT), robot.from_eye(LENS_BEHIND)
    res = planner.plan_q(a, b)
    ref = planner.plan_eye(LENS_FRONT, LENS_BEHIND)
    assert res.ok and np.allclose(res.waypoints, ref.waypoints, atol=1e-12)
    off = a.copy()
    off[1] += 1e-3  # the shaft no longer passes the trocar
    with pytest.raises(ValueError, match="start_q: the shaft misses the trocar"):
        planner.plan_q(off, b)
    with pytest.raises(ValueError, match="goal_q"):
        planner.plan_q(a, b[:6])


def test_invalid_ends_are_statuses(planner):
    through_retina = LENS_BEHIND + [0.03, 0, 0, 0, 0]
    res = planner.plan_eye(LENS_BEHIND, through_retina)
    assert res.status == "invalid_goal" and "retina" in res.message and not res.ok
    res = planner.plan_eye(0.5 * (LENS_FRONT + LENS_BEHIND), LENS_BEHIND)
    assert res.status == "invalid_start" and "lens" in res.message
    with pytest.raises(ValueError, match="start_eye: must be finite"):
        planner.plan_eye([np.nan] * 5, LENS_BEHIND)


def test_roadmap_is_built_on_first_need_and_reused(robot):
    p = Planner(robot, PlanningOptions(roadmap_nodes=80))
    assert p.roadmap is None
    first = p.plan_eye(LENS_FRONT, LENS_BEHIND)
    rm = p.roadmap
    assert rm is not None and rm.node_count == 80
    second = p.plan_eye(LENS_BEHIND, LENS_FRONT)
    assert p.roadmap is rm and first.status == second.status
    with pytest.raises(ValueError, match="other planning options"):
        Planner(robot).use_roadmap(rm)


def test_timing_through_the_planner(robot, planner):
    res = planner.plan_eye(LENS_FRONT, LENS_BEHIND)
    traj = planner.time(res, rate=500.0)
    assert traj.rate == 500.0 and max(traj.limit_ratios()) <= 1.0
    with pytest.raises(ValueError, match="no path to time"):
        planner.time(planner.plan_eye(LENS_FRONT, LENS_BEHIND, method="linear"))


def test_tip_targets_are_checked_before_ik(robot, planner):
    with pytest.raises(ValueError, match="direction_in_eye: must not be zero"):
        TipTarget([0, 0, 0], [0, 0, 0])
    with pytest.raises(ValueError, match=r"position_in_eye: must be finite"):
        TipTarget([0, np.nan, 0], [0, 0, -1])
    far = TipTarget([0.0, 0.0, -0.0119], [0, 0, -1])  # inside the sphere, past margin
    near = tip_of(robot, LENS_BEHIND)
    with pytest.raises(ValueError, match="goal.position_in_eye: .* outside the eye"):
        planner.plan_tip(near, far)
    with pytest.raises(ValueError, match="start: expected a TipTarget"):
        planner.plan_tip((0, 0, 0), near)
    target = TipTarget([0.0, 0.0, 0.001], [0.0, 0.0, -2.0])
    assert np.allclose(target.direction_in_eye, [0, 0, -1])
    with pytest.raises(ValueError, match="goal.direction_in_eye: the planner needs"):
        planner.plan_tip(near, TipTarget(near.position_in_eye))
    with pytest.raises(ValueError, match="method"):
        planner.plan_tip(near, near, method="RRT")
