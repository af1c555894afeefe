"""``sheris plan -o FILE``: the timed joint and tip trajectory as CSV or npz, read back checked,
and run by ``sheris sim --reference`` / ``sheris evaluate --reference``."""

import json

import numpy as np
import pytest

from sheris.cli.main import main
from sheris.planning.export import load_planned, planned_arrays, save_planned

from .conftest import LENS_BEHIND

NEAR = LENS_BEHIND + [0.001, 0.02, 0.02, 0.05, 0.0]


@pytest.fixture(scope="module")
def timed(robot, planner):
    res = planner.plan_eye(LENS_BEHIND, NEAR, method="linear")
    assert res.ok
    return planner.time(res, rate=200.0)


@pytest.mark.parametrize("suffix", [".csv", ".npz"])
def test_round_trip(robot, timed, tmp_path, suffix):
    path = save_planned(tmp_path / f"plan{suffix}", timed, robot)
    f = load_planned(path)
    ref = planned_arrays(timed, robot)
    for name, a in ref.items():
        assert np.array_equal(getattr(f, name), a), name  # repr() floats: exact in CSV too
    assert f.meta["rate_hz"] == 200.0 and f.meta["robot"] == robot.params.name
    # uniform grid from 0 covering the whole plan, at rest at the end
    assert f.t[0] == 0.0 and np.allclose(np.diff(f.t), 1 / 200.0) and f.t[-1] >= timed.duration
    assert np.allclose(f.qd[-1], 0.0, atol=1e-12)
    # oracles: the tip by forward kinematics, its velocity by finite differences
    tips = robot.forward_batch(f.q)[:, :3, 3] - robot.eye.centre_in_base
    assert np.allclose(f.tip_position_in_eye, tips, atol=1e-15)
    fd = np.gradient(f.tip_position_in_eye, f.t, axis=0)
    assert np.max(np.abs(fd - f.tip_velocity_in_eye)[2:-2]) < 0.05 * np.abs(fd).max() + 1e-9
    assert np.allclose(f.q[[0, -1]], robot.from_eye_batch(np.array([LENS_BEHIND, NEAR])),
                       atol=1e-9)
    traj = f.trajectory(robot)
    assert np.isclose(traj.duration, f.t[-1]) and np.allclose(traj.q_start, f.q[0])
    p, _ = traj.reference(f.t)
    assert np.allclose(p, tips, atol=1e-12)


def test_bad_files_are_named_errors(robot, timed, tmp_path):
    good = save_planned(tmp_path / "plan.npz", timed, robot)
    cut = tmp_path / "cut.npz"
    cut.write_bytes(good.read_bytes()[:200])
    text = tmp_path / "text.npz"
    text.write_text("not a zip")
    empty = tmp_path / "empty.csv"
    empty.write_text("")
    for path in (cut, text, empty):
        with pytest.raises(ValueError, match=str(path.name)):
            load_planned(path)
    csv = save_planned(tmp_path / "plan.csv", timed, robot)
    lines = csv.read_text().splitlines()
    header = lines[2].split(",")
    broken = tmp_path / "nan.csv"
    row = lines[5].split(",")
    row[3] = "nan"
    broken.write_text("\n".join(lines[:5] + [",".join(row)] + lines[6:]))
    with pytest.raises(ValueError, match="q: must be finite"):
        load_planned(broken)
    missing = tmp_path / "missing.csv"
    keep = [i for i, c in enumerate(header) if c != "tip_wz"]
    missing.write_text("\n".join(lines[:2] + [",".join(l.split(",")[i] for i in keep)
                                              for l in lines[2:]]))
    with pytest.raises(ValueError, match="'tip_wz': missing"):
        load_planned(missing)
    other = tmp_path / "other.csv"
    meta = json.loads(lines[1][1:])
    meta["robot_fingerprint"] = "0" * 16
    other.write_text("\n".join([lines[0], "# " + json.dumps(meta)] + lines[2:]))
    with pytest.raises(ValueError, match="another robot"):
        load_planned(other).trajectory(robot)
    with pytest.raises(ValueError, match="expected a .csv or .npz"):
        save_planned(tmp_path / "plan.txt", timed, robot)


def test_cli_plan_output_then_sim_reference(capsys, tmp_path):
    out = tmp_path / "plan.npz"
    argv = ["plan", "--from-eye", *map(repr, LENS_BEHIND.tolist()), "--to-eye",
            *map(repr, NEAR.tolist()), "--method", "linear", "--rate", "200", "-o", str(out)]
    assert main(argv) == 0
    assert f"timed trajectory written to {out}" in capsys.readouterr().out
    planned = load_planned(out)
    assert main(["sim", "--reference", str(out), "--json"]) == 0
    s = json.loads(capsys.readouterr().out)
    assert s["reference"] == str(out)
    assert np.isclose(s["duration"], planned.t[-1] + 0.5, atol=0.02)
    assert s["tip_error_max"] < 2e-4 and s["rcm_error_max"] < 5e-5  # it follows the plan


@pytest.mark.parametrize("argv, message", [
    (["-o", "/nonexistent/dir/plan.csv"], "--output: cannot write: no such directory"),
    (["-o", "plan.txt"], "--output: expected a .csv or .npz"),
    (["-o", "plan.csv", "--no-timing"], "not with --no-timing"),
])
def test_cli_output_checked_before_planning(capsys, argv, message):
    code = main(["plan", "--from-eye", *map(repr, LENS_BEHIND.tolist()), "--to-eye",
                 *map(repr, NEAR.tolist())] + argv)
    err = capsys.readouterr().err
    assert code == 2 and message in err and err.count("\n") == 1


def test_cli_reference_errors(capsys, tmp_path):
    bad = tmp_path / "bad.csv"
    bad.write_text("t\n0\n")
    for cmd in (["sim"], ["evaluate", "--no-report"]):
        assert main(cmd + ["--reference", str(bad)]) == 2
        err = capsys.readouterr().err
        assert "--reference:" in err and "bad.csv" in err and err.count("\n") == 1
