"""Adversarial device streams, and a closed-loop run of one through a teleoperation session.

:func:`adversarial_stream` draws, from a seeded generator, a plausible stylus motion (a few
slow harmonics, up to about 2 cm and 30 degrees, with 10 Hz tremor) and damages it with
events (:data:`EVENTS`) at random times:

- ``nan``: a few samples with NaN or infinite fields (position, quaternion or time);
- ``jump``: the stylus position steps by up to 3 cm and stays there;
- ``spike``: one to three samples far off (5 cm up to 1e6 m), then back;
- ``bad_quaternion``: quaternions that are zero, tiny, scaled or random non-unit 4-vectors;
- ``dropout_turn``: no samples for 60 to 300 ms (past the 50 ms watchdog), and the stylus
  comes back turned by 20 to 120 degrees (the case that crashed the session);
- ``backwards``: a run of samples whose time goes back by 10 to 200 ms;
- ``future``: one sample stamped 1 s to 1e6 s ahead;
- ``duplicate``: repeated timestamps;
- ``clutch_storm``: the clutch button chatters for 50 to 300 ms;
- ``fast_turn_start``: the stylus turns 90 to 170 degrees within the first 5 to 30 ms.

:func:`run_stream` plays a stream through a :class:`~sheris.teleop.session.TeleopSession` and
reports what a fault campaign checks: exceptions (escaped, or caught by the control loop as a
safe stop), the watchdog's hold latency, the command against the joint speed limits. Units:
m, rad, s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from .device import DeviceSample, StreamPlayer

EVENTS = ("nan", "jump", "spike", "bad_quaternion", "dropout_turn", "backwards", "future",
          "duplicate", "clutch_storm", "fast_turn_start")


@dataclass(frozen=True)
class StreamEvent:
    """One damage to a stream: its kind (one of :data:`EVENTS`) over [t0, t1] (s)."""

    kind: str
    t0: float
    t1: float


def adversarial_events(rng: np.random.Generator, duration: float, kinds=EVENTS,
                       count: int | None = None) -> list[StreamEvent]:
    """``count`` events (default 3 to 6) of the given kinds at random times in [0, duration]
    (s); a ``fast_turn_start`` always starts at 0."""
    _check_positive("duration", duration)
    kinds = tuple(kinds)
    bad = [k for k in kinds if k not in EVENTS]
    if bad or not kinds:
        raise ValueError(f"kinds: expected some of {list(EVENTS)} (got {list(kinds)!r})")
    n = int(rng.integers(3, 7)) if count is None else int(count)
    out = []
    for kind in rng.choice(kinds, size=n):
        kind = str(kind)
        length = {"nan": (0.001, 0.02), "spike": (0.0, 0.003), "bad_quaternion": (0.001, 0.03),
                  "dropout_turn": (0.06, 0.3), "backwards": (0.005, 0.05), "future": (0.0, 0.0),
                  "duplicate": (0.002, 0.02), "clutch_storm": (0.05, 0.3),
                  "fast_turn_start": (0.005, 0.03), "jump": (0.0, 0.0)}[kind]
        span = float(rng.uniform(*length))
        t0 = 0.0 if kind == "fast_turn_start" else float(rng.uniform(0.0, max(duration - span,
                                                                                0.0)))
        out.append(StreamEvent(kind, t0, t0 + span))
    return sorted(out, key=lambda e: e.t0)


def adversarial_stream(rng: np.random.Generator, duration: float = 2.0, rate: float = 1000.0,
                       events: list[StreamEvent] | None = None) -> list[DeviceSample]:
    """A damaged device stream of ``duration`` s at ``rate`` Hz, in the order a driver would
    deliver it (times may be NaN, repeated or go back). ``events``: the damage (default:
    :func:`adversarial_events` from the same generator)."""
    _check_positive("duration", duration)
    _check_positive("rate", rate)
    if events is None:
        events = adversarial_events(rng, duration)
    t = np.arange(0.0, duration + 0.5 / rate, 1.0 / rate)
    p = np.zeros((len(t), 3))
    rotvec = np.zeros((len(t), 3))
    for _ in range(3):  # slow harmonics: the hand's motion
        amplitude, f, phase = rng.uniform(0.0, 0.007, 3), rng.uniform(0.1, 2.0), rng.uniform(0, 7)
        p += amplitude * np.sin(2 * math.pi * f * t + phase)[:, None]
        angle, f, phase = rng.uniform(0.0, 0.17, 3), rng.uniform(0.1, 2.0), rng.uniform(0, 7)
        rotvec += angle * np.sin(2 * math.pi * f * t + phase)[:, None]
    p += rng.uniform(10e-6, 50e-6) * np.sin(2 * math.pi * rng.uniform(8, 12) * t)[:, None]
    R = Rotation.from_rotvec(rotvec)
    clutch = np.zeros(len(t), dtype=bool)
    keep = np.ones(len(t), dtype=bool)
    times = t.copy()
    glitches = []  # (index, field, value): applied after the motion is complete
    for e in events:
        inside = (t >= e.t0) & (t <= e.t1)
        first = int(np.searchsorted(t, e.t0))
        if e.kind == "jump":
            p[first:] += _random_vector(rng, 0.03)
        elif e.kind == "dropout_turn":
            keep &= ~((t > e.t0) & (t < e.t1))
            turn = _unit_vector(rng) * math.radians(rng.uniform(20, 120))
            R = Rotation.from_rotvec((t >= e.t1)[:, None] * turn) * R
        elif e.kind == "fast_turn_start":
            angle = math.radians(rng.uniform(90, 170)) * np.clip(t / max(e.t1, 1e-9), 0, 1)
            R = Rotation.from_rotvec(_unit_vector(rng) * angle[:, None]) * R
        elif e.kind == "backwards":
            times[inside] -= rng.uniform(0.01, 0.2)
        elif e.kind == "future":
            times[min(first, len(t) - 1)] += 10.0 ** rng.uniform(0, 6)
        elif e.kind == "duplicate":
            idx = np.flatnonzero(inside)
            if len(idx):
                times[idx] = times[idx[0]]
        elif e.kind == "clutch_storm":
            clutch[inside] = (rng.random(int(inside.sum())) < 0.5 if rng.random() < 0.5
                              else np.arange(int(inside.sum())) % 2 == 0)
        elif e.kind == "spike":
            size = float(rng.choice([0.05, 0.5, 5.0, 1e6]))
            for i in range(first, min(first + int(rng.integers(1, 4)), len(t))):
                glitches.append((i, "offset", _random_vector(rng, size)))
        elif e.kind == "nan":
            for i in np.flatnonzero(inside):
                glitches.append((int(i), str(rng.choice(["p", "q", "t"])),
                                 float(rng.choice([math.nan, math.inf, -math.inf]))))
        elif e.kind == "bad_quaternion":
            for i in np.flatnonzero(inside):
                glitches.append((int(i), "quat", float(rng.choice([0.0, 1e-9, 0.5, 2.0, -1.0]))))
        else:
            raise ValueError(f"events: unknown kind {e.kind!r}")
    quat = R.as_quat(scalar_first=True)
    for i, field, value in glitches:
        if field == "offset":
            p[i] = p[i] + value
        elif field == "p":
            p[i, int(rng.integers(3))] = value
        elif field == "q":
            quat[i, int(rng.integers(4))] = value
        elif field == "t":
            times[i] = value
        elif value == -1.0:  # a random non-unit 4-vector
            quat[i] = rng.normal(size=4) * rng.uniform(0.0, 3.0)
        else:
            with np.errstate(invalid="ignore"):  # inf * 0: the NaN quaternion is the glitch
                quat[i] = quat[i] * value
    return [DeviceSample.at(times[i], p[i], quat[i], clutch[i]) for i in np.flatnonzero(keep)]


@dataclass(frozen=True)
class StreamResult:
    """What one stream did to a session.

    Attributes:
        cycles: control cycles run.
        escaped: exceptions that left the session (each ends the run; 0 expected).
        caught: cycles the control loop turned into a safe stop because of an exception.
        messages: the distinct messages of those (and of escaped) exceptions.
        hold_cycles: cycles holding.
        max_hold_latency: the most consecutive cycles, after the watchdog's timeout had
            passed since the latest accepted sample, that were not yet holding (0: the hold
            starts at the first cycle past the timeout).
        speed_violations: cycles whose command exceeds a joint's speed limit.
        statuses: cycles by controller status.
        rejected: samples rejected (by the player's time checks and by the mapping).
        watchdog_trips: the mapping's.
    """

    cycles: int
    escaped: int
    caught: int
    messages: tuple[str, ...]
    hold_cycles: int
    max_hold_latency: int
    speed_violations: int
    statuses: dict
    rejected: int
    watchdog_trips: int


def run_stream(session, samples, duration: float | None = None, *, measured=None,
               fbg_fault=None, on_cycle=None) -> StreamResult:
    """Play ``samples`` through ``session`` (a fresh :class:`TeleopSession`) for ``duration`` s
    (default: to the player's end plus 0.1 s), checking every cycle.

    Fault injection (see :meth:`TeleopSession.advance`): ``measured(k, state)`` returns the
    state the controller sees in cycle k (or None for the true one), ``fbg_fault(t, shifts)``
    the faulty FBG reading. ``on_cycle(k, session)`` is called after each cycle."""
    player = StreamPlayer(samples)
    if duration is None:
        duration = min(player.end_time, 3600.0) + 0.1
    _check_positive("duration", duration)
    dt = session.sim.options.timestep
    steps = int(round(duration / dt))
    # the speed check on floats, its bound made once (numpy's abs, compare and any cost ~6 us
    # a cycle on 7 numbers)
    bound = (np.asarray(session.robot.velocity_limit, dtype=float) * (1.0 + 1e-9)).tolist()
    timeout = session.mapping.config.watchdog_timeout
    escaped, messages, late, max_late, speed = 0, [], 0, 0, 0
    cycles = 0
    for k in range(steps):
        try:
            glitch = None if measured is None else measured(k, session.sim.state())
            session.play(player, measured=glitch, fbg_fault=fbg_fault)
        except Exception as exc:  # a crash: count it and end this stream
            escaped += 1
            messages.append(f"escaped: {type(exc).__name__}: {exc}")
            break
        cycles += 1
        out = session.loop.last
        if out.message.startswith("exception") and out.message not in messages:
            messages.append(out.message)
        if any(abs(v) > b for v, b in zip(out.qd.tolist(), bound)):
            speed += 1
        t = session.sim.time - dt  # the cycle's time: the state it was computed from
        last = session.mapping.last_sample_time
        stale = last is None or t - last > timeout
        late = late + 1 if stale and not session.holding else 0
        max_late = max(max_late, late)
        if on_cycle is not None:
            on_cycle(k, session)
    return StreamResult(cycles, escaped, session.loop.exceptions, tuple(messages),
                        session.hold_cycles, max_late, speed, dict(session.statuses),
                        player.rejected + session.mapping.rejected,
                        session.mapping.watchdog_trips)


def _check_positive(name: str, value) -> None:
    if not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0:
        raise ValueError(f"{name}: expected a number > 0 (got {value!r})")


def _unit_vector(rng) -> np.ndarray:
    v = rng.normal(size=3)
    return v / np.linalg.norm(v)


def _random_vector(rng, size: float) -> np.ndarray:
    return _unit_vector(rng) * rng.uniform(0.0, size)
