"""``sheris plan``: summaries, JSON, roadmap files, one-line errors."""

import json

import numpy as np
import pytest

from sheris.cli.main import main

from .conftest import LENS_BEHIND, LENS_FRONT


def args(flag, values):
    return [flag] + [repr(float(v)) for v in values]


def run(capsys, argv):
    code = main(argv)
    out = capsys.readouterr()
    return code, out.out, out.err


def test_json_straight_line(capsys, robot):
    near = LENS_BEHIND + [0.002, 0.05, 0.05, 0.1, 0.0]
    code, out, err = run(capsys, ["plan"] + args("--from-eye", LENS_BEHIND)
                         + args("--to-eye", near) + ["--json"])
    assert code == 0 and err == ""
    s = json.loads(out)
    assert s["status"] == "ok" and s["planner"] == "linear" and s["roadmap"] is None
    assert np.allclose(s["waypoints_eye"], [LENS_BEHIND, near])
    assert np.allclose(s["waypoints_q"][0], robot.from_eye(LENS_BEHIND))
    assert s["trajectory"]["rate_hz"] == 1000.0 and s["trajectory"]["peak_velocity_ratio"] <= 1
    assert s["min_margins_m"]["lens"] > 0 and s["max_step_m"] <= 2e-4 * (1 + 1e-9)


def test_around_the_lens_with_a_saved_roadmap(capsys, tmp_path, robot):
    ends = args("--from-eye", LENS_FRONT) + args("--to-eye", LENS_BEHIND)
    code, out, _ = run(capsys, ["plan"] + ends + ["--nodes", "120", "--save-roadmap",
                                                  str(tmp_path / "rm"), "--no-timing"])
    assert code == 0
    assert out.startswith("sheris plan: ok, planner PRM (roadmap 120 nodes")
    assert "min margins:" in out and "tried linear: invalid" in out
    code, out, _ = run(capsys, ["plan"] + ends + ["--roadmap", str(tmp_path / "rm"), "--json"])
    first = json.loads(out)
    assert code == 0 and first["roadmap"]["nodes"] == 120 and "trajectory" in first
    code, out, _ = run(capsys, ["plan"] + ends + ["--roadmap", str(tmp_path / "rm"), "--json"])
    assert json.loads(out)["waypoints_eye"] == first["waypoints_eye"]


def test_roadmap_options_reach_the_roadmap_built_on_first_need(capsys, tmp_path):
    """--seed and --lazy shape the roadmap of an "auto" plan; --save-roadmap writes one even
    when the straight line was free."""
    ends = args("--from-eye", LENS_FRONT) + args("--to-eye", LENS_BEHIND)
    code, out, _ = run(capsys, ["plan"] + ends + ["--nodes", "80", "--seed", "3", "--lazy",
                                                  "--save-roadmap", str(tmp_path / "a"),
                                                  "--no-timing", "--json"])
    s = json.loads(out)
    assert code == 0 and s["planner"] == "PRM" and s["roadmap"]["lazy"]
    meta = json.loads((tmp_path / "a" / "roadmap.json").read_text())
    assert meta["seed"] == 3 and meta["lazy"] and meta["nodes"] == 80
    near = LENS_BEHIND + [0.001, 0, 0, 0, 0]
    code, out, _ = run(capsys, ["plan"] + args("--from-eye", LENS_BEHIND) + args("--to-eye", near)
                       + ["--nodes", "60", "--save-roadmap", str(tmp_path / "b"), "--no-timing"])
    assert code == 0 and "planner linear" in out
    assert "roadmap PRM (60 nodes, " in out and f"saved to {tmp_path / 'b'}" in out
    assert json.loads((tmp_path / "b" / "roadmap.json").read_text())["nodes"] == 60


def test_unreachable_tip_end_is_a_result_in_json(capsys):
    code, out, _ = run(capsys, ["plan"] + args("--from-eye", LENS_BEHIND)
                       + ["--to-tip", "0", "0", "0", "0", "0", "1", "--json", "--no-timing"])
    s = json.loads(out)
    assert code == 1 and s["status"] == "unreachable_goal" and "IK did not reach" in s["message"]


def test_joint_ends(capsys, robot):
    code, out, _ = run(capsys, ["plan"] + args("--from-q", robot.from_eye(LENS_BEHIND))
                       + args("--to-eye", LENS_BEHIND + [0.001, 0, 0, 0, 0]) + ["--json"])
    assert code == 0 and json.loads(out)["planner"] == "linear"


def test_no_plan_exits_1_with_the_reason(capsys):
    code, out, _ = run(capsys, ["plan"] + args("--from-eye", LENS_BEHIND + [0.03, 0, 0, 0, 0])
                       + args("--to-eye", LENS_BEHIND))
    assert code == 1 and out.startswith("sheris plan: no plan (invalid_start)") and "retina" in out
    code, out, _ = run(capsys, ["plan"] + args("--from-eye", LENS_FRONT)
                       + args("--to-eye", LENS_BEHIND) + ["--method", "linear", "--json"])
    assert code == 1 and json.loads(out)["status"] == "linear_blocked"


@pytest.mark.parametrize("extra, message", [
    ([], "exactly one of --to-eye"),
    (["--to-eye", "1", "2"], "--to-eye: expected 5 numbers (got 2)"),
    (["--to-eye", "0.005", "x", "0", "0", "0"], "--to-eye: expected 5 numbers"),
    (["--to-eye", "0.005", "nan", "0", "0", "0"], "goal_eye: must be finite"),
    (["--to-tip", "0", "0", "0.0119", "0", "0", "-1"], "outside the eye"),
    (["--to-tip", "0", "0", "0.001", "0", "0", "0"], "--to-tip: direction_in_eye: must not be zero"),
    (["--to-eye", "0.005", "0", "0", "0", "0", "--method", "RRT"], "--method"),
    (["--to-eye", "0.005", "0", "0", "0", "0", "--nodes", "1"], "--nodes"),
    (["--to-eye", "0.005", "0", "0", "0", "0", "--method", "linear_tip"], "needs --from-tip"),
    (["--to-q", "0.001", "0", "0", "0", "0", "0", "0"], "--to-q: the shaft misses the trocar"),
    (["--to-eye", "0.005", "0", "0", "0", "0", "--roadmap", "/nonexistent/rm"], "cannot read"),
    (["--to-eye", "0.005", "0", "0", "0", "0", "--roadmap", "rm", "--seed", "1"],
     "not with --roadmap"),
    (["--to-eye", "0.0081", "0.8224", "-0.0752", "-0.526", "-0.5826", "--no-timing", "--nodes",
      "20", "--save-roadmap", "/dev/null/rm"], "--save-roadmap: cannot create the directory"),
])
def test_bad_input_is_one_line_exit_2(capsys, extra, message):
    code, out, err = run(capsys, ["plan"] + args("--from-eye", LENS_BEHIND) + extra)
    assert code == 2 and out == ""
    assert err.count("\n") == 1 and err.startswith("sheris plan: error:") and message in err
