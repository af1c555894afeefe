"""Long commands: a duration whose recording would not fit is refused up front with the
estimated size; Ctrl-C (SIGINT to a real process) stops with a summary, exit 130, no
traceback; ``evaluate`` interrupted between trajectories reports the finished ones."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time

import pytest

from sheris.cli import longrun
from sheris.cli.main import INTERRUPTED, main


def test_an_unbounded_duration_is_refused_with_the_estimate(cli_error, tmp_path):
    err = cli_error("sim", "--duration", "1e9")
    assert "--duration: the recording of 1e+09 s (1e+12 samples at 1000 Hz) would need about" \
           in err and "PB of memory" in err and "give at most" in err
    err = cli_error("teleop", "--script", "still", "--duration", "1e7", "--record",
                    str(tmp_path / "r.npz"))
    assert "--duration: the recording of 1e+07 s" in err
    assert not (tmp_path / "r.npz").exists()


def test_the_memory_cap_is_the_available_memory(monkeypatch):
    per = longrun.RECORDING_BYTES_PER_SAMPLE
    available = 2 * per * 1001  # room for 1000 samples after the 50% margin, plus the first
    longrun.check_recording_fits("--duration", 1.0, 1000.0, available=available)
    with pytest.raises(ValueError, match=r"give at most 1 s \(got 1\.01\)"):
        longrun.check_recording_fits("--duration", 1.01, 1000.0, available=available)
    assert longrun.available_memory() > 0


_PEAK = """
import sys, tracemalloc
from sheris.cli.main import main
tracemalloc.start()  # numpy reports its buffers to it: the peak of the arrays, deterministic
assert main(["sim", "--duration", sys.argv[1], "--json", "--record", sys.argv[2]]) == 0
print(tracemalloc.get_traced_memory()[1])
"""


def _peak_bytes(duration: float, record) -> float:
    """The peak of the memory (bytes) a ``sheris sim --record`` run allocates, in a fresh
    process."""
    out = subprocess.run([sys.executable, "-c", _PEAK, str(duration), str(record)],
                         capture_output=True, text=True, check=True, timeout=600).stdout
    return float(out.strip().splitlines()[-1])


def test_the_per_sample_estimate_bounds_the_real_peak(tmp_path):
    """Runs of 2 s and 8 s: the peak memory per extra sample (the slope: the fixed costs drop
    out) stays below the estimate the cap uses, and not far below it (an honest bound)."""
    short, long = _peak_bytes(2.0, tmp_path / "a.npz"), _peak_bytes(8.0, tmp_path / "b.npz")
    per_sample = (long - short) / 6000.0
    assert 0.5 * longrun.RECORDING_BYTES_PER_SAMPLE < per_sample \
        < longrun.RECORDING_BYTES_PER_SAMPLE, per_sample


def _interrupt(argv, tmp_path, started, after: float = 1.0):
    """Run ``sheris ARGV`` in a subprocess (in ``tmp_path``), send it SIGINT ``after`` s once
    the file ``started`` exists (the run is under way); (exit code, stdout, stderr)."""
    proc = subprocess.Popen([sys.executable, "-m", "sheris.cli.main", *argv], cwd=tmp_path,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    try:
        deadline = time.monotonic() + 180
        while not (tmp_path / started).exists() and proc.poll() is None:
            assert time.monotonic() < deadline, "the run never started"
            time.sleep(0.05)
        assert proc.poll() is None, proc.communicate()
        time.sleep(after)
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    return proc.returncode, out, err


def test_ctrl_c_stops_sim_with_a_summary(tmp_path):
    """Paced to the wall clock, with frames written as it goes (they tell the test that the
    run is under way)."""
    code, out, err = _interrupt(["sim", "--duration", "60", "--realtime", "--json", "--record",
                                 "run.npz", "--frames", "frames", "--fps", "5", "--size", "32",
                                 "32"], tmp_path, "frames/frame_00002.png")
    assert code == INTERRUPTED, err
    assert "Traceback" not in err and "KeyboardInterrupt" not in err
    summary = json.loads(out)
    assert summary["interrupted"] and summary["duration_requested"] == 60.0
    assert 0.3 < summary["duration"] < 60.0 and summary["tip_error_max"] < 1e-4
    from sheris.sim import Recording

    rec = Recording.load(tmp_path / "run.npz")  # what was done is saved, readable
    assert len(rec) == summary["samples"] and rec.duration == pytest.approx(summary["duration"])


def test_ctrl_c_stops_teleop_with_a_summary(tmp_path):
    """The scripted stream is written before the session starts: once it exists, the run is
    under way (teleoperation simulates slower than real time, so 1000 s do not end first)."""
    code, out, err = _interrupt(["teleop", "--script", "circle", "--duration", "1000",
                                 "--write-stream", "s.csv", "--record", "t.npz"], tmp_path,
                                "s.csv", after=2.0)
    assert code == INTERRUPTED, err
    assert "Traceback" not in err and "KeyboardInterrupt" not in err
    assert "interrupted, of 1000" in out and "teleoperation" in out
    from sheris.sim import Recording

    assert len(Recording.load(tmp_path / "t.npz")) > 1


def test_ctrl_c_between_evaluate_trajectories(monkeypatch, tmp_path, capsys):
    """Interrupted in its second trajectory: the first one's row and saved run, no report."""
    import sheris.evaluation as evaluation
    import sheris.trajectories as trajectories

    from control.short_run import short_trajectory

    real = evaluation.run_trajectory
    calls = []

    def run(robot, trajectory, *a, **kw):
        calls.append(trajectory.name)
        if len(calls) == 2:
            raise KeyboardInterrupt
        return real(robot, short_trajectory(robot), *a, settle=0.1, **kw)

    monkeypatch.setattr(trajectories, "build", lambda robot, name, **kw: short_trajectory(robot))
    monkeypatch.setattr(evaluation, "run_trajectory", run)
    report = tmp_path / "r.html"
    code = main(["evaluate", "--trajectories", "circle", "spiral", "--save-runs",
                 str(tmp_path / "runs"), "-o", str(report)])
    out, err = capsys.readouterr()
    assert code == INTERRUPTED and "Traceback" not in err
    assert "interrupted after" in err and "1 of 2 trajectories done (circle)" in err
    assert "no report written" in err and not report.exists()
    assert "tip RMS" in out
    assert [p.name for p in (tmp_path / "runs").iterdir()] == ["circle.npz"]


def test_ctrl_c_anywhere_else_is_one_line(monkeypatch, capsys):
    import sheris.cli.kinematics as kinematics

    def interrupted(args):
        raise KeyboardInterrupt

    monkeypatch.setattr(kinematics, "cmd_info", interrupted)
    assert main(["info"]) == INTERRUPTED
    assert capsys.readouterr().err == "\nsheris info: interrupted\n"
