"""``--plant ideal|realistic|FILE`` on the commands: parsed, validated before any work."""

from __future__ import annotations

import json

import pytest

from sheris.cli.main import main


def test_sim_runs_on_the_realistic_plant(capsys):
    assert main(["sim", "--plant", "realistic", "--duration", "0.1", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["samples"] == 101


@pytest.mark.parametrize("command", [["sim", "--duration", "0.1"], ["evaluate", "--no-report"],
                                     ["teleop", "--script", "still", "--duration", "0.1"]])
def test_a_bad_plant_file_is_one_line_naming_the_field(tmp_path, capsys, command):
    f = tmp_path / "plant.toml"
    f.write_text("[plant]\nlatency = -0.002\n")
    assert main(command + ["--plant", str(f)]) == 2
    err = capsys.readouterr().err
    assert "plant.latency: must be >= 0 (got -0.002)" in err
    assert "Traceback" not in err


def test_the_realistic_preset_needs_a_plant_section(tmp_path, capsys):
    from sheris.model import params

    text = params.reference_path().read_text()
    robot = tmp_path / "robot.toml"
    robot.write_text(text[:text.index("[plant]")])
    assert main(["sim", "--robot", str(robot), "--plant", "realistic", "--duration", "0.1"]) == 2
    assert "no [plant] section" in capsys.readouterr().err


def test_a_bad_plant_section_in_the_robot_file_fails_on_load(tmp_path, capsys):
    from sheris.model import params

    robot = tmp_path / "robot.toml"
    robot.write_text(params.reference_path().read_text().replace(
        "hold_rate = 500.0", "hold_rate = -500.0"))
    assert main(["sim", "--robot", str(robot), "--duration", "0.1"]) == 2
    assert "plant.hold_rate: must be > 0 (got -500.0)" in capsys.readouterr().err
