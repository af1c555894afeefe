"""``sheris evaluate --plant realistic``: the ideal plant beside the realistic one, in the JSON
(each entry the realistic run with the ideal one under ``ideal``), the terminal table (cells
``ideal / realistic``) and the HTML report (a table with both columns per metric). A short
trajectory stands in for the standard ones (the same code path, seconds instead of minutes)."""

from __future__ import annotations

import json
import re

import pytest

from sheris import trajectories
from sheris.control import ControllerConfig
from sheris.evaluation import run_trajectory, summarise
from sheris.evaluation.report import COMPARED, comparison_table

from .short_run import short_trajectory


@pytest.fixture()
def short_standard(robot, monkeypatch):
    """Every standard trajectory name builds the short trajectory."""
    traj = short_trajectory(robot)
    monkeypatch.setattr(trajectories, "build", lambda robot, name, dt: traj)
    return traj


@pytest.mark.slow  # three short runs: ~20 s of CPU
def test_evaluate_on_a_realistic_plant_shows_the_ideal_beside_it(robot, short_standard,
                                                                 tmp_path, capsys):
    from sheris.cli.main import main

    html = tmp_path / "r.html"
    assert main(["evaluate", "--plant", "realistic", "--trajectories", "cannulation", "--json",
                 "-o", str(html), "--check"]) == 0
    (entry,) = json.loads(capsys.readouterr().out)
    assert entry["plant"] == "realistic" and set(entry["ideal"]) == set(entry) - {"plant",
                                                                                 "ideal"}
    # the ideal column is the ideal plant's own run (independently simulated here)
    ideal = summarise(robot, run_trajectory(robot, short_standard, ControllerConfig(),
                                            settle=0.5))
    assert entry["ideal"]["position_rms"] == pytest.approx(ideal.position_rms, rel=1e-12)
    assert entry["ideal"]["rcm_max"] == pytest.approx(ideal.rcm_max, rel=1e-12)
    # the realistic plant is worse than the perfect one, and within the goals
    assert entry["position_rms"] > 3 * entry["ideal"]["position_rms"]
    assert entry["position_rms"] <= 20e-6 and entry["rcm_max"] <= 50e-6
    assert entry["violations_total"] == 0
    text = html.read_text()
    assert "Ideal and realistic plant side by side" in text
    for key in COMPARED:
        assert key in text
    cells = re.findall(r"<th>ideal</th><th>realistic</th>", text)
    assert len(cells) == len(COMPARED)

    # the terminal: each cell "ideal / realistic"
    from io import StringIO

    from rich.console import Console

    from sheris.cli.control import _print_table
    from sheris.evaluation import Metrics

    buf = StringIO()
    realistic = Metrics(**{k: v for k, v in entry.items() if k not in ("plant", "ideal")})
    _print_table(Console(file=buf, width=200), [realistic], [Metrics(**entry["ideal"])],
                 "realistic")
    out = " ".join(buf.getvalue().split())  # the title wraps at the table's width
    assert "ideal / realistic plant" in out
    rms = f"{entry['ideal']['position_rms'] * 1e6:.3g} / {entry['position_rms'] * 1e6:.3g}"
    assert re.search(r"tip RMS \[um\]\s*│\s*" + re.escape(rms), out)


@pytest.mark.slow  # one short run (IK, the controller's first cycles): ~10 s
def test_on_the_ideal_plant_the_output_is_unchanged(robot, short_standard, capsys):
    from sheris.cli.main import main

    assert main(["evaluate", "--trajectories", "cannulation", "--json", "--no-report"]) == 0
    (entry,) = json.loads(capsys.readouterr().out)
    assert "ideal" not in entry and "plant" not in entry


def test_the_comparison_table_pairs_rows_by_trajectory():
    row = {k: 1.0 for k in COMPARED} | {"trajectory": "a", "violations": 0}
    bad = {**row, "tip RMS [um]": 25.0, "violations": 2}
    table = comparison_table([row], [bad], "realistic")
    assert table.count("<tr>") == 3  # two header rows, one trajectory
    assert '<span class="fail">25</span>' in table and '<span class="fail">2</span>' in table
    assert '<span class="pass">1</span>' in table
    with pytest.raises(ValueError, match="ideal_rows"):
        comparison_table([row], [{**bad, "trajectory": "b"}], "realistic")


def test_the_ablation_table_has_a_row_per_plant_and_a_column_per_trajectory():
    from sheris.evaluation.plant_ablation import markdown

    rows = [{"plant": p, "trajectory": t, "tip_rms": rms, "rcm_max": 2e-9, "violations": v}
            for t in ("circle", "cannulation")
            for p, rms, v in (("ideal", 1.2e-7, 0), ("latency", 1.6e-7, 0), ("snake", 2e-5, 3))]
    lines = markdown(rows).splitlines()
    assert lines[0] == "| plant | circle | cannulation |"
    assert lines[2] == "| ideal | 0.12 / 0.00 | 0.12 / 0.00 |"
    assert lines[4] == "| snake | 20.00 / 0.00 (3 viol.) | 20.00 / 0.00 (3 viol.) |"
    assert len(lines) == 5
