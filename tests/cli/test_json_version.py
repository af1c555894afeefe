"""The README's promise: every command takes ``--json`` (and prints JSON); ``force estimate``
writes to standard output with ``-o -``; ``sheris --version``."""

from __future__ import annotations

import csv
import io
import json
from importlib.metadata import version

import pytest

from sheris.cli.main import _leaf_parsers, build_parser, main


def test_version_is_the_package_metadata(capsys):
    with pytest.raises(SystemExit) as exit_:
        main(["--version"])
    assert exit_.value.code == 0
    assert capsys.readouterr().out == f"sheris {version('sheris')}\n"


def test_every_command_takes_json():
    parser = build_parser()
    leaves = [p for p in _leaf_parsers(parser)
              if not any(type(a).__name__ == "_SubParsersAction" for a in p._actions)]
    assert len(leaves) >= 12
    missing = [p.prog for p in leaves if "--json" not in p._option_string_actions]
    assert not missing, missing


@pytest.fixture(scope="module")
def force_files(tmp_path_factory):
    d = tmp_path_factory.mktemp("force")
    assert main(["force", "simulate", "rig", "-o", str(d / "rig.csv")]) == 0
    assert main(["force", "simulate", "samples", "--count", "5", "-o",
                 str(d / "samples.csv")]) == 0
    return d


def test_force_commands_print_json(force_files, capsys):
    d = force_files
    capsys.readouterr()
    assert main(["force", "simulate", "validation", "--count", "4", "-o", str(d / "v.csv"),
                 "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data == {"kind": "validation", "output": str(d / "v.csv"), "rows": 4}
    assert main(["force", "calibrate", str(d / "rig.csv"), "-o", str(d / "cal.json"),
                 "--validation", str(d / "v.csv"), "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["readings"] > 0 and set(data["residual_rms"]) == {"I", "II", "III"}
    assert data["validation"]["readings"] == 4
    assert main(["force", "estimate", str(d / "samples.csv"), "-o", str(d / "e.csv"),
                 "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["samples"] == 5 and isinstance(data["flags"], dict)


def test_force_estimate_to_standard_output(force_files, capsys):
    d = force_files
    assert main(["force", "estimate", str(d / "samples.csv"), "-o", str(d / "e.csv")]) == 0
    capsys.readouterr()
    assert main(["force", "estimate", str(d / "samples.csv"), "-o", "-"]) == 0
    out, err = capsys.readouterr()
    assert out == (d / "e.csv").read_text(encoding="utf-8")  # the same CSV, byte for byte
    rows = list(csv.reader(io.StringIO(out)))
    assert rows[0][0] == "tip_fx" and len(rows) == 6
    assert "estimated 5 samples" in err and "standard output" in err  # the summary: stderr
    assert not (d / "-").exists()


def test_force_estimate_json_and_stdout_conflict(force_files, cli_error):
    assert "--json: not with -o -" in cli_error(
        "force", "estimate", str(force_files / "samples.csv"), "-o", "-", "--json")


def test_teleop_json(capsys, tmp_path):
    assert main(["teleop", "--script", "still", "--duration", "0.3", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["time"] == pytest.approx(0.3) and not data["interrupted"]
    assert data["cycles"] > 0 and len(data["tip_in_eye"]) == 3 and data["record"] is None


def test_teleop_keyboard_refuses_what_it_cannot_do(cli_error):
    for option in (["--record", "x.npz"], ["--write-stream", "s.csv"]):
        assert "only with --stream or --script" in cli_error("teleop", "--keyboard", *option)
