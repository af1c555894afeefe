"""Evaluation: a short trajectory in the simulation, its metrics against the recording, the
self-contained HTML report built from the saved run file; the CLI on a standard trajectory,
simulated and saved, then the report rebuilt from the file."""

import json
import re

import numpy as np
import pytest

from sheris.evaluation import EvaluationRun, Metrics, series, summarise
from sheris.evaluation.report import summary_table, write_report

from .short_run import SETTLE, short_run as _short_run


@pytest.fixture(scope="module")
def short_run(robot):
    return _short_run(robot)


def test_run_metrics_match_the_recording(robot, short_run):
    traj, run = short_run
    s = series(robot, run)
    m = summarise(robot, run, s)
    rec = run.recording
    assert len(rec.t) == len(run.control.t) + 1
    assert rec.t[-1] == pytest.approx(traj.duration + SETTLE)
    # independent recomputation of two metrics from the raw recording and the trajectory
    ref, _ = traj.reference(rec.t)
    err = np.linalg.norm(rec.tip_pose[:, :3, 3] - robot.eye.centre_in_base - ref, axis=1)
    assert m.position_max == pytest.approx(err.max())
    assert m.rcm_max == pytest.approx(rec.rcm_error.max())
    assert m.position_rms < 20e-6 and m.rcm_max < 20e-6 and m.violations_total == 0
    # every cycle solved; a rare deadline cycle (the thread-CPU budget, which a VM's stolen time
    # can inflate on a loaded host: the campaign saw 6 in 250 000) is the safe answer, not an error
    assert m.statuses["ok"] + m.statuses["deadline"] == len(run.control.t)
    assert m.statuses["deadline"] <= 0.01 * len(run.control.t)
    assert 0 < m.controller_median <= m.controller_p99
    assert m.retina_min > robot.eye.retina_margin and m.lens_min > 0 and m.light_pipe_min > 0
    assert np.isfinite(m.tip_force_estimate_max) and m.sclera_force_max >= 0.0
    row = m.row()
    assert row["tip RMS [um]"] == pytest.approx(m.position_rms * 1e6)
    # the controller's own clearances are those of the state it was given: sample i
    np.testing.assert_allclose(run.control.clearances[:, 0], rec.rcm_error[:-1], atol=1e-12)
    np.testing.assert_allclose(run.control.clearances[:, 2], s.lens[:-1], atol=1e-12)
    np.testing.assert_allclose(run.control.clearances[:, 3], s.light_pipe[:-1], atol=1e-12)


def test_report_from_the_saved_run_is_self_contained(robot, short_run, tmp_path):
    _, run = short_run
    m = summarise(robot, run)
    back = EvaluationRun.load(run.save(tmp_path / "short.npz"))
    s2 = series(back.robot(), back)
    m2 = summarise(back.robot(), back, s2)
    path = write_report(tmp_path / "r.html", back.robot(), [back], [s2], [m2], title="test")
    text = path.read_text()
    assert text.startswith("<!DOCTYPE html>") and "short" in text
    assert len(re.findall(r'src="data:image/png;base64,', text)) == 2
    assert not re.search(r'(src|href)="(http|/|\.)', text)  # nothing outside the file
    assert "tip RMS [um]" in text and 'class="pass"' in text
    # the summary table rebuilt from the file is the in-memory run's
    assert summary_table([m.row()]) in text
    with pytest.raises(ValueError, match="runs: expected as many"):
        write_report(tmp_path / "x.html", robot, [back, back], [s2], [m2], title="test")


@pytest.mark.skipif(not hasattr(__import__("sheris").Robot, "solve_ik"),
                    reason="needs the inverse kinematics (Robot.solve_ik)")
def test_evaluate_saves_runs_and_report_rebuilds_from_them(tmp_path, capsys):
    from sheris.cli.main import main

    runs = tmp_path / "runs"
    assert main(["evaluate", "--trajectories", "cannulation", "--no-report", "--json",
                 "--check", "--save-runs", str(runs)]) == 0
    simulated = json.loads(capsys.readouterr().out)
    assert sorted(p.name for p in runs.iterdir()) == ["cannulation.npz"]

    # the report from the file (a directory stands for its runs), without simulating: exactly
    # the metrics of the simulated run, and their summary table
    rebuilt = tmp_path / "r.html"
    assert main(["report", str(runs), "-o", str(rebuilt), "--json", "--check"]) == 0
    assert json.loads(capsys.readouterr().out) == simulated
    text = rebuilt.read_text()
    assert summary_table([Metrics(**d).row() for d in simulated]) in text
    assert "Rebuilt without simulating" in text and "cannulation" in text


def test_report_cli_prints_the_table_and_fails_clearly(robot, short_run, tmp_path, capsys,
                                                       offset_robot):
    from sheris.cli.main import main

    path = short_run[1].save(tmp_path / "short.npz")
    assert main(["report", str(path), "--no-report", "--check"]) == 0
    text = capsys.readouterr().out
    assert "short" in text and "tip RMS [um]" in text and "met" in text
    # errors: one line, exit 2
    assert main(["evaluate", "--trajectories", "nope"]) == 2
    assert main(["report", str(tmp_path / "missing.npz")]) == 2
    assert "not a readable run file: cannot open" in capsys.readouterr().err
    (tmp_path / "empty").mkdir()
    assert main(["report", str(tmp_path / "empty")]) == 2
    assert "no .npz or .mcap run files" in capsys.readouterr().err
    assert main(["evaluate", "--trajectories", "cannulation", "--save-runs", str(path)]) == 2
    assert "--save-runs: cannot create the directory" in capsys.readouterr().err
    # the metrics need the run's own robot: another one is refused
    assert main(["--robot", offset_robot.params.source, "report", str(path)]) == 2
    assert "differ from those the run was recorded with" in capsys.readouterr().err


def test_a_directory_of_runs_reads_in_the_order_evaluate_writes_them(tmp_path):
    from sheris.cli.control import _run_files

    for name in ("zeta", "cannulation", "circle", "alpha"):
        (tmp_path / f"{name}.npz").write_bytes(b"")
    (tmp_path / "notes.txt").write_text("not a run")
    names = [p.name for p in _run_files([tmp_path, tmp_path / "circle.npz"])]
    assert names == ["circle.npz", "cannulation.npz", "alpha.npz", "zeta.npz", "circle.npz"]
