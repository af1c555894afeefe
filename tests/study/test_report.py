"""The command's end: summary.json and report.html from the runs in DIR, the failure table, and
the worst runs opening in the existing report and viewer."""

from __future__ import annotations

import json
import shutil

import pytest

from sheris.cli.main import main
from sheris.evaluation import EvaluationRun
from sheris.study.aggregate import aggregate

#: Simulates the small study once (the shared fixture); `make test-fast` leaves it out.
pytestmark = pytest.mark.slow


def test_the_command_reports_and_the_worst_run_opens(small_reference, tmp_path, capsys,
                                                     monkeypatch):
    study, records, directory = small_reference
    out = tmp_path / "done"
    shutil.copytree(directory, out)  # every run done: the command only aggregates
    monkeypatch.setenv("COLUMNS", "400")
    assert main(["study", study.source, "-o", str(out), "--workers", "2"]) == 0
    printed = capsys.readouterr().out
    summary = json.loads((out / "summary.json").read_text())
    assert summary["runs"] == study.runs and summary["errors"] == 0
    assert summary == json.loads(json.dumps(summary))  # plain JSON, no NaN
    want = aggregate(study, list(records.values()))
    assert summary["failure_rates"] == want["failure_rates"]
    assert summary["sensitivity"] == want["sensitivity"]
    assert "0 of them run now" in printed and "6 done before" in printed
    html = (out / "report.html").read_text()
    assert html.count("<img src=\"data:image/png;base64,") == 3
    worst = summary["metrics"]["tip_rms"]["worst_run"]
    assert f"worst tip_rms ({worst}), report: sheris report" in printed
    viewer = summary["worst_commands"][f"worst tip_rms ({worst}), viewer"]
    report_cmd = summary["worst_commands"][f"worst tip_rms ({worst}), report"]
    assert viewer in printed and report_cmd in printed
    # the printed commands run: the evaluation report of the worst run (no simulation) ...
    argv = report_cmd.split()[1:]
    assert main(argv + ["--json"]) == 0
    metrics = json.loads(capsys.readouterr().out)
    assert metrics[0]["position_rms"] == pytest.approx(
        summary["metrics"]["tip_rms"]["worst"], rel=1e-12)
    # ... and the viewer, served for a moment on a free port, with the run's own robot
    argv = viewer.split()[1:] + ["--view", "127.0.0.1:0", "--duration", "0.2", "--json"]
    assert main(argv) == 0
    served = json.loads(capsys.readouterr().out)
    assert served["samples"] == len(EvaluationRun.load(out / "runs" / f"{worst}.npz").recording)
