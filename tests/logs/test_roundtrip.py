"""A log read back (``sheris.logs.read_recording``) is the recording it was written from, bit
for bit (times to the ns); random recordings (hypothesis) included; a file that is not a
sheris log, damaged or truncated anywhere (fuzzed with a fixed seed), gets one clear error."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from sheris.logs import read_recording, write_recording
from sheris.sim.recording import CHANNELS, Recording, UnreadableFile

pytest.importorskip("rosbags")
from rosbags.highlevel import AnyReader  # noqa: E402


def assert_same(back: Recording, rec: Recording) -> None:
    np.testing.assert_allclose(back.t, rec.t, rtol=0, atol=1e-9 / 2 + 1e-15)  # ns rounding
    for name in CHANNELS:
        if name != "t":
            np.testing.assert_array_equal(getattr(back, name), getattr(rec, name), err_msg=name)
    assert back.meta == rec.meta


def test_the_recording_reads_back_bit_for_bit(log_file, recording):
    assert_same(read_recording(log_file), recording)


@st.composite
def recordings(draw, robot):
    """Random recordings: joints anywhere in (and a little beyond) the limits, so that some
    force estimates are invalid, random poses, forces, shifts and eye rotations."""
    n = draw(st.integers(1, 40))
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    span = robot.upper - robot.lower
    q = rng.uniform(robot.lower - 0.05 * span, robot.upper + 0.05 * span, (n, 7))
    pose = np.tile(np.eye(4), (n, 1, 1))
    pose[:, :3, :3] = Rotation.random(n, random_state=seed).as_matrix()
    pose[:, :3, 3] = rng.normal(0, 0.05, (n, 3))
    start = draw(st.floats(0.0, 1e4))
    dt = draw(st.sampled_from([1e-3, 2e-3, 0.01]))
    return Recording(
        t=start + dt * np.arange(n), q=q, qd=rng.normal(0, 0.01, (n, 7)),
        q_cmd=rng.normal(0, 0.01, (n, 7)), tip_pose=pose, rcm_error=rng.uniform(0, 1e-4, n),
        tip_force_in_base=rng.normal(0, 0.01, (n, 3)),
        sclera_force_in_base=rng.normal(0, 0.05, (n, 3)), fbg=rng.normal(0, 1e-11, (n, 9)),
        eye_rotation=rng.normal(0, 0.05, (n, 3)), meta={"seed": seed, "note": "ünïcode"})


@settings(max_examples=12, deadline=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_random_recordings_read_back_exactly(robot, tmp_path, data):
    rec = data.draw(recordings(robot))
    path = write_recording(tmp_path / "random.mcap", robot, rec)
    assert_same(read_recording(path), rec)
    # and rosbags reads it: measured_cf stamped 0 exactly where the estimate is not valid
    with AnyReader([path]) as reader:
        conns = [c for c in reader.connections if c.topic == "/SHER/measured_cf"]
        stamps = [reader.deserialize(raw, c.msgtype).header.stamp
                  for c, _, raw in reader.messages(connections=conns)]
    from sheris.force import ForceEstimator

    est = ForceEstimator.from_robot(robot).estimate(rec.fbg, rec.q)
    valid = np.all(np.isfinite(est.tip_force_in_tip), axis=1) & np.all(
        np.isfinite(est.sclera_force_in_base), axis=1)
    ns = np.rint(rec.t * 1e9).astype(np.int64)
    got = np.array([s.sec * 10**9 + s.nanosec for s in stamps])
    np.testing.assert_array_equal(got, np.where(valid, ns, 0))


def test_an_empty_recording_is_refused(robot, recording, tmp_path):
    empty = dataclasses.replace(recording, **{name: getattr(recording, name)[:0]
                                              for name in CHANNELS})
    with pytest.raises(ValueError, match="recording: expected at least one sample"):
        write_recording(tmp_path / "empty.mcap", robot, empty)


def test_an_unwritable_path_is_one_clear_error(robot, recording, tmp_path):
    with pytest.raises(ValueError, match=r"--mcap: cannot write: .*missing/x.mcap"):
        write_recording(tmp_path / "missing" / "x.mcap", robot, recording, option="--mcap")


@pytest.mark.parametrize("content, why", [
    (None, "cannot open"), (b"", "the file is empty"), (b"PK\x03\x04 not a log", "not an MCAP"),
])
def test_not_a_log(tmp_path, content, why):
    path = tmp_path / "bad.mcap"
    if content is not None:
        path.write_bytes(content)
    with pytest.raises(UnreadableFile, match=f"not a readable log: {why}"):
        read_recording(path)


def test_an_mcap_file_of_another_writer_is_not_a_sheris_log(tmp_path):
    from mcap.writer import Writer

    path = tmp_path / "other.mcap"
    with open(path, "wb") as fh:
        w = Writer(fh)
        w.start("ros2", "other")
        w.finish()
    with pytest.raises(UnreadableFile, match="no 'sheris' record"):
        read_recording(path)


def test_truncated_or_damaged_anywhere_is_one_clear_error(log_file, tmp_path):
    """Fuzzing with a fixed seed: cut the file at random places, flip random bytes: each
    read either gives the recording or raises UnreadableFile, never anything else."""
    data = log_file.read_bytes()
    rng = np.random.default_rng(13)
    path = tmp_path / "damaged.mcap"
    outcomes = {"unreadable": 0, "read": 0}
    cuts = rng.integers(1, len(data), 15).tolist()
    for i in range(30):
        if i < len(cuts):
            damaged = data[:cuts[i]]
        else:
            damaged = bytearray(data)
            for at in rng.integers(0, len(data), 8).tolist():
                damaged[at] ^= 0xFF
        path.write_bytes(bytes(damaged))
        try:
            read_recording(path)
            outcomes["read"] += 1
        except UnreadableFile as exc:
            assert str(exc).startswith("not a readable log: ")
            assert "\n" not in str(exc)
            outcomes["unreadable"] += 1
    assert outcomes["unreadable"] >= 15  # every cut at least
