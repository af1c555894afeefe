"""``sheris evaluate --mode cooperative``: bad options, configurations and report paths are
refused before anything is simulated; ``--json`` prints the metrics of each run and the HTML
report is written beside it (the long one is slow; the report's content is checked in
tests/sim/test_cooperative_sim.py)."""

from __future__ import annotations

import json
import time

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


def test_an_unwritable_report_is_refused_before_anything_runs(tmp_path, capsys):
    t0 = time.perf_counter()
    code = main(["evaluate", "--mode", "cooperative", "--trajectories", "cannulation",
                 "-o", str(tmp_path / "missing" / "coop.html")])
    err = capsys.readouterr().err
    assert code == 2 and "--output: cannot write" in err and "missing" in err
    assert "adaptive sclera force" not in err  # no run started
    assert time.perf_counter() - t0 < 20.0


def test_json_prints_both_runs_of_a_trajectory(capsys, tmp_path):
    report = tmp_path / "coop.html"
    code = main(["evaluate", "--mode", "cooperative", "--trajectories", "cannulation",
                 "--json", "--check", "-o", str(report)])
    rows = json.loads(capsys.readouterr().out)
    assert code == 0
    text = report.read_text(encoding="utf-8")  # the report beside the JSON
    assert text.count("<img ") == 2 and "<h2>cannulation</h2>" in text
    assert f"{rows[0]['sclera_force_max'] * 1e3:.3g}" in text
    assert [(r["name"], r["adaptive"]) for r in rows] == [("cannulation", True),
                                                          ("cannulation", False)]
    on, off = rows
    assert on["time_above_bound"] < 0.01 and off["time_above_bound"] > 0.0
    assert on["violations_total"] == 0 and on["tremor_attenuation_db"] >= 20.0
