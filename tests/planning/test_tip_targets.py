"""Planning between tip targets (eye frame) through the inverse kinematics."""

import json

import numpy as np

from sheris.cli.main import main
from sheris.planning import TipTarget

from .conftest import LENS_BEHIND, LENS_FRONT, tip_of, tip_pose


def test_tip_space_line_crossing_the_lens_falls_back_on_the_roadmap(robot, planner, motion):
    a, b = tip_of(robot, LENS_FRONT), tip_of(robot, LENS_BEHIND)
    res = planner.plan_tip(a, b)
    assert res.ok, res.message
    assert res.attempts[0].startswith("linear_tip: invalid") and "lens" in res.attempts[0]
    assert motion.check_path(res.waypoints).valid
    for target, end in ((a, res.waypoints[0]), (b, res.waypoints[-1])):
        p, d = tip_pose(robot, end)
        assert np.linalg.norm(p - target.position_in_eye) < 1e-5
        assert np.arccos(np.clip(d @ target.direction_in_eye, -1, 1)) < 1e-4


def test_short_tip_space_line_is_straight(robot, planner):
    a = tip_of(robot, LENS_BEHIND)
    b = TipTarget(a.position_in_eye + [0.001, -0.0005, 0.0], a.direction_in_eye)
    line = planner.linear_tip(a, b)
    assert line.valid, line.status
    tips = robot.forward_batch(line.q)[:, :3, 3] - robot.eye.centre_in_base
    d = b.position_in_eye - a.position_in_eye
    t = np.clip((tips - a.position_in_eye) @ d / (d @ d), 0, 1)
    off = np.linalg.norm(a.position_in_eye + t[:, None] * d - tips, axis=1)
    assert off.max() <= planner.options.max_step
    assert np.linalg.norm(tips[-1] - b.position_in_eye) < 1e-5
    res = planner.plan_tip(a, b)
    assert res.ok and res.planner == "linear_tip"


def test_unreachable_goal_is_a_status(planner, robot):
    a = tip_of(robot, LENS_BEHIND)
    up = TipTarget([0.0, 0.0, 0.0], [0.0, 0.0, 1.0])  # back toward the cornea
    res = planner.plan_tip(a, up)
    assert res.status == "unreachable_goal" and "IK" in res.message and not res.ok
    assert planner.tip_to_eye("goal", up) == (None, res.message)


def test_tip_to_eye_solves_one_end(planner, robot):
    a = tip_of(robot, LENS_BEHIND)
    q_eye, why = planner.tip_to_eye("end", a)
    assert why == ""
    p, d = tip_pose(robot, q_eye)
    assert np.linalg.norm(p - a.position_in_eye) < 1e-6 and np.arccos(min(d @ a.direction_in_eye, 1.0)) < 1e-5


def test_cli_between_tips(capsys, robot):
    pa, da = tip_pose(robot, LENS_BEHIND)
    pb = pa + [0.001, 0.0, 0.0]
    argv = ["plan", "--from-tip", *(repr(float(v)) for v in [*pa, *da]),
            "--to-tip", *(repr(float(v)) for v in [*pb, *da]),
            "--json", "--no-timing"]
    assert main(argv) == 0
    s = json.loads(capsys.readouterr().out)
    assert s["status"] == "ok" and s["planner"] == "linear_tip"
