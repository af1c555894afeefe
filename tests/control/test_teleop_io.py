"""Device streams (file format, scripts, player, damaged timestamps), keyboard key handling,
the terminal's legend against its display, and a teleoperation session in simulation whose
input stops: the watchdog holds the robot, nothing is violated."""

import math

import numpy as np
import pytest

from sheris.control import ControllerConfig
from sheris.control.constraints import ConstraintModel
from sheris.teleop import (DeviceSample, KeyboardDevice, StreamPlayer, TeleopConfig,
                           TeleopSession, read_stream, scripted_stream, write_stream)
from sheris.teleop.terminal import run_frame, status_lines

from .plant import aimed


def test_stream_file_round_trip(tmp_path):
    samples = scripted_stream("square", duration=1.0, rate=200.0, radius=0.01)
    path = write_stream(tmp_path / "s.csv", samples)
    back = read_stream(path)
    assert len(back) == len(samples)
    for a, b in zip(samples, back):
        assert a.t == b.t and a.clutch == b.clutch
        assert np.array_equal(a.position_in_device, b.position_in_device)
        assert np.array_equal(a.quaternion_in_device, b.quaternion_in_device)
    assert path.read_text().splitlines()[0] == "# sheris.device-stream/1"


@pytest.mark.parametrize("body,match", [
    ("t,x,y\n0,0,0\n", "expected the header line"),
    ("t,x,y,z,qw,qx,qy,qz,clutch\n0,0,0,0,1,0,0,0\n", r":3: expected 9 values"),
    ("t,x,y,z,qw,qx,qy,qz,clutch\n0,a,0,0,1,0,0,0,0\n", r":3: not a number"),
    ("t,x,y,z,qw,qx,qy,qz,clutch\n1,0,0,0,1,0,0,0,0\n0.5,0,0,0,1,0,0,0,0\n",
     r":4: t must be finite and non-decreasing"),
    ("t,x,y,z,qw,qx,qy,qz,clutch\n0,0,0,0,1,0,0,0,2\n", r":3: clutch must be 0 or 1"),
])
def test_malformed_streams_name_the_line(tmp_path, body, match):
    path = tmp_path / "bad.csv"
    path.write_text("# comment\n" + body)
    with pytest.raises(ValueError, match=match):
        read_stream(path)


def test_nan_values_are_read_as_a_glitch(tmp_path):
    path = tmp_path / "glitch.csv"
    path.write_text("t,x,y,z,qw,qx,qy,qz,clutch\n0,nan,0,0,1,0,0,0,0\n")
    assert np.isnan(read_stream(path)[0].position_in_device[0])


def test_scripted_streams_and_player():
    s = scripted_stream("circle", duration=2.0, rate=1000.0, radius=0.01, gap=(0.5, 0.7))
    t = np.array([x.t for x in s])
    assert not np.any((t > 0.5) & (t < 0.7)) and t[-1] == pytest.approx(2.0)
    p = np.array([x.position_in_device for x in s])
    assert np.allclose(p[0], 0.0)  # starts at rest at the origin
    assert np.allclose(np.linalg.norm(p[:, [0, 2]] + [0.01, 0.0], axis=1), 0.01)
    player = StreamPlayer(s)
    assert [x.t for x in player.due(0.0025)] == [0.0, 0.001, 0.002]
    assert list(player.due(0.0025)) == []
    with pytest.raises(ValueError, match="kind: must be one of"):
        scripted_stream("zigzag")


