"""Evaluation run files: a saved run reloads to identical arrays and to exactly the same
metrics; bad files fail with the field and the value named; the Recording's extras."""

import dataclasses
import json

import numpy as np
import pytest

from sheris import Robot
from sheris.control import ControllerConfig
from sheris.evaluation import EvaluationRun, RobotInfo, series, summarise
from sheris.evaluation.runfile import FORMAT, fingerprint
from sheris.model import params as model_params
from sheris.sim import Recording
from sheris.sim.recording import CHANNELS

from .short_run import short_run as _short_run


@pytest.fixture(scope="module")
def short_run(robot):
    return _short_run(robot)


@pytest.fixture(scope="module")
def saved(short_run, tmp_path_factory):
    return short_run[1].save(tmp_path_factory.mktemp("runs") / "short")


def _assert_same_arrays(a, b, names, what):
    for name in names:
        x, y = getattr(a, name), getattr(b, name)
        assert x.dtype == y.dtype and x.shape == y.shape, f"{what}.{name}"
        np.testing.assert_array_equal(x, y, err_msg=f"{what}.{name}")


def test_a_saved_run_reloads_to_identical_arrays(short_run, saved):
    run = short_run[1]
    assert saved.name == "short.npz"
    back = EvaluationRun.load(saved)
    _assert_same_arrays(back.recording, run.recording, CHANNELS, "recording")
    _assert_same_arrays(back, run, ("reference_position", "reference_direction"), "run")
    _assert_same_arrays(back.control, run.control, [f.name for f in
                                                    dataclasses.fields(run.control)], "control")
    assert back.control.status.dtype.kind == "U" and back.control.iterations.dtype.kind == "i"
    assert back.recording.meta == run.recording.meta and len(back.recording.extra) == 0
    assert back.trajectory == run.trajectory and back.config == run.config
    assert back.robot_info == run.robot_info and back.wall_seconds == run.wall_seconds
    # the arrays are read-only, like the recording's
    with pytest.raises(ValueError):
        back.control.qd[0, 0] = 1.0
    # the file is a sheris recording: Recording.load reads it, extras and meta included
    rec = Recording.load(saved)
    assert rec.meta["evaluation"]["format"] == FORMAT
    np.testing.assert_array_equal(rec.extra["control_seconds"], run.control.seconds)


def test_metrics_from_the_file_equal_the_in_memory_metrics_exactly(robot, short_run, saved):
    run = short_run[1]
    back = EvaluationRun.load(saved)
    robot_back = back.robot()
    assert fingerprint(robot_back.params) == fingerprint(robot.params)
    s, s_back = series(robot, run), series(robot_back, back)
    _assert_same_arrays(s_back, s, [f.name for f in dataclasses.fields(s)], "series")
    m, m_back = summarise(robot, run, s), summarise(robot_back, back, s_back)
    np.testing.assert_equal(dataclasses.asdict(m_back), dataclasses.asdict(m))
    assert m_back.row() == m.row()


def test_the_run_knows_its_robot(robot, offset_robot, short_run, reference_text):
    run = short_run[1]
    # the reference robot came from a file: its text is embedded
    assert run.robot_info.parameters == reference_text
    assert run.robot_info.name == robot.params.name
    assert fingerprint(run.robot(robot).params) == fingerprint(robot.params)
    with pytest.raises(ValueError, match="differ from those the run was recorded with"):
        run.robot(offset_robot)
    # a robot not from a file: nothing embedded; the given robot must be the run's
    memory = Robot(model_params.loads(reference_text, source="<memory>"))
    info = RobotInfo.of(memory.params)
    assert info.parameters is None and info.fingerprint == run.robot_info.fingerprint
    bare = dataclasses.replace(run, robot_info=info)
    assert fingerprint(bare.robot().params) == info.fingerprint  # the reference robot
    with pytest.raises(ValueError, match="does not embed its robot's parameters"):
        bare.robot(offset_robot)
    forged_info = dataclasses.replace(info, parameters=reference_text, fingerprint="0" * 16)
    forged = dataclasses.replace(run, robot_info=forged_info)
    with pytest.raises(ValueError, match="fingerprint: does not match"):
        forged.robot()


def _rewrite(saved, tmp_path, *, meta=None, drop=(), arrays=None, name="bad.npz"):
    """A copy of the saved run with its meta changed by ``meta(dict)``, keys dropped and
    arrays replaced."""
    with np.load(saved, allow_pickle=False) as npz:
        data = {k: npz[k] for k in npz.files}
    if meta is not None:
        m = json.loads(str(data["meta"]))
        meta(m)
        data["meta"] = np.array(json.dumps(m))
    for k in drop:
        del data[k]
    data.update(arrays or {})
    path = tmp_path / name
    np.savez(path, **data)
    return path


def _ev(change):
    return lambda m: change(m["evaluation"])


