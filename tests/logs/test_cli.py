"""``--mcap`` on ``sheris sim``, ``teleop`` and ``evaluate``: the log of the run, the same
recording as ``--record`` saves; bad paths refused in one line before the run starts."""

from __future__ import annotations

import json

import numpy as np
import pytest

from sheris.cli.main import main
from sheris.logs import read_recording
from sheris.sim.recording import Recording

from .test_roundtrip import assert_same


def test_sim_writes_the_recording_it_saves(tmp_path, capsys):
    npz, log = tmp_path / "run.npz", tmp_path / "run.mcap"
    assert main(["sim", "--duration", "0.2", "--record", str(npz), "--mcap", str(log),
                 "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["mcap"] == str(log)
    assert_same(read_recording(log), Recording.load(npz))


def test_teleop_writes_the_recording_and_the_controller_cycles(tmp_path, capsys):
    npz, log = tmp_path / "tele.npz", tmp_path / "tele"  # .mcap added, as --record adds .npz
    assert main(["teleop", "--script", "circle", "--duration", "0.2", "--record", str(npz),
                 "--mcap", str(log), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    back = read_recording(tmp_path / "tele.mcap")
    assert_same(back, Recording.load(npz))
    statuses = back.extra["control_status"]
    assert len(statuses) == summary["cycles"]
    assert {s: int(np.sum(statuses == s)) for s in set(statuses.tolist())} == summary["statuses"]


@pytest.mark.parametrize("argv", [
    ["sim", "--duration", "0.2"],
    ["teleop", "--script", "still", "--duration", "0.2"],
    ["serve", "--duration", "1", "--nice", "0"],
])
def test_an_unwritable_log_is_refused_before_the_run(argv, tmp_path, cli_error):
    err = cli_error(*argv, "--mcap", str(tmp_path / "missing" / "x.mcap"))
    assert "--mcap: cannot write" in err and "missing" in err


def test_evaluate_refuses_a_log_directory_with_a_file_in_the_way(tmp_path, cli_error):
    (tmp_path / "logs").write_text("a file")
    err = cli_error("evaluate", "--trajectories", "circle", "--mcap", str(tmp_path / "logs"),
                    "--no-report")
    assert "--mcap: cannot create the directory" in err


def test_keyboard_teleop_refuses_mcap(tmp_path, cli_error):
    err = cli_error("teleop", "--keyboard", "--mcap", str(tmp_path / "x.mcap"))
    assert "--mcap: only with --stream or --script" in err
