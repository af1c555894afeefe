"""The engines give the same runs: this process, 2 local processes and Ray's local cluster;
an interrupted study resumes without redoing what was done."""

from __future__ import annotations

import importlib.util
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from sheris.evaluation import EvaluationRun
from sheris.study import load
from sheris.study.runner import run_study

from .conftest import behaviour

#: Each test simulates a few runs (seconds on 2 cores); `make test-fast` leaves them out.
pytestmark = pytest.mark.slow


def test_the_serial_run_is_complete_and_every_run_ran(small_reference):
    study, records, directory = small_reference
    assert len(records) == study.runs == 6
    for rid, r in records.items():
        assert r["error"] is None, r["error"]
        assert (directory / "runs" / r["file"]).exists()
        assert set(r["values"]) == {v.field for v in study.vary}
    # the drawn values differ between samples (each its own seed), and agree between the runs
    # of one sample
    xyz = {r["sample"]: tuple(r["values"]["robot.tool.mount.xyz"]) for r in records.values()}
    assert len(set(xyz.values())) == study.samples
    for r in records.values():
        assert tuple(r["values"]["robot.tool.mount.xyz"]) == xyz[r["sample"]]


def test_two_workers_give_the_same_runs(small_reference, tmp_path):
    study, records, directory = small_reference
    outcome = run_study(study, tmp_path / "pool", workers=2)
    assert outcome.computed == study.runs
    assert behaviour(outcome.records) == behaviour(records)
    for rid in ("circle-00002", "teleop-adversarial-00001"):  # the run files too, bit for bit
        a = EvaluationRun.load(directory / "runs" / f"{rid}.npz").recording
        b = EvaluationRun.load(tmp_path / "pool" / "runs" / f"{rid}.npz").recording
        assert np.array_equal(a.q, b.q) and np.array_equal(a.fbg, b.fbg)


@pytest.mark.slow
@pytest.mark.skipif(importlib.util.find_spec("ray") is None,
                    reason="Ray is not installed (pip install 'sheris[ray]')")
def test_ray_local_cluster_gives_the_same_runs(small_reference, tmp_path):
    study, records, _ = small_reference
    outcome = run_study(study, tmp_path / "ray", workers=2, ray="local")
    assert outcome.computed == study.runs
    assert behaviour(outcome.records) == behaviour(records)


def test_ctrl_c_then_resume_skips_what_was_done(small_reference, tmp_path):
    study, records, _ = small_reference
    seen = []

    def interrupt_after_two(record):
        seen.append(record["id"])
        if len(seen) == 2:
            raise KeyboardInterrupt  # as Ctrl-C lands between two runs

    first = run_study(study, tmp_path / "out", workers=1, on_result=interrupt_after_two)
    assert first.interrupted and first.computed == 2
    files = sorted((tmp_path / "out" / "runs").glob("*"))
    assert len(files) == 4  # two runs: file and record each, no temporary left
    stamps = {f.name: f.stat().st_mtime_ns for f in files}
    second = run_study(study, tmp_path / "out", workers=2)
    assert not second.interrupted
    assert second.skipped == 2 and second.computed == study.runs - 2
    assert {f.name: f.stat().st_mtime_ns for f in files} == stamps  # not recomputed
    assert behaviour(second.records) == behaviour(records)
    third = run_study(study, tmp_path / "out", workers=2)
    assert third.computed == 0 and third.skipped == study.runs


def test_a_directory_of_another_study_is_refused(small_reference, tmp_path, small_study):
    import dataclasses

    study, _, directory = small_reference
    other = dataclasses.replace(study, text=study.text.replace("seed = 11", "seed = 12"))
    with pytest.raises(ValueError, match=r"^-o: the directory holds the runs of another study"):
        run_study(other, directory, workers=1)


@pytest.mark.slow
def test_killed_study_resumes_with_the_same_results(small_reference, tmp_path, small_study):
    """SIGKILL mid-study (no handler runs): no half-written run is taken for done."""
    study, records, _ = small_reference
    out = tmp_path / "killed"
    cmd = [sys.executable, "-m", "sheris.cli.main", "study", str(small_study), "-o", str(out),
           "--workers", "1", "--no-report"]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and len(list(out.glob("runs/*.json"))) < 2:
            time.sleep(0.05)
        proc.send_signal(signal.SIGKILL)
    finally:
        proc.wait(30)
    done = len(list(out.glob("runs/*.json")))
    assert 2 <= done < study.runs
    second = run_study(load(small_study), out, workers=1)
    assert second.skipped == done and second.computed == study.runs - done
    assert behaviour(second.records) == behaviour(records)


@pytest.mark.slow
def test_ctrl_c_on_the_command_stops_with_a_summary(tmp_path, small_study):
    out = tmp_path / "int"
    cmd = [sys.executable, "-m", "sheris.cli.main", "study", str(small_study), "-o", str(out),
           "--workers", "2"]
    # SIGINT back to its default in the child: under a shell's background job (`make test &`)
    # it is inherited as ignored, and Python then installs no KeyboardInterrupt handler
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env={**os.environ, "COLUMNS": "200"},
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and not list(out.glob("runs/*.json")):
        time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "interrupted after" in err and "the same command resumes" in err
    assert "Traceback" not in err
