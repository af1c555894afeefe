"""The fault campaign (``sheris fuzz``): the CI subset passes, results do not depend on the
worker count, and the campaign's checks catch what they are there to catch."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from sheris import Robot
from sheris.control import ControllerConfig
from sheris.evaluation import fuzz
from sheris.evaluation.fuzz import CampaignOptions, GratingFault, StreamRunner, run_campaign


@pytest.fixture(scope="module")
def robot():
    return Robot.reference()


@pytest.fixture(scope="module")
def runner(robot):
    return StreamRunner(robot, CampaignOptions(streams=1))


def test_ci_subset_of_200_streams_passes(robot):
    """The issue's CI subset: 200 random adversarial streams, every cycle checked."""
    report = run_campaign(robot, CampaignOptions(streams=200, seed=2026, workers=2))
    s = report.summary()
    assert s["streams"] == 200 and s["cycles"] == 200 * 500
    assert s["exceptions"] == 0, s["first_exceptions"]
    assert s["violations_total"] == 0, s["violations"]
    assert s["watchdog_events"] > 50  # dropouts past the watchdog happened...
    assert s["watchdog_to_hold_max_cycles"] <= 1  # ...and each held within one cycle
    assert s["faults_injected"] > 60 and s["faults_flagged"] == s["faults_injected"]
    assert s["fault_latency_max_samples"] <= fuzz.FAULT_LATENCY
    assert s["feedback_while_flagged"] == 0
    assert report.passed, s["first_failures"]


def test_results_do_not_depend_on_the_worker_count(robot):
    # the largest budget: a deadline cycle on a loaded host would make the runs differ
    one = run_campaign(robot, CampaignOptions(streams=6, seed=7, workers=1,
                                              cycle_budget=1.0)).streams
    two = run_campaign(robot, CampaignOptions(streams=6, seed=7, workers=2,
                                              cycle_budget=1.0)).streams
    for a, b in zip(one, two, strict=True):
        assert a._replace(worst_cycle=0.0) == b._replace(worst_cycle=0.0)


@pytest.mark.parametrize("kind", fuzz.FAULTS)
def test_each_injected_grating_fault_is_flagged(runner, kind, monkeypatch):
    monkeypatch.setattr(fuzz, "random_fault",
                        lambda rng, o: GratingFault(kind, 4, 0.1, 100e-12 if kind != "drift"
                                                    else 2e-9))
    runner.options = CampaignOptions(streams=1, fault_probability=1.0, glitch_probability=0.0)
    r = runner.run(0, np.random.SeedSequence(11))
    assert r.fault == f"{kind}@4"
    assert r.fault_latency is not None and r.fault_latency <= fuzz.FAULT_LATENCY
    assert r.feedback_while_flagged == 0


def test_a_healthy_stream_flags_no_fault(runner):
    runner.options = CampaignOptions(streams=1, fault_probability=0.0, glitch_probability=1.0)
    r = runner.run(0, np.random.SeedSequence(5))
    assert r.fault == "" and r.fault_latency is None and r.exceptions == ()
    assert not any(r.violations.values())


def test_a_watchdog_that_never_holds_fails_the_campaign(runner, monkeypatch):
    """Not vacuous: a mapping that keeps its last target through a dropout is caught."""
    from sheris.teleop.mapping import TeleopMapping

    real = TeleopMapping.target
    last = {}

    def never_holds(self, t, pose):
        out = real(self, t, pose)
        if out is None and id(self) in last:
            return last[id(self)]
        if out is not None:
            last[id(self)] = out
        return out

    monkeypatch.setattr(TeleopMapping, "target", never_holds)
    runner.options = CampaignOptions(streams=1, fault_probability=0.0, glitch_probability=0.0)
    bad = [runner.run(k, ss) for k, ss in enumerate(fuzz.stream_seeds(3, 8))]
    assert any(r.watchdog_latency is not None and r.watchdog_latency > 1 for r in bad)
    assert not all(map(fuzz._stream_passed, bad))


def test_violations_count_a_piece_across_the_light_pipe(robot):
    """The campaign's geometry check sees a tool whose last piece crosses the light pipe."""
    from sheris.kinematics.workspace import random_reachable
    from sheris.evaluation import metrics

    config = ControllerConfig()
    s = random_reachable(robot, 4000, np.random.default_rng(0))
    _, _, pipe = metrics.keepout_series(robot, s.q)
    bad = s.q[pipe < config.light_pipe_clearance]
    assert len(bad)
    v = fuzz.violations(robot, config, bad, np.zeros_like(bad), np.zeros(len(bad)))
    assert v["light_pipe"] == len(bad)
    fast = np.zeros_like(bad)
    fast[:, 0] = robot.velocity_limit[0] * 1.01
    assert fuzz.violations(robot, config, bad, fast, np.zeros(len(bad)))["joint_speed"] == len(bad)


def test_options_are_checked():
    with pytest.raises(ValueError, match="streams"):
        CampaignOptions(streams=0)
    with pytest.raises(ValueError, match="duration"):
        CampaignOptions(duration=float("nan"))
    with pytest.raises(ValueError, match="cycle_budget"):
        CampaignOptions(cycle_budget=0.0)
    with pytest.raises(ValueError, match="fault_probability"):
        CampaignOptions(fault_probability=2.0)


def test_cli_prints_the_table_as_json_and_rejects_bad_arguments():
    run = [sys.executable, "-m", "sheris.cli.main", "fuzz"]
    ok = subprocess.run(run + ["--streams", "2", "--seed", "1", "--json"], capture_output=True,
                        text=True, timeout=300)
    assert ok.returncode == 0, ok.stderr
    summary = json.loads(ok.stdout)
    assert summary["streams"] == 2 and summary["passed"] is True
    assert set(summary["violations"]) == set(fuzz.CONSTRAINTS)
    bad = subprocess.run(run + ["--streams", "0"], capture_output=True, text=True, timeout=120)
    assert bad.returncode == 2 and "streams" in bad.stderr
    assert "Traceback" not in bad.stderr and len(bad.stderr.strip().splitlines()) == 1
