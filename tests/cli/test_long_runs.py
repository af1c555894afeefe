"""Long commands: a duration whose recording would not fit is refused up front with the
estimated size; Ctrl-C (SIGINT to a real process) stops with a summary, exit 130, no
traceback; ``evaluate`` interrupted between trajectories reports the finished ones."""

from __future__ import annotations

import json
import os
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


def test_the_per_sample_estimate_bounds_the_real_peak(tmp_path):
    """A real run of 20 s (20001 samples) in a fresh process: the peak resident memory it adds
    stays below the estimate the cap uses."""
    code = f"""
import resource, sys
from sheris.cli.main import main
base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
import sheris.sim, sheris.sim.scripted, mujoco  # noqa: the imports are not the recording
from sheris import Robot
from sheris.sim import Simulation
Simulation(Robot.reference())
base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
assert main(["sim", "--duration", "20", "--json", "--record", {str(tmp_path / "r.npz")!r}]) == 0
print((resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - base) * 1024)
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, timeout=300).stdout
    peak = float(out.strip().splitlines()[-1])
    assert peak < longrun.recording_bytes(20.0, 1000.0), peak


def _interrupt(argv, tmp_path, wait_for: str, after: float = 1.5):
    """Run ``sheris ARGV`` in a subprocess, send SIGINT ``after`` s after it prints
    ``wait_for`` on stderr; (exit code, stdout, stderr)."""
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    proc = subprocess.Popen([sys.executable, "-m", "sheris.cli.main", *argv], cwd=tmp_path,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    try:
        seen = []
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline:
            line = proc.stderr.readline()
            if not line:
                break
            seen.append(line)
            if wait_for in line:
                break
        assert any(wait_for in s for s in seen), "".join(seen)
        time.sleep(after)
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    return proc.returncode, out, "".join(seen) + err


def test_ctrl_c_stops_sim_with_a_summary(tmp_path):
    code, out, err = _interrupt(["sim", "--duration", "60", "--realtime", "--json", "--record",
                                 "run.npz"], tmp_path, "sheris sim: simulating")
    assert code == INTERRUPTED, err
    assert "Traceback" not in err and "KeyboardInterrupt" not in err
    summary = json.loads(out)
    assert summary["interrupted"] and summary["duration_requested"] == 60.0
    assert 0.2 < summary["duration"] < 60.0 and summary["tip_error_max"] < 1e-4
    from sheris.sim import Recording

    rec = Recording.load(tmp_path / "run.npz")  # what was done is saved, readable
    assert len(rec) == summary["samples"] and rec.duration == pytest.approx(summary["duration"])


def test_ctrl_c_stops_teleop_with_a_summary(tmp_path):
    code, out, err = _interrupt(["teleop", "--script", "circle", "--duration", "1e5",
                                 "--record", "t.npz"], tmp_path, "sheris teleop: simulating",
                                after=2.0)
    assert code == INTERRUPTED, err
    assert "Traceback" not in err and "KeyboardInterrupt" not in err
    assert "interrupted, of 100000" in out and "teleoperation" in out
    assert (tmp_path / "t.npz").exists()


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
