"""Output paths are checked before the work: every writing command, a bad path, one line,
exit 2, and the expensive part never starts."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from sheris.cli.main import main
from sheris.cli.outputs import output_directory, output_file


@pytest.fixture
def no_work(monkeypatch):
    """Make the expensive parts of the commands fail loudly if they are reached."""
    import sheris.evaluation as evaluation
    import sheris.sim as sim
    import sheris.trajectories as trajectories

    def reached(*a, **kw):
        raise AssertionError("the work started before the output path was checked")

    monkeypatch.setattr(trajectories, "build", reached)
    monkeypatch.setattr(evaluation, "run_trajectory", reached)
    monkeypatch.setattr(evaluation.runfile.EvaluationRun, "load", reached)
    monkeypatch.setattr(sim.Simulation, "run", reached)


def test_the_helper_checks_for_real(tmp_path):
    missing = tmp_path / "missing" / "x.html"
    with pytest.raises(ValueError, match=r"^-o: cannot write: No such file or directory "):
        output_file("-o", missing)
    assert not missing.parent.exists()
    with pytest.raises(ValueError, match="Is a directory"):
        output_file("-o", tmp_path)
    with pytest.raises(ValueError, match="Not a directory"):
        output_file("-o", "/dev/null/x.csv")
    with pytest.raises(ValueError, match="expected a file name"):
        output_file("-o", "")
    # a new file is not left behind; an existing one keeps its content (never truncated)
    new = tmp_path / "new.csv"
    assert output_file("-o", new) == new and not new.exists()
    old = tmp_path / "old.csv"
    old.write_text("keep me")
    assert output_file("-o", old) == old and old.read_text() == "keep me"
    # the writer's suffix is checked, not the name given
    assert output_file("--record", tmp_path / "run", suffix=".npz") == tmp_path / "run.npz"
    (tmp_path / "run.npz").mkdir()
    with pytest.raises(ValueError, match=r"--record: cannot write: Is a directory"):
        output_file("--record", tmp_path / "run", suffix=".npz")
    assert output_file("-o", None) is None and output_file("-o", "-", stdout=True) is None
    with pytest.raises(ValueError, match="cannot write to standard output"):
        output_file("-o", "-")


def test_the_directory_helper(tmp_path):
    d = tmp_path / "a" / "b"
    assert output_directory("--save-runs", d) == d and d.is_dir() and not any(d.iterdir())
    (tmp_path / "file").write_text("x")
    with pytest.raises(ValueError, match=r"--save-runs: cannot create the directory"):
        output_directory("--save-runs", tmp_path / "file")
    with pytest.raises(ValueError, match=r"--save-runs: cannot create the directory"):
        output_directory("--save-runs", tmp_path / "file" / "sub")


def test_a_read_only_directory_is_refused(tmp_path):
    """A directory the user may not write into (root may write anywhere but sysfs)."""
    if os.geteuid() == 0:
        if not os.path.isdir("/sys/kernel"):
            pytest.skip("root, and no sysfs to be refused by")
        ro = Path("/sys/kernel")
    else:
        ro = tmp_path / "ro"
        ro.mkdir()
        ro.chmod(0o500)
    try:
        with pytest.raises(ValueError, match="Permission denied"):
            output_file("-o", ro / "x.html")
        with pytest.raises(ValueError, match=r"--frames: cannot write into the directory "
                                             r"\(Permission denied\)"):
            output_directory("--frames", ro)
    finally:
        if os.geteuid() != 0:
            ro.chmod(0o700)


def _commands(tmp_path):
    bad = str(tmp_path / "nonexistent" / "out")
    run = str(tmp_path / "run.npz")
    open(run, "wb").close()
    stream = str(tmp_path / "s.csv")
    return [
        (["evaluate", "-o", bad + ".html"], "--output"),
        (["evaluate", "--no-report", "--save-runs", "/dev/null/runs"], "--save-runs"),
        (["report", run, "-o", bad + ".html"], "--output"),
        (["teleop", "--script", "still", "--record", bad + ".npz"], "--record"),
        (["teleop", "--script", "still", "--write-stream", bad + ".csv"], "--write-stream"),
        (["teleop", "--stream", stream, "--record", bad], "--record"),
        (["sim", "--record", bad + ".npz"], "--record"),
        (["sim", "--video", bad + ".mp4"], "--video"),
        (["sim", "--frames", "/dev/null/frames"], "--frames"),
        (["sim", "--gazebo-urdf", bad + ".urdf"], "--gazebo-urdf"),
        (["urdf", "-o", bad + ".urdf"], "--output"),
        (["plan", "--from-eye", "0.005", "0.8", "-0.1", "0", "0", "--to-eye", "0.006", "0.8",
          "-0.1", "0", "0", "--save-roadmap", "/dev/null/rm"], "--save-roadmap"),
        (["force", "simulate", "rig", "-o", bad + ".csv"], "--output"),
        (["force", "calibrate", run, "-o", bad + ".json"], "--output"),
        (["force", "estimate", run, "-o", bad + ".csv"], "--output"),
    ]


def test_every_writing_command_checks_its_output_first(tmp_path, cli_error, no_work,
                                                       monkeypatch):
    import sheris.planning as planning
    from sheris.force import csvio
    from sheris.teleop import session

    def reached(*a, **kw):
        raise AssertionError("the work started before the output path was checked")

    monkeypatch.setattr(planning.Planner, "plan_eye", reached, raising=False)
    monkeypatch.setattr(csvio, "read_rig", reached)
    monkeypatch.setattr(csvio, "read_samples", reached)
    monkeypatch.setattr(session.TeleopSession, "advance", reached)
    (tmp_path / "s.csv").write_text("not read\n")
    for argv, option in _commands(tmp_path):
        err = cli_error(*argv)
        assert f"error: {option}: cannot" in err, (argv, err)
    assert not (tmp_path / "nonexistent").exists()
