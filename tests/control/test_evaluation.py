"""Evaluation: a short trajectory in the simulation, its metrics against the recording, and
the self-contained HTML report; the CLI on the standard set."""

import re

import numpy as np
import pytest

from sheris.control import ControllerConfig
from sheris.evaluation import run_trajectory, series, summarise
from sheris.evaluation.report import write_report
from sheris.trajectories import Path, TimingLimits, Trajectory, line, time_parameterise

from .plant import aimed, tip_in_eye


@pytest.fixture(scope="module")
def short_run(robot):
    q0 = aimed(robot, np.array([0.001, 0.0, -0.008]))
    p0, d0 = tip_in_eye(robot, q0), robot.forward(q0)[:3, 2]
    d1 = d0 + np.array([0.1, 0.0, 0.0])
    path = Path((line(p0, p0 + np.array([1e-3, 0.5e-3, 0.0]), d0, d1, "move"),))
    s = time_parameterise(path, TimingLimits(speed=1.5e-3), dt=1e-3)
    traj = Trajectory("short", "a 1.1 mm move", s, q0, q0[None], np.zeros(1), ("move",), 1e-3)
    result = run_trajectory(robot, traj, ControllerConfig(), settle=0.2)
    return traj, result


def test_run_metrics_match_the_recording(robot, short_run):
    traj, res = short_run
    s = series(robot, res)
    m = summarise(robot, res, s)
    rec = res.recording
    assert len(rec.t) == len(res.control.t) + 1 and rec.t[-1] == pytest.approx(traj.duration + 0.2)
    # independent recomputation of two metrics from the raw recording
    ref, _ = traj.reference(rec.t)
    err = np.linalg.norm(rec.tip_pose[:, :3, 3] - robot.eye.centre_in_base - ref, axis=1)
    assert m.position_max == pytest.approx(err.max())
    assert m.rcm_max == pytest.approx(rec.rcm_error.max())
    assert m.position_rms < 20e-6 and m.rcm_max < 20e-6 and m.violations_total == 0
    assert m.statuses["ok"] == len(res.control.t)
    assert 0 < m.controller_median <= m.controller_p99
    assert m.retina_min > robot.eye.retina_margin and m.lens_min > 0 and m.light_pipe_min > 0
    assert np.isfinite(m.tip_force_estimate_max) and m.sclera_force_max >= 0.0
    row = m.row()
    assert row["tip RMS [um]"] == pytest.approx(m.position_rms * 1e6)


def test_report_is_self_contained(robot, short_run, tmp_path):
    traj, res = short_run
    s = series(robot, res)
    m = summarise(robot, res, s)
    path = write_report(tmp_path / "r.html", robot, [res], [s], [m], title="test report")
    text = path.read_text()
    assert text.startswith("<!DOCTYPE html>") and "short" in text
    assert len(re.findall(r'src="data:image/png;base64,', text)) == 2
    assert not re.search(r'(src|href)="(http|/|\.)', text)  # nothing outside the file
    assert "tip RMS [um]" in text and 'class="pass"' in text


@pytest.mark.skipif(not hasattr(__import__("sheris").Robot, "solve_ik"),
                    reason="needs the inverse kinematics (Robot.solve_ik)")
def test_evaluate_cli_on_a_standard_trajectory(tmp_path, capsys):
    from sheris.cli.main import main

    out = tmp_path / "e.html"
    assert main(["evaluate", "--trajectories", "cannulation", "-o", str(out), "--check"]) == 0
    text = capsys.readouterr().out
    assert "cannulation" in text and "met" in text and out.exists()
    assert main(["evaluate", "--trajectories", "nope"]) == 2
