"""``sheris force``: simulate -> calibrate -> estimate round trip against the true forces, and
bad input (one-line error naming the problem, exit code 2)."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from sheris.cli.main import main
from sheris.force import Status
from sheris.force.csvio import ESTIMATE, TRUTH, CsvTable

TOOL = ["--perturb", "0.1", "--tool-seed", "7"]


def run(capsys, *argv):
    code = main(list(argv))
    out = capsys.readouterr()
    assert code == 0, out.err
    return out.out


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("force_cli")
    return {k: d / k for k in ("rig.csv", "val.csv", "samples.csv", "cal.json", "est.csv",
                               "nominal.csv")}


def test_round_trip(capsys, files, robot):
    f = {k: str(v) for k, v in files.items()}
    assert "148 rig readings" in run(capsys, "force", "simulate", "rig", "-o", f["rig.csv"], *TOOL)
    run(capsys, "force", "simulate", "validation", "-o", f["val.csv"], "--seed", "1", *TOOL)
    run(capsys, "force", "simulate", "samples", "-o", f["samples.csv"], "--seed", "2",
        "--count", "120", "--temperature", "5", *TOOL)
    out = run(capsys, "force", "calibrate", f["rig.csv"], "--validation", f["val.csv"],
              "-o", f["cal.json"])
    assert "residual RMS" in out and "validation on 200 held-out loads" in out
    doc = json.loads(files["cal.json"].read_text())
    assert doc["fit"]["validation"]["tip_force"]["rms"] < 0.2e-3
    assert doc["source"] == f["rig.csv"]
    out = run(capsys, "force", "estimate", f["samples.csv"], "--calibration", f["cal.json"],
              "--averaged", "200", "-o", f["est.csv"])
    assert "estimated 120 samples" in out

    est = CsvTable(files["est.csv"])
    assert est.header == list(ESTIMATE)
    truth = CsvTable(files["samples.csv"]).numbers(TRUTH)
    tip = est.numbers(("tip_fx", "tip_fy", "tip_fz"), finite=False)
    tip_std = est.numbers(("tip_std_x", "tip_std_y", "tip_std_z"), finite=False)
    lever = est.numbers(("lever_x", "lever_y", "lever_z"))
    observable = est.numbers(("axial_observable",))[:, 0] == 1
    want = np.where(observable[:, None], truth[:, :3],
                    truth[:, :3] - np.sum(truth[:, :3] * lever, 1)[:, None] * lever)
    assert np.all(np.abs(tip - want) < 5 * tip_std + 1e-12)
    sclera = est.numbers(("sclera_fx", "sclera_fy", "sclera_fz"), finite=False)
    sclera_std = est.numbers(("sclera_std_x", "sclera_std_y", "sclera_std_z"), finite=False)
    assert np.all(np.abs(sclera - truth[:, 3:6]) < 5 * sclera_std + 1e-12)
    depth = est.numbers(("insertion_depth",), finite=False)[:, 0]
    depth_std = est.numbers(("insertion_depth_std",), finite=False)[:, 0]
    known = np.isfinite(depth)
    assert known.mean() > 0.5
    assert np.all(np.abs(depth - truth[:, 6])[known] < 5 * depth_std[known])
    status = est.numbers(("status",))[:, 0].astype(int)
    assert np.all((status & Status.DEPTH_UNKNOWN) == (~known * int(Status.DEPTH_UNKNOWN)))
    with files["est.csv"].open() as fh:
        names = [row["status_names"] for row in csv.DictReader(fh)]
    assert all(n == "OK" or set(n.split("|")) <= {s.name for s in Status} for n in names)

    # without the calibration the as-built tool's bias (50 pm) ruins the tip force
    run(capsys, "force", "estimate", f["samples.csv"], "--averaged", "200",
        "-o", f["nominal.csv"])
    nominal = CsvTable(files["nominal.csv"]).numbers(("tip_fx", "tip_fy", "tip_fz"),
                                                      finite=False)
    assert np.nanmax(np.abs(nominal - want)) > 50 * np.nanmax(np.abs(tip - want))


def test_faults_and_dead_gratings_in_the_output(capsys, files, tmp_path):
    rows = list(csv.reader(files["samples.csv"].open()))
    rows[1][rows[0].index("dl_4")] = "nan"
    path = tmp_path / "faulty.csv"
    with path.open("w", newline="") as fh:
        csv.writer(fh).writerows(rows)
    out_path = tmp_path / "out.csv"
    out = run(capsys, "force", "estimate", str(path), "--dead", "8", "-o", str(out_path))
    assert "DEAD_GRATING 120" in out and "NONFINITE 1" in out
    est = CsvTable(out_path)
    assert np.all(np.isnan(est.numbers(("sclera_fx",), finite=False)))
    assert np.all(np.isfinite(est.numbers(("tip_fx",), finite=False)))


def test_bad_input(files, tmp_path, cli_error):
    f = {k: str(v) for k, v in files.items()}
    out = str(tmp_path / "x.csv")
    assert "missing column 'sher_x'" in cli_error("force", "estimate", f["rig.csv"],
                                                  "-o", out)
    rows = list(csv.reader(files["samples.csv"].open()))
    rows[3][rows[0].index("sher_tilt")] = "abc"
    bad = tmp_path / "bad.csv"
    with bad.open("w", newline="") as fh:
        csv.writer(fh).writerows(rows)
    err = cli_error("force", "estimate", str(bad), "-o", out)
    assert "row 4, column 'sher_tilt': not a number (got 'abc')" in err
    assert "cannot read" in cli_error("force", "estimate", str(tmp_path / "none.csv"),
                                      "-o", out)
    broken = tmp_path / "cal.json"
    broken.write_text(json.dumps({"format": "other"}))
    assert "format: unsupported calibration format" in cli_error(
        "force", "estimate", f["samples.csv"], "--calibration", str(broken), "-o", out)
    assert "--dead" in cli_error("force", "estimate", f["samples.csv"], "--dead", "a",
                                 "-o", out)
    assert "--averaged: must be >= 1" in cli_error("force", "estimate", f["samples.csv"],
                                                   "--averaged", "0", "-o", out)
    assert "missing column 'tip_fx'" in cli_error("force", "calibrate", f["samples.csv"],
                                                  "-o", str(tmp_path / "c.json"))
    assert "--perturb" in cli_error("force", "simulate", "rig", "-o", out,
                                    "--perturb", "-1")


def test_unwritable_output_is_a_one_line_error(files, tmp_path, cli_error):
    f = {k: str(v) for k, v in files.items()}
    nowhere = tmp_path / "missing-dir"
    for argv in (("force", "simulate", "samples", "--count", "3", "-o", str(nowhere / "s.csv")),
                 ("force", "calibrate", f["rig.csv"], "-o", str(nowhere / "c.json")),
                 ("force", "estimate", f["samples.csv"], "-o", str(nowhere / "e.csv"))):
        assert "cannot write: No such file or directory" in cli_error(*argv), argv
    assert not nowhere.exists()
