"""A small study for the engine tests: a few short runs (0.05 s of simulated time each) of an
adversarial teleoperation stream and the circle, under a drawn mount offset and sclera
stiffness."""

from __future__ import annotations

import pytest

SMALL = """\
format = "sheris.study/1"
name = "small"
samples = 3
seed = 11
duration = 0.05

[[cases]]
mode = "teleop"
stream = "adversarial"

[[cases]]
mode = "trajectory"
names = ["circle"]

[[vary]]
field = "robot.tool.mount.xyz"
distribution = "normal"
std = 50e-6

[[vary]]
field = "sim.sclera_stiffness"
distribution = "uniform"
low = 75.0
high = 300.0

[[vary]]
field = "sim.eye_rotation"
distribution = "choice"
values = [false, true]
"""


@pytest.fixture
def small_study(tmp_path):
    """The path of the small study's file."""
    path = tmp_path / "small.toml"
    path.write_text(SMALL, encoding="utf-8")
    return path


@pytest.fixture(scope="session")
def small_reference(tmp_path_factory):
    """The small study run in this process: ``(study, {id: record}, directory)``."""
    from sheris.study import load
    from sheris.study.runner import run_study

    base = tmp_path_factory.mktemp("small")
    path = base / "small.toml"
    path.write_text(SMALL, encoding="utf-8")
    study = load(path)
    outcome = run_study(study, base / "serial", workers=1)
    assert not outcome.interrupted and outcome.computed == study.runs
    return study, outcome.records, base / "serial"


def behaviour(records: dict) -> dict:
    """The records without this host's timing: what must not depend on the engine."""
    from sheris.study.record import TIMING

    out = {}
    for rid, r in records.items():
        r = dict(r)
        r.pop("wall_seconds", None)
        r.pop("cpu_seconds", None)
        if r["metrics"] is not None:
            r["metrics"] = {k: v for k, v in r["metrics"].items() if k not in TIMING}
        out[rid] = r
    return out
