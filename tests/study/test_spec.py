"""Bad study files are refused before any run, in one line naming the field and the value."""

from __future__ import annotations

import sys

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from sheris.study import load, loads
from sheris.study.sample import build, draw, sample_seed
from sheris.study.tomltext import dumps
from sheris.study import paths

from .conftest import SMALL


def _edit(old: str, new: str) -> str:
    assert old in SMALL
    return SMALL.replace(old, new, 1)


BAD = [
    (_edit('name = "small"', 'name = "small"\nsampels = 3'), "sampels: unknown key"),
    (_edit('format = "sheris.study/1"', 'format = "sheris.study/9"'), "format: expected"),
    (_edit("samples = 3", "samples = 0"), "samples: must be >= 1 (got 0)"),
    (_edit("samples = 3", "samples = 2.5"), "samples: expected an integer (got 2.5)"),
    (_edit("seed = 11", "seed = -1"), "seed: must be >= 0 (got -1)"),
    (_edit("duration = 0.05", "duration = -1.0"), "duration: must be > 0 (got -1.0)"),
    (_edit('distribution = "normal"', 'distribution = "gaussian"'),
     "vary[0].distribution: must be one of ['choice', 'normal', 'uniform'] (got 'gaussian')"),
    (_edit("std = 50e-6", "std = -50e-6"), "vary[0].std: must be >= 0 (got -5e-05)"),
    (_edit("std = 50e-6", "sd = 50e-6"), "vary[0].std: missing"),
    (_edit("low = 75.0", "low = 500.0"), "vary[1].low: must be < high (300.0) (got 500.0)"),
    (_edit('field = "robot.tool.mount.xyz"', 'field = "robot.tool.mount.xzy"'),
     "vary[0].field: no field 'tool.mount.xzy' in the robot table (got 'robot.tool.mount.xzy')"),
    (_edit('field = "robot.tool.mount.xyz"', 'field = "robot.joints[7].origin.xyz"'),
     "vary[0].field: no field 'joints[7]' in the robot table"),
    (_edit('field = "robot.tool.mount.xyz"', 'field = "robo.tool.mount.xyz"'),
     "vary[0].field: expected <domain>.<path> with a domain of ['robot', 'plant', 'sim', "
     "'control'] (got 'robo.tool.mount.xyz')"),
    (_edit('field = "robot.tool.mount.xyz"', 'field = "robot.tool..xyz"'),
     "vary[0].field: malformed part ''"),
    (_edit('field = "robot.tool.mount.xyz"', 'field = "plant.latency"'),
     "vary[0].field: the study's plant is 'ideal': no [plant] to vary"),
    (_edit('field = "robot.tool.mount.xyz"', 'field = "robot.plant.latency"'),
     "vary[0].field: the plant is varied as plant.<path> (plant.latency)"),
    (_edit('field = "robot.tool.mount.xyz"', 'field = "robot.joints[0].name"'),
     "vary[0].distribution: normal draws numbers; robot.joints[0].name holds 'sher_x'"),
    (_edit('field = "sim.sclera_stiffness"', 'field = "sim.sclera_stifness"'),
     "vary[1].field: no field 'sclera_stifness' in the sim table"),
    (_edit('field = "sim.sclera_stiffness"', 'field = "robot.tool.mount.xyz[1]"'),
     "vary[1].field: overlaps vary[0].field ('robot.tool.mount.xyz')"),
    (_edit('values = [false, true]', 'values = []'), "vary[2].values: expected a non-empty"),
    (_edit('values = [false, true]', 'values = [false, true]\nweights = [1.0]'),
     "vary[2].weights: expected 2 numbers (one per value) (got [1.0])"),
    (_edit('values = [false, true]', 'values = [0, 1]'),
     "vary[2].field: sample 0 draws sim.eye_rotation = 1, which the sim refuses"),
    (_edit("low = 75.0", "low = -300.0"), "vary[1].field: sample 0 draws sim.sclera_stiffness = "),
    (_edit('names = ["circle"]', 'names = ["circel"]'),
     "cases[1].names[0]: expected one of ['circle', "),
    (_edit('stream = "adversarial"', 'stream = "random"'),
     "cases[0].stream: must be one of ['adversarial', 'circle', 'square', 'still']"),
    (_edit('mode = "teleop"', 'mode = "autonomous"'), "cases[0].mode: must be one of"),
    (_edit('mode = "teleop"\nstream = "adversarial"', 'mode = "planned"\nfile = "nope.npz"'),
     "cases[0].file: "),
    (SMALL + "\n[sim]\nseed = 3\n", "sim.seed: set by the study"),
    (SMALL + "\n[sim]\nsclera_stiffness = -1.0\n",
     "sim.sclera_stiffness: must be >= 0 (got -1.0)"),
    (SMALL + "\n[control]\nrcm_tolerence = 1e-5\n",
     "control.rcm_tolerence: unknown key"),
    (_edit('name = "small"', 'name = "small"\nplant = "realistik"'), "plant file: cannot read"),
    ("format = ", "study file: not valid TOML"),
]


@pytest.mark.parametrize("text, message", BAD, ids=[m[:40] for _, m in BAD])
def test_bad_study_files_are_refused_naming_the_field(text, message, tmp_path, cli_error):
    path = tmp_path / "bad.toml"
    path.write_text(text, encoding="utf-8")
    err = cli_error("study", str(path), "-o", str(tmp_path / "out"), "--workers", "1")
    assert message in err, err
    assert not (tmp_path / "out" / "runs").exists()  # refused before any run


