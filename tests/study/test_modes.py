"""The cases a study runs: a planned path tracked as its reference, scripted teleoperation
streams, and which robot the controller knows (an offset it does not know costs the RCM)."""

from __future__ import annotations

import numpy as np
import pytest

from sheris.evaluation import EvaluationRun
from sheris.study import loads
from sheris.study.runner import run_study

#: Each test simulates a few short runs; `make test-fast` leaves them out.
pytestmark = pytest.mark.slow


def test_a_planned_path_is_tracked_as_its_reference(robot, tmp_path):
    from sheris.planning.export import save_planned
    from sheris.planning.timing import time_path

    # 1 mm deeper along the shaft (eye coordinates: insertion, roll, pitch, snake pitch, yaw)
    timed = time_path(robot, [[0.0005, 0.8911, -0.7726, -0.4954, -0.6748],
                              [0.0015, 0.8911, -0.7726, -0.4954, -0.6748]], limit_fraction=0.5)
    save_planned(tmp_path / "plan.npz", timed, robot)
    (tmp_path / "s.toml").write_text(
        'format = "sheris.study/1"\nname = "p"\nsamples = 1\nseed = 0\nduration = 0.05\n'
        '[[cases]]\nmode = "planned"\nfile = "plan.npz"\n'
        '[[cases]]\nmode = "teleop"\nstream = "circle"\n', encoding="utf-8")
    from sheris.study import load

    study = load(tmp_path / "s.toml")
    assert study.labels == ("planned-plan", "teleop-circle")
    outcome = run_study(study, tmp_path / "out", workers=1)
    assert all(r["error"] is None for r in outcome.records.values())
    run = EvaluationRun.load(tmp_path / "out" / "runs" / "planned-plan-00000.npz")
    for i in (0, len(run.recording) // 2, len(run.recording) - 1):  # FK of the planned joints
        q, _, _ = timed.sample(float(run.recording.t[i]))
        tip = robot.forward(q)[:3, 3] - robot.eye.centre_in_base
        assert np.allclose(run.reference_position[i], tip, atol=1e-9)
    assert run.recording.meta["study"]["label"] == "planned-plan"
    assert outcome.records["planned-plan-00000"]["metrics"]["tip_rms"] < 20e-6


@pytest.mark.parametrize("model", ["nominal", "perturbed"])
def test_an_offset_the_controller_does_not_know_costs_the_rcm(model, tmp_path):
    offset = [300e-6, -200e-6, 0.0]
    study = loads(
        'format = "sheris.study/1"\nname = "m"\nsamples = 1\nseed = 0\nduration = 0.1\n'
        f'controller_model = "{model}"\n'
        '[[cases]]\nmode = "teleop"\nstream = "still"\n'
        '[[vary]]\nfield = "robot.tool.mount.xyz"\ndistribution = "choice"\n'
        f'values = [{offset}]\n')
    record = run_study(study, tmp_path / model, workers=1).records["teleop-still-00000"]
    assert record["error"] is None and record["values"]["robot.tool.mount.xyz"] == offset
    rcm = record["metrics"]["rcm_max"]
    size = float(np.linalg.norm(offset))
    if model == "nominal":  # the real shaft misses the trocar by about the offset
        assert rcm > 0.3 * size
    else:  # calibrated: the controller keeps the real shaft on the trocar
        assert rcm < 0.05 * size


def test_keep_runs_failures_keeps_the_files_of_the_failing_runs_only(tmp_path):
    study = loads(
        'format = "sheris.study/1"\nname = "k"\nsamples = 4\nseed = 2\nduration = 0.05\n'
        'keep_runs = "failures"\n[[cases]]\nmode = "teleop"\nstream = "still"\n'
        '[[vary]]\nfield = "robot.tool.mount.xyz"\ndistribution = "choice"\n'
        'values = [[0.0, 0.0, 0.0], [300e-6, -200e-6, 0.0]]\n')
    outcome = run_study(study, tmp_path / "out", workers=1)
    kinds = set()
    for rid, r in outcome.records.items():
        offset = r["values"]["robot.tool.mount.xyz"] != [0.0, 0.0, 0.0]
        kinds.add(offset)
        assert (r["file"] is not None) == offset  # the offset one fails the RCM goal
        assert (tmp_path / "out" / "runs" / f"{rid}.npz").exists() == offset
    assert kinds == {False, True}
    again = run_study(study, tmp_path / "out", workers=1)  # a run without a file is done too
    assert again.computed == 0


def test_keep_runs_worst_writes_only_the_worst_runs_files_run_again(tmp_path, capsys):
    import json

    from sheris.cli.main import main
    from sheris.study.runner import keep_run_files
    from sheris.study.store import StudyDir

    text = ('format = "sheris.study/1"\nname = "w"\nsamples = 3\nseed = 2\nduration = 0.05\n'
            'keep_runs = "worst"\n[[cases]]\nmode = "teleop"\nstream = "still"\n'
            '[[vary]]\nfield = "robot.tool.mount.xyz"\ndistribution = "choice"\n'
            'values = [[0.0, 0.0, 0.0], [300e-6, -200e-6, 0.0], [100e-6, 0.0, 0.0]]\n')
    (tmp_path / "w.toml").write_text(text, encoding="utf-8")
    out = tmp_path / "out"
    assert main(["study", str(tmp_path / "w.toml"), "-o", str(out), "--workers", "1",
                 "--json", "--no-report"]) == 0
    summary = json.loads(capsys.readouterr().out)
    worst = {summary["metrics"][m]["worst_run"] for m in ("tip_rms", "rcm_max", "violations")}
    files = {p.stem for p in (out / "runs").glob("*.npz")}
    assert files == worst and len(files) < 3  # the others kept their records only
    for rid in worst:  # the file run again is the run the record describes
        run = EvaluationRun.load(out / "runs" / f"{rid}.npz")
        record = json.loads((out / "runs" / f"{rid}.json").read_text())
        assert record["file"] == f"{rid}.npz"
        assert run.recording.meta["study"]["values"] == record["values"]
        assert any(rid in c for c in summary["worst_commands"].values())
    study = loads(text)
    other = next(p.stem for p in (out / "runs").glob("*.json") if p.stem not in worst)
    path = out / "runs" / f"{other}.json"
    record = json.loads(path.read_text())
    record["metrics"]["rcm_max"] *= 1.5  # a record the run does not reproduce
    path.write_text(json.dumps(record))
    with pytest.raises(ValueError, match=f"{other}: run again, its metrics differ"):
        keep_run_files(study, StudyDir(out, study), [other])
    assert not (out / "runs" / f"{other}.npz").exists()