@pytest.mark.parametrize("edit, message", [
    (dict(meta=_ev(lambda e: e.update(format="sheris.evaluation-run/2"))),
     r"evaluation.format: expected 'sheris.evaluation-run/1' \(got 'sheris.evaluation-run/2'\)"),
    (dict(meta=lambda m: m.pop("evaluation")), r"evaluation: missing from the recording's meta"),
    (dict(meta=_ev(lambda e: e["controller"].pop("rcm_tolerance"))),
     r"evaluation.controller.rcm_tolerance: missing"),
    (dict(meta=_ev(lambda e: e["controller"].update(rcm_tolerance=-1.0))),
     r"evaluation.controller.rcm_tolerance: must be > 0 \(got -1.0\)"),
    (dict(meta=_ev(lambda e: e["controller"].update(gain=1.0))),
     r"evaluation.controller.gain: unknown key \(got 1.0\)"),
    (dict(meta=_ev(lambda e: e["trajectory"].update(duration="long"))),
     r"evaluation.trajectory.duration: expected a number \(got 'long'\)"),
    (dict(meta=_ev(lambda e: e["robot"].update(parameters=3))),
     r"evaluation.robot.parameters: expected the parameter file's text or null \(got 3\)"),
    (dict(meta=_ev(lambda e: e.pop("wall_seconds"))), r"evaluation.wall_seconds: missing"),
    (dict(drop=["extra/control_status"]), r"extra/control_status: missing"),
    (dict(drop=["q"]), r"q: channel missing"),
    (dict(arrays={"extra/reference_position": np.zeros((5, 3))}),
     r"extra/reference_position: expected shape \(\d+, 3\) \(got \(5, 3\)\)"),
    (dict(arrays={"extra/control_qd": np.zeros((3, 6))}),
     r"extra/control_qd: expected shape \(\d+, 7\) \(got \(3, 6\)\)"),
    (dict(arrays={"extra/control_status": np.array(["ok", "lost"])}),
     r"extra/control_status: expected shape \(\d+,\) \(got \(2,\)\)"),
    (dict(arrays={"extra/control_status": np.zeros(3)}),
     r"extra/control_status: expected dtype of kind 'U' \(got float64\)"),
    (dict(arrays={"extra/control_iterations": np.zeros(3)}),
     r"extra/control_iterations: expected dtype of kind 'iu' \(got float64\)"),
])
def test_bad_run_files_name_the_field_and_the_value(saved, tmp_path, edit, message):
    path = _rewrite(saved, tmp_path, **edit)
    with pytest.raises(ValueError, match=message) as err:
        EvaluationRun.load(path)
    assert str(path) in str(err.value)


def test_bad_values_in_run_files(short_run, saved, tmp_path):
    run = short_run[1]
    m = len(run.control)
    status = run.control.status.astype("<U9")
    status[3] = "lost"
    with pytest.raises(ValueError, match=r"extra/control_status: expected values in .* "
                                         r"\(got 'lost'\)"):
        EvaluationRun.load(_rewrite(saved, tmp_path, arrays={"extra/control_status": status}))
    ref = np.array(run.reference_position)
    ref[7, 1] = np.nan
    with pytest.raises(ValueError, match=r"extra/reference_position: must be finite \(got 1 "):
        EvaluationRun.load(_rewrite(saved, tmp_path, arrays={"extra/reference_position": ref}))
    # NaN is a missing direction (position-only mode), allowed
    dirs = np.full((m, 3), np.nan)
    back = EvaluationRun.load(_rewrite(saved, tmp_path,
                                       arrays={"extra/control_target_direction": dirs}))
    assert np.all(np.isnan(back.control.target_direction))
    # in memory, the same checks name the object's fields
    with pytest.raises(ValueError, match=r"reference_position: expected shape"):
        dataclasses.replace(run, reference_position=ref[:-1])
    with pytest.raises(ValueError, match=r"control.t: expected at least one cycle"):
        dataclasses.replace(run.control, **{f.name: getattr(run.control, f.name)[:0]
                                            for f in dataclasses.fields(run.control)})
    with pytest.raises(ValueError, match=r"loop: its log is empty"):
        from sheris.control import Controller
        from sheris.control.modes import ControlLoop, HoldMode
        from sheris.evaluation import ControlLog

        ControlLog.from_loop(ControlLoop(Controller(Robot.reference(), ControllerConfig()),
                                         HoldMode(Robot.reference().eye)))


def test_recording_extras_round_trip(short_run, tmp_path):
    rec = short_run[1].recording
    extra = {"labels": np.array(["a", "bb"]), "counts": np.arange(4),
             "gaps": np.array([np.nan, 1.0]), "flags": np.array([True, False])}
    with_extra = dataclasses.replace(rec, extra=extra, meta={**rec.meta, "lab": {"operator": "x"}})
    back = Recording.load(with_extra.save(tmp_path / "extras"))
    assert set(back.extra) == set(extra) and back.meta["lab"] == {"operator": "x"}
    for k, v in extra.items():
        assert back.extra[k].dtype == v.dtype
        np.testing.assert_array_equal(back.extra[k], v)
        assert not back.extra[k].flags.writeable
    _assert_same_arrays(back, rec, CHANNELS, "recording")
    # a recording without extras (the files written before them) still loads, with none
    assert len(Recording.load(rec.save(tmp_path / "plain")).extra) == 0
    with pytest.raises(ValueError, match=r"extra: names must be identifiers \(got 'a/b'\)"):
        dataclasses.replace(rec, extra={"a/b": np.zeros(2)})
    with pytest.raises(ValueError, match=r"extra/obj: expected bool, integer, float or string"):
        dataclasses.replace(rec, extra={"obj": np.array([{}, 1], dtype=object)})
    with pytest.raises(ValueError, match=r"meta: not JSON-serialisable"):
        dataclasses.replace(rec, meta={"x": object()}).save(tmp_path / "m")
