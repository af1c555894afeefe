"""The fast teleoperation cycle against the former one: fixed-seed fuzzed streams through a
:class:`~sheris.teleop.TeleopSession` (``teleop_golden.py``: every event kind of the fuzzer,
grating faults, measured-state jumps, a hold mid-run, two force rates) reproduce the recorded
commands, statuses, messages, feedback, estimates and counters of every cycle (bit for bit on
the recording's machine; see RTOL)."""

import json
import re

import numpy as np
import pytest

from .teleop_golden import FLAGS, FLOATS, PATH, STREAMS, STRINGS, record


@pytest.fixture(scope="module")
def golden():
    with np.load(PATH) as z:
        return {k: z[k] for k in z.files}


@pytest.fixture(scope="module")
def replayed(robot):
    return record(robot)


def test_the_recording_covers_what_it_should(golden):
    """Not a vacuous oracle: the streams hold rejected samples of every reason the mapping
    sees (the player drops those going back in time), watchdog trips, safe stops from
    measurement jumps, flagged estimates and rendered (and saturated) force."""
    rejections, trips, messages, flagged, force, saturated = {}, 0, set(), 0, 0.0, 0
    for k in range(STREAMS):
        c = json.loads(str(golden[f"{k}/counters"]))
        for reason, n in c["rejections"].items():
            rejections[reason] = rejections.get(reason, 0) + n
        trips += c["watchdog_trips"]
        messages |= {m.split(":")[0] for m in golden[f"{k}/message_values"]}
        flagged += int(np.sum(golden[f"{k}/valid"] == False))  # noqa: E712
        force = max(force, float(np.max(np.abs(golden[f"{k}/feedback"]))))
        saturated += int(np.sum(golden[f"{k}/saturated"]))
    assert {"not_finite", "out_of_reach", "bad_quaternion", "future"} <= set(rejections)
    assert trips >= STREAMS
    assert "measurement jump" in messages
    assert flagged > 0 and force > 0.0 and saturated > 0


#: The floats' tolerance, relative to each array's largest entry. On the machine that made the
#: recording the replay is bit for bit (0 differences: the refactors of the cycle were checked
#: that way, and benchmarks/teleop.py stops at the first differing bit). Another CPU may take
#: other SIMD paths in numpy's reductions and MuJoCo's step (last-bit differences), so the
#: suite holds the floats to rounding (those printed in messages and counters too: seen on an AMD
#: EPYC, last-bit differences in a measurement jump's size and the least RCM error) and
#: everything discrete (statuses, the messages' words, flags, counts) exactly.
RTOL = 1e-9


def test_every_cycle_reproduces_the_recording(golden, replayed):
    assert set(replayed) == set(golden)
    for k in range(STREAMS):
        for name in FLOATS:
            a, b = replayed[f"{k}/{name}"], golden[f"{k}/{name}"]
            assert a.shape == b.shape, (k, name)
            scale = float(np.max(np.abs(b[np.isfinite(b)]), initial=0.0))
            with np.errstate(invalid="ignore"):
                same = (a == b) | (np.isnan(a) & np.isnan(b)) | (np.abs(a - b) <= RTOL * scale)
            assert same.all(), (k, name, np.argwhere(~same)[:3].tolist())
        for name in FLAGS:
            a, b = replayed[f"{k}/{name}"], golden[f"{k}/{name}"]
            assert a.shape == b.shape and (a == b).all(), (k, name, np.flatnonzero(a != b)[:3])
        for name in STRINGS:
            a, b = _values(replayed, k, name), _values(golden, k, name)
            assert a.shape == b.shape, (k, name)
            for i, (x, y) in enumerate(zip(a, b)):
                assert _same_text(str(x), str(y)), (k, name, i, x, y)
        assert _same_values(json.loads(str(replayed[f"{k}/counters"])),
                            json.loads(str(golden[f"{k}/counters"]))), k


#: A number inside a message or a counter (the messages print floats in full).
_NUMBER = re.compile(r"[-+]?(?:\d+\.\d*|\.\d+|\d+)(?:[eE][-+]?\d+)?")


def _close(x: float, y: float) -> bool:
    """Equal to rounding: within RTOL of the larger, or within 1e-15 (m, rad: a few ulps of a
    position of centimetres, where a small distance such as the RCM error is a difference)."""
    return x == y or abs(x - y) <= RTOL * max(abs(x), abs(y)) or abs(x - y) <= 1e-15


def _same_text(a: str, b: str) -> bool:
    """The same words exactly, the same numbers to rounding."""
    if _NUMBER.split(a) != _NUMBER.split(b):
        return False
    xs, ys = _NUMBER.findall(a), _NUMBER.findall(b)
    return len(xs) == len(ys) and all(_close(float(x), float(y)) for x, y in zip(xs, ys))


def _same_values(a, b) -> bool:
    """Counters: the same keys, ints and strings exactly (numbers in strings to rounding),
    floats to rounding."""
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(_same_values(a[k], b[k]) for k in a)
    if isinstance(a, list) and isinstance(b, list):
        return len(a) == len(b) and all(_same_values(x, y) for x, y in zip(a, b))
    if isinstance(a, bool) or isinstance(b, bool) or isinstance(a, int) and isinstance(b, int):
        return a == b
    if isinstance(a, float) and isinstance(b, float):
        return _close(a, b)
    if isinstance(a, str) and isinstance(b, str):
        return _same_text(a, b)
    return a == b


def _values(rec, k, name):
    """Stream k's strings of a field, cycle by cycle."""
    return rec[f"{k}/{name}_values"][rec[f"{k}/{name}"]]