def test_plant_timing_of_a_drawn_value_is_checked_up_front():
    text = _edit('name = "small"', 'name = "small"\nplant = "realistic"') + (
        '\n[[vary]]\nfield = "plant.latency"\ndistribution = "uniform"\nlow = 0.001\n'
        'high = 0.004\n')
    study = loads(text)
    with pytest.raises(ValueError, match=r"vary\[3\]\.field: sample 0 draws plant.latency = "
                       r".*whole number of timesteps"):
        build(study, 0)


def test_the_shipped_default_study_is_valid_and_makes_1000_runs():
    from sheris.cli.study import default_study_path

    study = load(default_study_path())
    assert study.runs == 1000 and study.plant == "realistic"
    for k in (0, 1, 199):
        build(study, k)


def test_sample_seeds_are_spawned_by_index():
    for seed in (0, 7, 2**40):
        spawned = np.random.SeedSequence(seed).spawn(5)
        for k in range(5):
            assert np.array_equal(sample_seed(seed, k).generate_state(4),
                                  spawned[k].generate_state(4))


def test_draws_follow_their_distributions():
    text = SMALL.replace("samples = 3", "samples = 400") + (
        '\n[[vary]]\nfield = "robot.force_sensor.calibration.K_I"\ndistribution = "normal"\n'
        'apply = "scale"\nstd = 0.05\neach = false\n'
        '\n[[vary]]\nfield = "robot.snake.joint_count"\ndistribution = "choice"\n'
        'values = [10, 12]\nweights = [1.0, 3.0]\n')
    study = loads(text)
    rows = [draw(study, k) for k in range(study.samples)]
    xyz = np.array([r["robot.tool.mount.xyz"] for r in rows])
    assert abs(xyz.mean()) < 4 * 50e-6 / np.sqrt(xyz.size)
    assert 0.9 < xyz.std() / 50e-6 < 1.1
    k = np.array([r["sim.sclera_stiffness"] for r in rows])
    assert k.min() >= 75.0 and k.max() < 300.0 and 160 < k.mean() < 215
    nominal = np.array([[1.2e-9, 0.0], [-6.0e-10, 1.0392304845413264e-9],
                        [-6.0e-10, -1.0392304845413264e-9]])
    gains = []
    for r in rows:  # each = false: one gain for the whole matrix
        m = np.array(r["robot.force_sensor.calibration.K_I"])
        g = m[0, 0] / nominal[0, 0]
        assert np.allclose(m, g * nominal, rtol=1e-12, atol=0.0)
        gains.append(g)
    assert 0.045 < np.std(gains) < 0.055
    counts = [r["robot.snake.joint_count"] for r in rows]
    assert set(counts) == {10, 12} and 0.68 < counts.count(12) / len(counts) < 0.82
    assert all(isinstance(c, int) for c in counts)


_scalars = st.one_of(st.booleans(), st.integers(-2**40, 2**40),
                     st.floats(allow_nan=False, allow_infinity=False),
                     st.text(max_size=8))
_keys = st.text(st.characters(codec="ascii", exclude_categories=("Cc",)), min_size=1,
                max_size=6)


def _tables(depth):
    values = st.one_of(_scalars, st.lists(_scalars, max_size=3),
                       st.lists(st.lists(st.floats(allow_nan=False, allow_infinity=False),
                                         max_size=2), max_size=2))
    if depth:
        values = st.one_of(values, _tables(depth - 1),
                           st.lists(_tables(depth - 1), min_size=1, max_size=2))
    return st.dictionaries(_keys, values, max_size=4)


@settings(max_examples=150, deadline=None)
@given(_tables(2))
def test_toml_text_reads_back_as_the_table(table):
    import tomllib

    assert tomllib.loads(dumps(table)) == table


@settings(max_examples=100, deadline=None)
@given(st.lists(st.one_of(st.sampled_from(["a", "b_2", "xyz"]), st.integers(0, 3)),
                min_size=1, max_size=5).filter(lambda k: isinstance(k[0], str)))
def test_paths_parse_their_own_text(keys):
    assert paths.parse(paths.text(tuple(keys))) == tuple(keys)


def test_bad_options_are_refused_before_any_run(small_study, tmp_path, cli_error,
                                                monkeypatch):
    out = str(tmp_path / "out")
    assert "--workers: expected an integer >= 1 (got 0)" in cli_error(
        "study", str(small_study), "-o", out, "--workers", "0")
    assert "--samples: expected an integer >= 1 (got 0)" in cli_error(
        "study", str(small_study), "-o", out, "--samples", "0")
    (tmp_path / "file").write_text("x", encoding="utf-8")
    assert "-o: cannot create the directory (a file is in the way)" in cli_error(
        "study", str(small_study), "-o", str(tmp_path / "file"), "--workers", "1")
    monkeypatch.setitem(sys.modules, "ray", None)  # as where Ray is not installed
    assert "--ray: Ray is not installed (pip install 'sheris[ray]')" in cli_error(
        "study", str(small_study), "-o", out, "--ray", "local")
    assert "study file: cannot read" in cli_error("study", str(tmp_path / "none.toml"),
                                                  "-o", out)
    assert not (tmp_path / "out" / "runs").exists()


def test_the_study_names_its_robot_or_the_command_does(small_study, tmp_path, cli_error,
                                                       reference_text):
    robot = tmp_path / "robot.toml"
    robot.write_text(reference_text.replace("radius = 0.012", "radius = 0.0121"),
                     encoding="utf-8")
    assert load(small_study, robot=robot).robot_source == str(robot)
    named = tmp_path / "named.toml"
    named.write_text(SMALL.replace('name = "small"', 'name = "small"\nrobot = "robot.toml"'),
                     encoding="utf-8")
    study = load(named)
    assert study.robot_source == str(robot) and "0.0121" in study.robot_text
    assert "robot: the study names its robot file; leave out --robot" in cli_error(
        "study", str(named), "-o", str(tmp_path / "out"), "--robot", str(robot))
