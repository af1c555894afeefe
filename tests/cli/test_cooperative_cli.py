"""``sheris evaluate --mode cooperative``: bad options and configurations are refused before
anything is simulated; ``--json`` prints the metrics of each run (the long one is slow)."""

from __future__ import annotations

import json

from sheris.cli.main import main


def test_a_bad_cooperative_config_names_its_field_and_value(tmp_path, capsys):
    path = tmp_path / "coop.toml"
    path.write_text("[cooperative]\nsclera_bound = -0.05\n", encoding="utf-8")
    code = main(["evaluate", "--mode", "cooperative", "--cooperative-config", str(path),
                 "--json"])
    err = capsys.readouterr().err
    assert code == 2
    assert "cooperative.sclera_bound" in err and "-0.05" in err
    path.write_text("[cooperative]\nforce_gian = 1e-3\n", encoding="utf-8")
    assert main(["evaluate", "--mode", "cooperative", "--cooperative-config", str(path)]) == 2
    assert "force_gian" in capsys.readouterr().err


def test_unsupported_options_are_refused(capsys):
    code = main(["evaluate", "--mode", "cooperative", "--trajectories", "circle",
                 "--save-runs", "x"])
    assert code == 2
    assert "--mode cooperative" in capsys.readouterr().err
    assert main(["evaluate", "--mode", "cooperative", "--trajectories", "nope"]) == 2


def test_json_prints_both_runs_of_a_trajectory(capsys):
    code = main(["evaluate", "--mode", "cooperative", "--trajectories", "cannulation",
                 "--json", "--check"])
    rows = json.loads(capsys.readouterr().out)
    assert code == 0
    assert [(r["name"], r["adaptive"]) for r in rows] == [("cannulation", True),
                                                          ("cannulation", False)]
    on, off = rows
    assert on["time_above_bound"] < 0.01 and off["time_above_bound"] > 0.0
    assert on["violations_total"] == 0 and on["tremor_attenuation_db"] >= 20.0
