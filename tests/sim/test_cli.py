"""``sheris sim``: the scripted circle with a summary, video, frames, recording; the Gazebo URDF."""

from __future__ import annotations

import json

import imageio.v2 as imageio
import numpy as np
import pytest

from sheris.cli.main import main
from sheris.sim import Recording


def test_sim_json_summary(capsys):
    assert main(["sim", "--duration", "0.5", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["samples"] == 501 and data["duration"] == pytest.approx(0.5)
    assert data["tip_error_max"] < 1e-4 and data["rcm_error_max"] < 1e-5
    assert data["real_time_factor"] > 0 and not data["rendering"]


def test_sim_video_frames_and_recording(tmp_path, capsys):
    video, frames, record = tmp_path / "out.mp4", tmp_path / "frames", tmp_path / "rec.npz"
    code = main(["sim", "--duration", "0.3", "--video", str(video), "--frames", str(frames),
                 "--fps", "10", "--size", "96", "64", "--record", str(record)])
    assert code == 0
    out = capsys.readouterr().out
    assert "real-time factor" in out and "(4 frames)" in out
    clip = imageio.mimread(video)
    assert len(clip) == 4 and clip[0].shape == (64, 192, 3)  # t = 0, 0.1, 0.2, 0.3 s
    pngs = sorted(frames.glob("frame_*.png"))
    assert len(pngs) == 4
    assert imageio.imread(pngs[0]).std() > 10
    rec = Recording.load(record)
    assert len(rec) == 301 and rec.meta["options"]["control_rate"] == 100.0
    assert np.all(np.isfinite(rec.fbg))


def test_sim_writes_the_gazebo_urdf(tmp_path, capsys):
    path = tmp_path / "sher.urdf"
    assert main(["sim", "--gazebo-urdf", str(path)]) == 0
    assert "ros2_control" in path.read_text()
    assert (tmp_path / "sher_controllers.yaml").exists()
    assert "Gazebo URDF written" in capsys.readouterr().out


@pytest.mark.parametrize("args, field", [
    (["--duration", "-1"], "duration"), (["--duration", "0.0005"], "duration"),
    (["--radius", "0"], "radius"), (["--control-rate", "300"], "control_rate"),
    (["--video", "out.avi"], "path"), (["--video", "clips.mp4"], "--video: cannot write: Is a"),
    (["--video", "missing/out.mp4"], "--video"), (["--record", "missing/run.npz"], "--record"),
    (["--frames", "taken"], "--frames"), (["--frames", "taken/frames"], "--frames"),
    (["--gazebo-urdf", "missing/sher.urdf"], "--gazebo-urdf")])
def test_sim_bad_input_is_one_line_exit_2(args, field, capsys, tmp_path, monkeypatch):
    """Bad numbers, and output files that cannot be written (a missing directory, a file where
    a directory is wanted, a directory where a file is), before any run."""
    monkeypatch.chdir(tmp_path)
    (tmp_path / "taken").write_text("a file")
    (tmp_path / "clips.mp4").mkdir()
    assert main(["sim", *args]) == 2
    err = capsys.readouterr().err
    assert err.startswith("sheris sim: error:") and field in err and err.count("\n") == 1
    assert not (tmp_path / "missing").exists()


def test_sim_video_failing_mid_run_is_one_line_exit_2(tmp_path, capsys, monkeypatch):
    """ffmpeg opens its output at the first frame: an error there (a broken pipe, a full disk)
    is reported like the others, not as a traceback."""
    from sheris.sim import render

    def broken(self, image):
        raise BrokenPipeError(32, "Broken pipe")

    monkeypatch.setattr(render.VideoWriter, "add", broken)
    video = tmp_path / "out.mp4"
    assert main(["sim", "--duration", "0.1", "--size", "32", "32", "--video", str(video)]) == 2
    err = capsys.readouterr().err
    assert err == f"sheris sim: error: --video: cannot write: Broken pipe (got {str(video)!r})\n"