def test_keyboard_keys():
    k = KeyboardDevice(step=1e-3)
    assert k.handle("d") == "move" and k.handle("d") == "move" and k.handle("w") == "move"
    assert np.allclose(k.position, [0.002, 0.0, -0.001])
    assert k.handle("r") == "move" and k.position[1] == pytest.approx(0.001)
    assert k.handle("+") == "step" and k.step == pytest.approx(2e-3)
    assert k.handle("-") == "step" and k.handle("-") == "step" and k.step == pytest.approx(5e-4)
    assert k.handle("i") == "turn"
    assert np.allclose(k.rotation.as_rotvec(), [np.radians(2.0), 0, 0])
    assert k.handle(" ") == "clutch" and k.sample(1.0).clutch
    assert k.handle("h") == "hold" and k.hold
    assert k.handle("?") == "ignored"
    assert k.handle("x") == "quit" and k.quit
    s = k.sample(2.5)
    assert s.t == 2.5 and np.allclose(s.position_in_device, k.position)
    with pytest.raises(ValueError, match="step"):
        KeyboardDevice(step=1.0)


@pytest.fixture(scope="module")
def session_q0(robot):
    return aimed(robot, np.array([0.0, 0.0, -0.009]))


def test_session_holds_when_the_stream_stops_and_violates_nothing(robot, session_q0):
    session = TeleopSession(robot, q0=session_q0)
    stream = scripted_stream("circle", duration=1.5, rate=1000.0, radius=0.01, period=1.5,
                             gap=(0.6, 0.9))
    player = StreamPlayer(stream)
    model = ConstraintModel(robot, ControllerConfig())
    positions, holding = [], []
    for k in range(1700):
        session.advance(player.due(session.sim.time))
        s = session.sim.state()
        positions.append(s.tip_pose[:3, 3].copy())
        holding.append(session.holding)
        if k % 25 == 0:
            e, _ = robot.rcm_error_vector(s.q)
            c = model.clearances(robot.link_frames(s.q), e)
            assert c.retina >= robot.eye.retina_margin and c.lens >= 0.0 and c.light_pipe >= 0.0
    t = np.arange(1, 1701) * 1e-3
    positions = np.array(positions)
    gap = (t > 0.66) & (t < 0.9)  # 50 ms after the last sample (0.6 s) the watchdog holds
    assert all(np.array(holding)[gap]) and not any(np.array(holding)[(t > 0.2) & (t < 0.59)])
    assert np.ptp(positions[gap], axis=0).max() < 5e-6  # the tip holds still
    assert np.ptp(positions[t < 0.6], axis=0).max() > 1e-4  # and it had been moving
    # trips: the gap, then the end of the stream (1.5 s)
    assert session.mapping.watchdog_trips == 2 and session.max_rcm_error < 20e-6
    assert session.statuses.get("fault", 0) == 0 and session.statuses.get("safe_stop", 0) == 0


def test_terminal_frame_logic_without_a_terminal(robot, session_q0):
    session = TeleopSession(robot, q0=session_q0)
    device = KeyboardDevice(step=2e-3)
    p0 = session.sim.state().tip_pose[:3, 3].copy()
    run_frame(session, device, [])  # engage at rest
    for _ in range(10):
        run_frame(session, device, ["d"])  # +2 mm of stylus per frame along x_D
    for _ in range(60):
        run_frame(session, device, [])
    moved = session.sim.state().tip_pose[:3, 3] - p0
    # 20 mm of stylus -> 2 mm of tip along E's x (slewed at 3 mm/s, then settled)
    assert moved[0] == pytest.approx(2e-3, abs=1e-4) and abs(moved[1]) < 1e-4
    run_frame(session, device, ["h"])
    assert session.holding and "HOLD" in status_lines(session, device)[0]
    assert any("force feedback" in line for line in status_lines(session, device))


