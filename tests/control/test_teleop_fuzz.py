"""Teleoperation under damaged input: seeded fuzzing of device streams through the session and
the real simulation (no exception, the watchdog holds within one cycle, commands within the
joint limits), property-based sample sequences on the mapping alone, the regression of the
read-only tip pose, and the control loop's safe stop for a cycle that raises."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from sheris.control import Controller, ControllerConfig
from sheris.control.modes import ControlLoop, HoldMode, TeleopMode
from sheris.evaluation.runfile import ControlLog
from sheris.teleop import (DeviceSample, TeleopConfig, TeleopMapping, TeleopSession,
                           adversarial_stream)
from sheris.teleop.fuzz import EVENTS, adversarial_events, run_stream

from .plant import KinematicPlant, aimed

STREAMS = 64
DURATION = 0.4  # s of stream per session (each has 4 to 7 events)
TAIL = 0.06  # s played after the stream's end: past the watchdog
SEED = 20261217


@pytest.fixture(scope="module")
def q0(robot):
    return aimed(robot, np.array([0.0, 0.0, -0.009]))


def _readonly_pose(robot, p_eye=(0.001, 0.002, -0.008)):
    T = np.eye(4)
    T[:3, :3] = np.diag([1.0, -1.0, -1.0])  # the tip points along -z of the eye
    T[:3, 3] = robot.eye.centre_in_base + np.asarray(p_eye)
    T.setflags(write=False)  # as a simulation's state hands it out
    return T


def _turning(t, rate, axis=(1.0, 0.0, 0.0)):
    return Rotation.from_rotvec(np.asarray(axis) * rate * t).as_quat(scalar_first=True)


# ---- the crash and its cause ---------------------------------------------------------------
def test_a_fast_turn_at_the_start_with_a_read_only_pose_does_not_crash(robot):
    """The first target's direction came from the (read-only) pose; slewing it toward a
    stylus that had turned since the first sample (a device reporting at 4 kHz, 4 samples a
    cycle) raised "buffer source array is read-only"."""
    m = TeleopMapping(TeleopConfig(), robot.eye)
    pose = _readonly_pose(robot)
    directions = []
    for k in range(200):
        t = k * 1e-3
        for i in range(4):
            ts = t - 0.75e-3 + i * 0.25e-3
            m.update(DeviceSample.at(ts, [0, 0, 0], _turning(ts + 0.75e-3, 20.0)))  # 20 rad/s
        directions.append(m.target(t, pose).direction_in_eye)
    d = np.array(directions)
    step = np.degrees(np.arccos(np.clip(np.sum(d[1:] * d[:-1], axis=1), -1, 1)))
    assert step.max() <= math.degrees(0.5e-3) * (1 + 1e-6)  # slewed at 0.5 rad/s
    assert np.allclose(np.linalg.norm(d, axis=1), 1.0) and step.sum() > 5.0


def test_a_dropout_past_the_watchdog_with_a_turned_stylus_reanchors_without_a_jump(robot):
    m = TeleopMapping(TeleopConfig(), robot.eye)
    pose = _readonly_pose(robot)
    out = {}
    turned = Rotation.from_rotvec([0.0, 0.0, math.radians(70.0)]).as_quat(scalar_first=True)
    for k in range(500):
        t = k * 1e-3
        if k < 100:
            m.update(DeviceSample.at(t, [0, 0, 0]))
        elif k >= 250:  # back after 150 ms, turned by 70 degrees; still, then turning on
            m.update(DeviceSample.at(t, [0, 0, 0], (Rotation.from_quat(
                turned, scalar_first=True) * Rotation.from_rotvec(
                [0.0, 2.0 * max(t - 0.4, 0.0), 0.0])).as_quat(scalar_first=True)))
        out[k] = m.target(t, pose)
    assert out[160] is None and m.watchdog_trips == 1
    start = pose[:3, 2]
    # re-anchored at the stylus as it came back (the tremor filters start again there): the 70
    # degrees it turned meanwhile do nothing
    for k in range(250, 400):
        assert np.allclose(out[k].direction_in_eye, start, atol=1e-12), k
    # and the turn after that is followed (0.2 rad of stylus over 0.1 s, slewed)
    assert math.degrees(math.acos(out[499].direction_in_eye @ start)) > 1.0


def test_bad_and_malformed_samples_are_rejected_by_reason(robot):
    m = TeleopMapping(TeleopConfig(), robot.eye)
    pose = _readonly_pose(robot)
    assert m.update(DeviceSample.at(0.0, [0, 0, 0]))
    m.target(0.0, pose)
    bad = [DeviceSample.at(0.001, [np.inf, 0, 0]), DeviceSample.at(0.001, [5.0, 0, 0]),
           DeviceSample.at(0.001, [0, 0, 0], [0, 0, 0, 0]), DeviceSample.at(-1.0, [0, 0, 0]),
           DeviceSample.at(1e6, [0, 0, 0]), DeviceSample(0.001, "x", None),
           DeviceSample(True, np.zeros(3), np.array([1.0, 0, 0, 0]))]
    assert not any(m.update(s) for s in bad)
    assert m.rejections == {"not_finite": 1, "out_of_reach": 1, "bad_quaternion": 1,
                            "backwards": 1, "future": 1, "malformed": 2}
    assert m.rejected == 7 and m.accepted == 1 and m.last_sample_time == 0.0
    assert m.target(0.051, pose) is None  # the sample from the future fed no watchdog


# ---- property-based: any sample sequence, the mapping alone ---------------------------------
_number = st.one_of(st.floats(allow_nan=True, allow_infinity=True, width=64),
                    st.floats(-0.2, 0.2))
_sample = st.builds(
    lambda dt, p, q, clutch: (dt, p, q, clutch),
    st.one_of(st.floats(-0.1, 0.3), st.just(math.nan), st.just(0.0)),
    st.lists(_number, min_size=3, max_size=3),
    st.one_of(st.lists(st.floats(-1.0, 1.0), min_size=4, max_size=4),
              st.lists(_number, min_size=4, max_size=4)),
    st.booleans())


@settings(max_examples=150, deadline=None)
@given(st.lists(_sample, min_size=1, max_size=60))
def test_no_sample_sequence_makes_the_mapping_raise_or_miss_its_watchdog(robot, samples):
    m = TeleopMapping(TeleopConfig(), robot.eye)
    pose = _readonly_pose(robot)
    t_sample = 0.0
    for k, (dt, p, q, clutch) in enumerate(samples):
        now = k * 5e-3
        t_sample = t_sample + dt if math.isfinite(dt) else dt
        m.update(DeviceSample.at(t_sample if math.isfinite(t_sample) else math.nan, p, q,
                                 clutch))
        if not math.isfinite(t_sample):
            t_sample = now
        target = m.target(now, pose)
        last = m.last_sample_time
        if last is None or now - last > m.config.watchdog_timeout:
            assert target is None and m.holding
        else:
            assert target is not None and last <= now + m.config.watchdog_timeout
            assert np.all(np.isfinite(target.position_in_eye))
            assert abs(np.linalg.norm(target.direction_in_eye) - 1.0) < 1e-9
    assert m.accepted + m.rejected == len(samples)


# ---- fuzzing the closed loop -----------------------------------------------------------------
def _stream(seed: int):
    rng = np.random.default_rng([SEED, seed])
    events = adversarial_events(rng, DURATION)
    events += adversarial_events(rng, DURATION, kinds=(EVENTS[seed % len(EVENTS)],), count=1)
    return adversarial_stream(rng, DURATION, 1000.0, sorted(events, key=lambda e: e.t0)), events


def test_adversarial_streams_are_reproducible_and_damaged():
    a, events = _stream(3)
    b, _ = _stream(3)
    assert len(a) == len(b) and all(
        x.t == y.t or (math.isnan(x.t) and math.isnan(y.t)) for x, y in zip(a, b))
    kinds = set()
    for seed in range(len(EVENTS)):
        kinds |= {e.kind for e in _stream(seed)[1]}
    assert kinds == set(EVENTS)
    with pytest.raises(ValueError, match="kinds: expected some of"):
        adversarial_events(np.random.default_rng(0), 1.0, kinds=("earthquake",))
    with pytest.raises(ValueError, match="duration: expected a number > 0"):
        adversarial_stream(np.random.default_rng(0), -1.0)


def test_fuzzed_streams_never_crash_the_session_and_hold_within_a_cycle(robot, q0):
    """64 seeded adversarial streams (every event kind in at least six of them), each played
    through a fresh session on the simulation, to 60 ms past its end."""
    totals = dict(streams=0, cycles=0, escaped=0, caught=0, late=0, speed=0, rejected=0,
                  trips=0, holding=0)
    failures = []
    for seed in range(STREAMS):
        samples, events = _stream(seed)
        r = run_stream(TeleopSession(robot, q0=q0), samples, DURATION + TAIL)
        totals["streams"] += 1
        for key, value in (("cycles", r.cycles), ("escaped", r.escaped), ("caught", r.caught),
                           ("late", r.max_hold_latency), ("speed", r.speed_violations),
                           ("rejected", r.rejected), ("trips", r.watchdog_trips),
                           ("holding", r.hold_cycles)):
            totals[key] = totals[key] + value if key != "late" else max(totals[key], value)
        if r.escaped or r.caught or r.max_hold_latency > 1 or r.speed_violations \
                or r.statuses.get("fault"):
            failures.append((seed, [e.kind for e in events], r))
    print("\nfuzz:", totals)
    assert not failures, failures[:3]
    assert totals["cycles"] == STREAMS * round((DURATION + TAIL) * 1000)
    assert totals["trips"] >= STREAMS and totals["rejected"] > 0  # the damage was there


# ---- the control loop: an exception in a cycle is a safe stop -----------------------------------
class _FlakyMode:
    """A hold mode that raises on chosen cycles."""

    name = "flaky"

    def __init__(self, eye, bad_cycles):
        self._hold = HoldMode(eye)
        self._bad = set(bad_cycles)
        self.calls = 0

    def target(self, t, tip_pose_in_base):
        self.calls += 1
        if self.calls - 1 in self._bad:
            raise RuntimeError("boom")
        return self._hold.target(t, tip_pose_in_base)


def test_an_exception_in_the_mode_or_the_controller_is_a_safe_stop_and_the_loop_goes_on(
        robot, q0, monkeypatch):
    controller = Controller(robot, ControllerConfig())
    loop = ControlLoop(controller, _FlakyMode(robot.eye, {3, 4}))
    plant = KinematicPlant(robot, q0)
    statuses, messages = [], []
    step = controller.step

    def flaky_step(data, q, target):
        if len(statuses) == 7:
            raise FloatingPointError("solver blew up")
        return step(data, q, target)

    monkeypatch.setattr(controller, "step", flaky_step)
    for _ in range(10):
        qd = loop(plant.state())
        statuses.append(loop.last.status)
        messages.append(loop.last.message)
        if loop.last.status == "safe_stop":
            assert np.array_equal(qd, np.zeros(7))
            lo, hi = controller.velocity_bounds(plant.q)
            assert np.all(lo <= qd) and np.all(qd <= hi)  # zero is in the box here
            assert all(map(math.isfinite, loop.last.clearances))  # still measured
        plant.step(qd)
    assert [i for i, s in enumerate(statuses) if s != "ok"] == [3, 4, 7]
    assert messages[3] == "exception in mode flaky: RuntimeError: boom"
    assert messages[7] == "exception in controller: FloatingPointError: solver blew up"
    assert loop.exceptions == 3 and loop.last_exception.startswith("controller")
    assert loop.data.fault == ""  # nothing latched: the next cycle is normal again
    log = ControlLog.from_loop(loop)  # the evaluation still reads the log
    assert len(log) == 10 and list(log.status[[3, 4, 7]]) == ["safe_stop"] * 3


class _BrokenMapping:
    def __init__(self):
        self.disengaged = 0

    def target(self, t, pose):
        raise ValueError("buffer source array is read-only")

    def disengage(self):
        self.disengaged += 1


def test_teleop_mode_disengages_a_mapping_that_raises(robot, q0):
    mapping = _BrokenMapping()
    mode = TeleopMode(mapping, robot.eye)
    loop = ControlLoop(Controller(robot, ControllerConfig()), mode)
    plant = KinematicPlant(robot, q0)
    for _ in range(3):
        plant.step(loop(plant.state()))
    assert loop.last.status == "safe_stop" and "read-only" in loop.last.message
    assert mapping.disengaged == 3 and mode.holding
    assert np.allclose(plant.q, q0)  # stopped


def test_a_state_that_is_not_finite_is_a_safe_stop_too(robot, q0):
    loop = ControlLoop(Controller(robot, ControllerConfig()), HoldMode(robot.eye))
    plant = KinematicPlant(robot, q0)
    loop(plant.state())
    bad = plant.state()
    bad.q[2] = np.nan
    qd = loop(bad)
    assert np.array_equal(qd, np.zeros(7)) and loop.last.status == "safe_stop"
    assert "controller: ValueError: q: expected 7 finite numbers" in loop.last.message
    assert loop(plant.state()).shape == (7,) and loop.last.status == "ok"


def test_sheris_teleop_plays_a_damaged_stream_file_to_its_end(tmp_path, capsys):
    """The command crashed on such a file (a dropout with a turned stylus, a fast turn at the
    start); the file format keeps its times in order, so only the contents are damaged."""
    from sheris.cli.main import main
    from sheris.teleop import write_stream

    rng = np.random.default_rng([SEED, 99])
    events = adversarial_events(rng, 0.5, kinds=("fast_turn_start", "dropout_turn", "nan",
                                                  "spike", "bad_quaternion", "clutch_storm"))
    samples = [s for s in adversarial_stream(rng, 0.5, 1000.0, events) if math.isfinite(s.t)]
    path = write_stream(tmp_path / "damaged.csv", samples)
    assert main(["teleop", "--stream", str(path)]) == 0
    out = capsys.readouterr().out
    assert "cycle exceptions (safe stops)" in out and "fault" not in out
    assert [line.split()[-2] for line in out.splitlines() if "cycle exceptions" in line] == ["0"]
