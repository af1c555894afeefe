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
    assert 0 < observable.sum() < len(observable)
    # the 3-D tip force where observable; elsewhere the components the unobserved part
    # enters are NaN (no number with a tiny std), the part across the lever in its columns
    assert np.isfinite(tip[observable]).all()
    assert np.all(np.isnan(tip[~observable]) == (np.abs(lever[~observable]) > 1e-9))
    assert np.all(np.isnan(tip) == np.isnan(tip_std))
    known = np.isfinite(tip)
    assert np.all(np.abs(tip - truth[:, :3])[known] < 5 * tip_std[known])
    lateral = est.numbers(("tip_lateral_fx", "tip_lateral_fy", "tip_lateral_fz"))
    lateral_std = est.numbers(("tip_lateral_std_x", "tip_lateral_std_y", "tip_lateral_std_z"))
    want = truth[:, :3] - np.sum(truth[:, :3] * lever, 1)[:, None] * lever
    assert np.all(np.abs(lateral - want) < 5 * lateral_std + 1e-12)
    assert np.all(est.numbers(("n_averaged",)) == 200)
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
    nominal = CsvTable(files["nominal.csv"]).numbers(
        ("tip_lateral_fx", "tip_lateral_fy", "tip_lateral_fz"))
    assert np.max(np.abs(nominal - want)) > 50 * np.max(np.abs(lateral - want))


def test_the_averaging_is_recorded_and_read_back(capsys, files, tmp_path, cli_error):
    """simulate writes n_averaged (200) per row; estimate reads it: the same estimate as with
    --averaged 200, a contradicting --averaged is an error, a file without it means 1."""
    f = {k: str(v) for k, v in files.items()}
    assert np.all(CsvTable(files["samples.csv"]).averaging() == 200)
    assert np.all(CsvTable(files["rig.csv"]).averaging() == 200)
    auto = tmp_path / "auto.csv"
    run(capsys, "force", "estimate", f["samples.csv"], "--calibration", f["cal.json"],
        "-o", str(auto))
    assert auto.read_text() == files["est.csv"].read_text()
    err = cli_error("force", "estimate", f["samples.csv"], "--averaged", "1",
                    "-o", str(tmp_path / "x.csv"))
    assert "--averaged 1: disagrees with the n_averaged column" in err and "(200)" in err
    rows = list(csv.reader(files["samples.csv"].open()))
    i = rows[0].index("n_averaged")
    old = tmp_path / "old.csv"
    with old.open("w", newline="") as fh:
        csv.writer(fh).writerows([r[:i] + r[i + 1:] for r in rows])
    one = tmp_path / "one.csv"
    run(capsys, "force", "estimate", str(old), "-o", str(one))
    assert np.all(CsvTable(one).numbers(("n_averaged",)) == 1)
    rows[2][i] = "2.5"
    bad = tmp_path / "bad.csv"
    with bad.open("w", newline="") as fh:
        csv.writer(fh).writerows(rows)
    assert "row 3, column 'n_averaged': expected an integer >= 1" in cli_error(
        "force", "estimate", str(bad), "-o", str(tmp_path / "y.csv"))


def test_a_straight_snake_writes_no_axial_tip_force(capsys, robot, tmp_path):
    """Issue 12: an AXIAL_UNOBSERVABLE row carried tip_fz with a tiny std. A straight snake:
    tip_fz and its std are empty (NaN), tip_fx, tip_fy are the measured ones."""
    from sheris.force import FbgSensor
    from sheris.force.csvio import write_samples

    sensor = FbgSensor.from_robot(robot)
    q = robot.from_eye([0.012, 0.1, -0.2, 0.0, 0.0])
    shifts = sensor.wavelength_shifts(q, [0.003, -0.002, 0.004], [0.03, 0.05, 0.0])
    path = write_samples(tmp_path / "s.csv", robot.joint_names, q[None], shifts[None], 1)
    out = tmp_path / "e.csv"
    run(capsys, "force", "estimate", str(path), "-o", str(out))
    with out.open() as fh:
        row = next(csv.DictReader(fh))
    assert "AXIAL_UNOBSERVABLE" in row["status_names"]
    assert row["tip_fz"] == "nan" and row["tip_std_z"] == "nan"
    assert abs(float(row["tip_fx"]) - 0.003) < 1e-9 and abs(float(row["tip_fy"]) + 0.002) < 1e-9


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
    # the sclera lost, the along-lever part too: the part across the lever remains
    assert np.all(np.isfinite(est.numbers(("tip_lateral_fx", "tip_lateral_fy"),
                                          finite=False)))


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
