"""``--view`` on the commands and ``sheris view RUN``: the address printed (standard error, so
``--json`` stays parseable), bad values refused in one line before any work, the gizmo source
holding without a browser, the replay's slider, ``sheris serve --view`` serving a page."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import time

import numpy as np
import pytest

from sheris.cli.main import main

from view_client import Client, wait_for


@pytest.fixture(scope="module")
def recording(tmp_path_factory, robot):
    from sheris.sim import Simulation
    from sheris.sim.scripted import start_configuration

    sim = Simulation(robot)
    sim.reset(start_configuration(robot))
    rec = sim.run(0.05)
    return rec, rec.save(tmp_path_factory.mktemp("runs") / "run.npz")


def test_view_run_replays_a_recording(recording, capsys):
    assert main(["view", str(recording[1]), "--view", "127.0.0.1:0", "--duration", "0.3",
                 "--json"]) == 0
    out = capsys.readouterr()
    assert re.search(r"view: http://127\.0\.0\.1:\d+ ", out.err)
    summary = json.loads(out.out)
    assert summary["samples"] == len(recording[0]) and summary["url"] in out.err
    assert recording[0].t[0] <= summary["time_shown"] <= recording[0].t[-1]


def test_view_run_replays_an_mcap_log(recording, robot, tmp_path, capsys):
    from sheris.logs import write_recording

    log = write_recording(tmp_path / "run.mcap", robot, recording[0])
    assert main(["view", str(log), "--view", "127.0.0.1:0", "--duration", "0.3", "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["samples"] == len(recording[0])
    damaged = tmp_path / "damaged.mcap"
    damaged.write_bytes(log.read_bytes()[:100])
    assert main(["view", str(damaged), "--view", "127.0.0.1:0", "--duration", "0.1"]) == 2
    assert "RUN: not a readable log" in capsys.readouterr().err


def _exit_code(argv) -> int:
    try:
        return main(argv)
    except SystemExit as exc:  # argparse's own errors (a --view value it cannot read)
        return exc.code


@pytest.mark.parametrize("argv, message", [
    (["view", "missing.npz", "--view", "127.0.0.1:0"], "RUN: not a readable recording"),
    (["view", "RUN", "--view", "127.0.0.1:x"], "argument --view: the port must be"),
    (["sim", "--view", "70000"], "argument --view: the port must be"),
    (["teleop", "--view", ":80"], "argument --view: empty host"),
    (["serve", "--driver", "--view", "0"], "--view: not with --driver"),
    (["sim", "--duration", "0.1", "--view", "10.255.255.1:0"], "--view: cannot listen on"),
    (["teleop", "--duration", "0.1", "--view", "no-such-host.invalid:0"],
     "--view: cannot listen on"),
])
def test_bad_values_are_one_line_errors(argv, message, capsys):
    assert _exit_code(argv) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err


def test_replay_slider_and_play(recording, robot):
    from sheris.view.replay import Replay
    from sheris.view.server import LiveView

    rec = recording[0]
    view = LiveView(robot, "127.0.0.1", 0)
    try:
        replay = Replay(view, rec, playing=False)
        t = float(rec.t[len(rec) // 2])
        replay.slider.value = t
        i = replay.tick()
        assert rec.t[i] <= t < (rec.t[i + 1] if i + 1 < len(rec) else np.inf)
        assert view._frame.t == rec.t[i] and np.array_equal(view._frame.q, rec.q[i])
        assert len(view._trail) == i + 1
        replay.slider.value = float(rec.t[0])
        replay.play.value = True
        replay._wall -= 0.01  # 10 ms of wall time since the last tick (no sleep: no flake)
        j = replay.tick()
        assert rec.t[0] + 0.01 <= rec.t[j] + 1e-3 and j < len(rec) - 1  # playing moves on
        with pytest.raises(ValueError, match="speed"):
            Replay(view, rec, speed=0.0)
    finally:
        view.stop()


def test_sim_view_keeps_json_clean(capsys):
    assert main(["sim", "--duration", "0.2", "--json", "--view", "127.0.0.1:0"]) == 0
    out = capsys.readouterr()
    assert json.loads(out.out)["duration"] == pytest.approx(0.2)
    assert "view: http://127.0.0.1:" in out.err


def test_teleop_from_the_gizmo_holds_without_a_browser(capsys):
    """The gizmo is the source; nobody opened the page, so nothing drives the robot: every
    cycle holds, none is a watchdog trip (there never was input)."""
    assert main(["teleop", "--duration", "0.2", "--json", "--view", "127.0.0.1:0"]) == 0
    out = capsys.readouterr()
    summary = json.loads(out.out)
    assert summary["cycles"] == 200 and summary["hold_cycles"] == 200
    assert summary["samples_accepted"] == 0 and "press Enable" in out.err


@pytest.mark.slow  # a DDS server in a subprocess: seconds to start on a loaded machine
def test_serve_with_a_view_serves_the_page():
    import random

    env = dict(os.environ, ROS_DOMAIN_ID=str(random.randint(1, 101)))
    env.pop("CYCLONEDDS_URI", None)
    proc = subprocess.Popen([sys.executable, "-m", "sheris.cli.main", "serve", "--duration",
                             "5", "--force-rate", "100", "--view", "127.0.0.1:0"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    client = None
    try:
        line = proc.stderr.readline()
        port = int(re.search(r"view: http://127\.0\.0\.1:(\d+)", line).group(1))
        client = Client(port)
        wait_for(lambda: client.received > 0, what="the scene")
        # the loop runs from "ready" on (its publisher process may take seconds to start on a
        # loaded host; before the first cycle there is nothing new to draw)
        assert "ready" in proc.stdout.readline()
        seen = client.received
        time.sleep(1.0)
        assert client.received > seen  # frames keep coming from the node's snapshots
        client.close()
        client = None
        out, err = proc.communicate(timeout=30)
        assert proc.returncode == 0 and "stopped cleanly" in out, err
    finally:
        if client is not None:
            client.close()
        if proc.poll() is None:
            proc.kill()
            proc.wait()
