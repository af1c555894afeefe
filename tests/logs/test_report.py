"""``sheris report FILE.mcap``: an evaluated run written as a log (``write_run``, what
``evaluate --mcap`` writes) reads back into the same EvaluationRun, and the report's metrics
from the log equal those from the run's ``.npz``, number for number."""

from __future__ import annotations

import json

import numpy as np
import pytest

from control.short_run import short_run as _short_run
from sheris.cli.main import main
from sheris.evaluation import EvaluationRun, summarise
from sheris.logs import read_run, write_run
from sheris.sim.recording import UnreadableFile


@pytest.fixture(scope="module")
def files(robot, tmp_path_factory):
    run = _short_run(robot)[1]
    d = tmp_path_factory.mktemp("run")
    return run, run.save(d / "short.npz"), write_run(d / "short.mcap", robot, run)


def test_the_run_reads_back_whole(files):
    run, npz, mcap = files
    back, saved = read_run(mcap), EvaluationRun.load(npz)
    assert back.trajectory == saved.trajectory and back.config == saved.config
    assert back.robot_info == saved.robot_info and back.wall_seconds == saved.wall_seconds
    np.testing.assert_array_equal(back.reference_position, saved.reference_position)
    np.testing.assert_array_equal(back.reference_direction, saved.reference_direction)
    for name in ("qd", "status", "seconds", "iterations", "clearances", "position_error",
                 "direction_error", "target_position", "target_direction"):
        np.testing.assert_array_equal(getattr(back.control, name), getattr(saved.control, name),
                                      err_msg=name)
    np.testing.assert_allclose(back.control.t, saved.control.t, rtol=0, atol=1e-9)


def test_the_metrics_from_the_log_equal_those_from_the_npz(files):
    _, npz, mcap = files
    a, b = EvaluationRun.load(npz), read_run(mcap)
    assert summarise(a.robot(), a) == summarise(b.robot(), b)


def test_sheris_report_of_the_log_prints_the_npz_numbers(files, capsys):
    """A directory holding the run's .npz and its .mcap: both reported, the same numbers (the
    HTML report is written by the same code from the same metrics: not built again here)."""
    _, _, mcap = files
    assert main(["report", str(mcap.parent), "--json", "--no-report"]) == 0
    from_npz, from_mcap = json.loads(capsys.readouterr().out)
    assert from_npz == from_mcap


def test_a_plain_sim_log_is_not_a_run(log_file, cli_error):
    with pytest.raises(UnreadableFile, match="not a readable run log: evaluation: missing"):
        read_run(log_file)
    assert "not a readable run log" in cli_error("report", str(log_file), "--no-report")


def test_a_damaged_log_is_one_line(tmp_path, cli_error):
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(b"\x89MCAP0\r\n" + bytes(100))
    assert "not a readable run log" in cli_error("report", str(bad), "--no-report")


@pytest.mark.slow
def test_evaluate_mcap_writes_one_log_per_trajectory(tmp_path, monkeypatch, capsys):
    """``evaluate --mcap DIR`` beside ``--save-runs``: the log of the run reports as its .npz
    (a planned reference, the cheapest evaluation; some 20 s of CPU)."""
    monkeypatch.chdir(tmp_path)
    assert main(["plan", "--from-eye", "0.0005", "0.8911", "-0.7726", "-0.4954", "-0.6748",
                 "--to-eye", "0.0079", "0.8224", "-0.0752", "-0.526", "-0.5826", "--nodes",
                 "500", "-o", "plan.csv"]) == 0
    assert main(["evaluate", "--reference", "plan.csv", "--mcap", "logs", "--save-runs", "runs",
                 "--no-report", "--json"]) == 0
    capsys.readouterr()
    assert sorted(p.name for p in (tmp_path / "logs").iterdir()) == ["plan.mcap"]
    outputs = []
    for f in ("runs/plan.npz", "logs/plan.mcap"):
        assert main(["report", f, "--json", "--no-report"]) == 0
        outputs.append(json.loads(capsys.readouterr().out))
    assert outputs[0] == outputs[1]
