"""The cooperative case of a study: the simulated surgeon on the drawn robot, the term on and
off, its metrics against the run file's own arrays, the same records on 1 and 2 workers, its
goals in the aggregates and the report; bad options named before anything runs."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from sheris.evaluation import EvaluationRun
from sheris.model.fields import ParameterError
from sheris.study import loads
from sheris.study.record import GOALS, MODE_GOALS, passed

from .conftest import behaviour

COOP = """\
format = "sheris.study/1"
name = "coop"
samples = 1
seed = 4
duration = 1.1

[[cases]]
mode = "cooperative"
names = ["circle"]

[[cases]]
mode = "cooperative"
names = ["circle"]
adaptive = false
[cases.cooperative]
sclera_bound = 0.05

[[vary]]
field = "robot.tool.mount.xyz"
distribution = "normal"
std = 20e-6

[[vary]]
field = "sim.sclera_stiffness"
distribution = "uniform"
low = 75.0
high = 300.0
"""


@pytest.mark.slow
@pytest.mark.serial  # a worker pool, like tests/study/test_engines.py
def test_cooperative_runs_are_scored_alike_on_any_worker_count(tmp_path):
    from sheris.study.aggregate import aggregate
    from sheris.study.report import write_report
    from sheris.study.runner import run_study

    study = loads(COOP)
    assert study.labels == ("cooperative-circle", "cooperative-off-circle")
    one = run_study(study, tmp_path / "one", workers=1)
    two = run_study(study, tmp_path / "two", workers=2)
    assert one.computed == two.computed == 2
    assert behaviour(one.records) == behaviour(two.records)
    for rid, r in one.records.items():
        assert r["error"] is None and r["mode"] == "cooperative", r["error"]
        assert set(passed(r)) == set(MODE_GOALS["cooperative"])
        m = r["metrics"]
        run = EvaluationRun.load(tmp_path / "one" / "runs" / r["file"])
        other = EvaluationRun.load(tmp_path / "two" / "runs" / r["file"])
        rec = run.recording
        for name in ("q", "qd", "sclera_force_in_base", "fbg"):  # bit for bit
            assert np.array_equal(getattr(rec, name), getattr(other.recording, name)), name
        assert rec.meta["study"]["id"] == rid
        assert 1.1 - 2e-3 <= rec.duration <= 1.1 + 2e-3
        # independent of the metrics' code: the recording's true sclera force and tip path
        sclera = np.linalg.norm(rec.sclera_force_in_base, axis=1)
        assert m["sclera_force_max"] == pytest.approx(sclera.max(), rel=0.05, abs=1e-4)
        bound = 0.05 if "off" in rid else 0.06
        assert m["sclera_over_bound"] == pytest.approx(m["sclera_force_max"] / bound)
        tip = rec.tip_pose[:, :3, 3] - np.asarray(run.robot().eye.centre_in_base)
        err = np.linalg.norm(tip - run.reference_position, axis=1)
        assert m["tip_rms_intended"] == pytest.approx(np.sqrt(np.mean(err ** 2)), rel=0.05)
        assert 0.0 <= m["sclera_above_bound"] <= 1.0 and m["tremor_attenuation"] > 10.0
        assert "tip_rms" not in m  # a tracking metric: not a cooperative run's
    summary = aggregate(study, list(one.records.values()))
    assert list(summary["goals"]) == ["rcm", "violations", "tremor", "sclera_time",
                                      "sclera_peak"]
    assert summary["goals"]["tremor"] == {"metric": "tremor_attenuation", "min": 20.0}
    assert summary["failure_rates"]["tremor"]["runs"] == 2
    assert "tip_rms" not in summary["metrics"]
    assert summary["metrics"]["sclera_over_bound"]["n"] == 2
    assert set(summary["sensitivity"]["sim.sclera_stiffness"]) >= {"fail_sclera_peak",
                                                                    "tremor_attenuation"}
    html = write_report(tmp_path / "r.html", study, summary, list(one.records.values()), {})
    text = html.read_text(encoding="utf-8")
    assert "tremor_attenuation" in text and "sclera_peak" in text and "cooperative-off" in text


def test_a_mixed_study_scores_each_run_on_its_modes_goals():
    from sheris.study.aggregate import aggregate

    study = loads(COOP.replace("duration = 1.1", "duration = 1.5") +
                  '[[cases]]\nmode = "teleop"\nstream = "still"\n')
    base = {"format": "sheris.study-run/1", "values": {}, "error": None, "file": None}
    ok = {"tip_rms": 1e-6, "rcm_max": 1e-6, "violations": 0, "tremor_attenuation": 30.0,
          "sclera_above_bound": 0.0, "sclera_over_bound": 0.5}
    records = [dict(base, id=f"{lb}-00000", label=lb, sample=0, mode=study.case(lb).mode,
                    metrics=dict(ok)) for lb in study.labels]
    records[0]["metrics"]["tremor_attenuation"] = 15.0   # a cooperative failure
    records[2]["metrics"]["tremor_attenuation"] = 15.0   # not a teleop run's goal
    records[2]["metrics"]["tip_rms"] = 1e-3              # a teleop failure
    s = aggregate(study, records)
    rates = s["failure_rates"]
    assert (rates["tremor"]["failures"], rates["tremor"]["runs"]) == (1, 2)
    assert (rates["tip_rms"]["failures"], rates["tip_rms"]["runs"]) == (1, 1)
    assert (rates["rcm"]["runs"], rates["any"]["failures"]) == (3, 2)
    assert "tip_rms" not in s["by_label"]["cooperative-circle"]["failure_rates"]
    assert "tremor" not in s["by_label"]["teleop-still"]["failure_rates"]


@settings(max_examples=60, deadline=None)
@given(att=st.floats(0.0, 60.0), above=st.floats(0.0, 1.0), over=st.floats(0.0, 3.0),
       rcm=st.floats(0.0, 1e-4), violations=st.integers(0, 3))
def test_the_cooperative_goals_are_the_evaluations(att, above, over, rcm, violations):
    metrics = {"tremor_attenuation": att, "sclera_above_bound": above,
               "sclera_over_bound": over, "rcm_max": rcm, "violations": violations}
    got = passed({"mode": "cooperative", "metrics": metrics})
    # sheris evaluate --mode cooperative's targets, written out here
    want = {"tremor": att >= 20.0, "rcm": rcm <= 50e-6, "violations": violations == 0,
            "sclera_time": above <= 0.01, "sclera_peak": over <= 1.5}
    assert got == want
    assert passed({"mode": "cooperative", "metrics": None}) == {g: False for g in want}
    assert GOALS["tremor"].at_least


@pytest.mark.parametrize("edit, message", [
    (("duration = 1.1", "duration = 0.5"),
     "duration: cases[0] (cooperative) needs runs of at least 1 s (got 0.5)"),
    (("sclera_bound = 0.05", "sclera_bound = -1.0"),
     "cases[1].cooperative.sclera_bound: must be > 0 (got -1.0)"),
    (("sclera_bound = 0.05", "adaptive = true"), "cases[1].cooperative: adaptive is the case"),
    (("adaptive = false", "adaptive = 0"), "cases[1].adaptive: expected true or false (got 0)"),
    (('names = ["circle"]\nadaptive', 'names = ["circle", "circle"]\nadaptive'),
     "cases[1].names: names a trajectory twice"),
    (("[cases.cooperative]", "[cases.surgeon]\ntremor_rms = -1e-6\n[cases.cooperative]"),
     "cases[1].surgeon.tremor_rms: must be >= 0 (got -1e-06)"),
    (("[cases.cooperative]", "[cases.surgeon]\nhand = 1\n[cases.cooperative]"),
     "cases[1].surgeon.hand: unknown field"),
    (("[cases.cooperative]", "[cases.surgeon]\neye_push_direction = [0, 0]\n"
      "[cases.cooperative]"), "cases[1].surgeon.eye_push_direction: expected an array of 3"),
])
def test_bad_cooperative_options_are_named(edit, message):
    text = COOP.replace(*edit)
    assert text != COOP
    with pytest.raises(ParameterError) as exc:
        loads(text)
    assert message in str(exc.value)