def test_a_bad_timestamp_never_stalls_the_player():
    """One NaN time used to stop due() for good; now bad and out-of-order times are skipped,
    counted, and every other sample is delivered in time."""
    good = scripted_stream("still", duration=0.1, rate=1000.0)
    damaged = list(good)
    damaged.insert(20, DeviceSample.at(float("nan"), [0, 0, 0]))
    damaged.insert(40, DeviceSample.at(float("inf"), [0, 0, 0]))
    damaged.insert(60, DeviceSample.at(1e6, [0, 0, 0]))  # a jump ahead, then back
    damaged.insert(80, DeviceSample.at(0.01, [0, 0, 0]))  # back in time
    player = StreamPlayer(damaged)
    got = []
    for k in range(101):
        due = list(player.due(k * 1e-3))
        assert all(s.t <= k * 1e-3 + 1e-12 for s in due)
        got += due
    assert [s.t for s in got] == [s.t for s in good] and player.exhausted
    assert player.counters() == {"delivered": 101, "rejected_non_finite": 2,
                                 "rejected_out_of_order": 2}
    assert player.rejected == 4 and player.end_time == pytest.approx(0.1)
    with pytest.raises(ValueError, match="time_offset"):
        StreamPlayer(good, time_offset=float("nan"))


def test_the_session_shows_the_players_rejections(robot, session_q0):
    stream = scripted_stream("still", duration=0.05, rate=1000.0)
    stream.insert(10, DeviceSample.at(float("nan"), [0, 0, 0]))
    session = TeleopSession(robot, q0=session_q0)
    player = StreamPlayer(stream)
    for _ in range(60):
        session.play(player)
    s = session.status()
    assert s["stream"]["rejected_non_finite"] == 1 and s["stream"]["delivered"] == 51
    assert s["accepted"] == 51 and s["exceptions"] == 0 and s["message"] == ""


def test_the_key_legend_names_the_axes_the_screen_shows(robot, session_q0):
    """Each move key in the legend moves the displayed tip coordinate it names, that way; each
    turn key turns the displayed direction (after a tilt, for the turn about the view axis)."""
    from sheris.teleop.terminal import direction_angles, key_effects, legend

    config = TeleopConfig()
    effects = key_effects(config)
    assert effects == {"a": "-x", "d": "+x", "w": "+y", "s": "-y", "r": "+z", "f": "-z",
                       "j": "about +z", "l": "about -z", "i": "about +x", "k": "about -x"}
    text = " ".join(legend(config))
    assert "a/d -x/+x" in text and "w/s +y/-y" in text and "r/f +z/-z" in text
    assert "j/l about +z/-z" in text and "i/k about +x/-x" in text

    def shown(session, device):
        lines = status_lines(session, device)
        p = [float(v) for v in lines[1].split(":")[1].split("RCM")[0].split()[1::2]]
        d = [float(v) for v in lines[2].split(":")[1].split("tilt")[0].split()[1::2]]
        return np.array(p), np.array(d)

    session = TeleopSession(robot, q0=session_q0)
    device = KeyboardDevice(step=2e-3)
    run_frame(session, device, [])
    for key in "adwsrf":
        p0, _ = shown(session, device)
        for _ in range(3):
            run_frame(session, device, [key])
        for _ in range(8):
            run_frame(session, device, [])
        moved = shown(session, device)[0] - p0
        axis, sign = "xyz".index(effects[key][1]), 1.0 if effects[key][0] == "+" else -1.0
        assert sign * moved[axis] > 0.1 and abs(moved[axis]) > 3 * np.delete(
            np.abs(moved), axis).max(), (key, moved)
    _, d0 = shown(session, device)
    for _ in range(5):
        run_frame(session, device, ["i"])  # 10 deg of stylus tilt about +x_E
    for _ in range(20):
        run_frame(session, device, [])
    _, d1 = shown(session, device)
    # a turn about +x takes a direction along -z toward +y
    assert d1[1] - d0[1] > 0.05
    tilt1, azimuth1 = direction_angles(d1)
    for _ in range(10):
        run_frame(session, device, ["j"])  # 20 deg about +z_E: the azimuth turns
    for _ in range(25):
        run_frame(session, device, [])
    _, d2 = shown(session, device)
    tilt2, azimuth2 = direction_angles(d2)
    assert math.degrees(azimuth2 - azimuth1) > 5.0 and abs(tilt2 - tilt1) < 0.05
    assert "tip direction in eye" in status_lines(session, device)[2]
