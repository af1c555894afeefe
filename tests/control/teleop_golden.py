"""Recorded teleoperation sessions: the oracle of the fast teleoperation cycle
(``test_teleop_golden.py``).

``python -m tests.control.teleop_golden`` writes ``tests/control/data/teleop_golden.npz`` from
the session as it is. It was run once before the cycle was sped up (commit "teleop: record
the session's golden outputs"), so the file holds the former path's outputs, cycle by cycle, of
fixed-seed fuzzed streams (:func:`sheris.teleop.fuzz.adversarial_stream`, every event kind:
NaN samples, jumps, spikes, bad quaternions, dropouts past the watchdog, clutch storms, ...),
some with an injected grating fault, some with a measured-state jump, some with a tip
contact added to the FBG reading (rendered feedback, saturation, the rate limit), two force
rates, one with a hold requested mid-run.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from sheris.control import ControllerConfig
from sheris.force.sensor import FbgSensor
from sheris.evaluation.fuzz import (CampaignOptions, GratingFault, _glitched, random_fault,
                                    random_glitch, valid_starts)
from sheris.teleop import TeleopSession
from sheris.teleop.fuzz import EVENTS, adversarial_events, adversarial_stream, run_stream

PATH = Path(__file__).parent / "data" / "teleop_golden.npz"
SEED = 20261218
STREAMS = 20
DURATION = 0.3  # s per stream (plus the watchdog's tail, see TAIL)
TAIL = 0.06  # s played past the stream's end: the watchdog trips
#: The largest budget: a loaded machine's deadline stays out of the recording.
CONFIG = ControllerConfig(cycle_budget=1.0)
#: The stream that requests a hold over these cycles (the mode switch and back).
HOLD_STREAM, HOLD_CYCLES = 7, (120, 180)
CONTACT_START = 0.05  # s
#: Per-cycle fields: float arrays (cycles, n) and strings (cycles,).
FLOATS = ("qd", "clearances", "feedback", "estimate")
STRINGS = ("status", "message", "reason", "force_status")
FLAGS = ("saturated", "valid", "holding", "clutch", "estimate_status")


def plan(k: int):
    """Stream k: (rng, force_every, forced event kind, grating fault?, glitch?, contact?)."""
    return (np.random.default_rng([SEED, k]), 10 if k % 4 == 3 else 1, EVENTS[k % len(EVENTS)],
            k % 2 == 0, k % 3 == 0, k % 2 == 1)


def contact(session: TeleopSession, sensor: FbgSensor, rng):
    """A fault function that adds to the FBG reading the shifts of a tip force in the tip
    frame (N) growing from 0 at CONTACT_START to 5-40 mN over 0.1 s (the controller keeps the
    simulated tip off the retina, so without it the feedback would only ever be zero)."""
    size = rng.uniform(5e-3, 40e-3)
    direction = np.array([*rng.normal(size=2), 0.3 * rng.normal()])
    direction /= np.linalg.norm(direction)
    zero = np.zeros(3)

    def fbg_fault(t, shifts):
        if t < CONTACT_START:
            return shifts
        q = session.sim.state().q
        f = direction * size * min((t - CONTACT_START) / 0.1, 1.0)
        return shifts + sensor.wavelength_shifts(q, f, zero) - sensor.wavelength_shifts(
            q, zero, zero)

    return fbg_fault


def record_stream(session: TeleopSession, sensor: FbgSensor, starts, k: int) -> dict:
    """Run stream k through ``session`` (restarted); its outputs per cycle and its counters."""
    rng, force_every, kind, with_fault, with_glitch, with_contact = plan(k)
    session.force_every = force_every
    session.restart(starts[k % len(starts)], seed=int(rng.integers(2 ** 31)))
    events = sorted(adversarial_events(rng, DURATION, kinds=(kind,), count=1)
                    + adversarial_events(rng, DURATION), key=lambda e: e.t0)
    samples = adversarial_stream(rng, DURATION, 1000.0, events)
    cycles = int(round((DURATION + TAIL) / CONFIG.timestep))
    options = CampaignOptions(duration=DURATION)
    fault = random_fault(rng, options) if with_fault else None
    if k == 0:  # a certain flag: a dead grating early
        fault = GratingFault("dead", 4, 0.05)
    glitch = random_glitch(rng, cycles) if with_glitch else None
    pushed = contact(session, sensor, rng) if with_contact else None
    saturation = session.monitor.estimator.params.saturation
    stuck = []

    def fbg_fault(t, shifts):
        if pushed is not None:
            return pushed(t, shifts)
        if t >= fault.t_start and not stuck:
            stuck.append(float(shifts[fault.grating]))
        return fault.apply(t, shifts, saturation, stuck[0] if stuck else 0.0)

    def measured(i, state):
        if k == HOLD_STREAM:
            session.request_hold(HOLD_CYCLES[0] <= i < HOLD_CYCLES[1])
        if glitch is not None and glitch[0] <= i < glitch[1]:
            return _glitched(session.robot, state, glitch[2])
        return None

    rows = {name: [] for name in FLOATS + STRINGS + FLAGS}

    def on_cycle(i, s):
        out, fb, est = s.loop.last, s.feedback, s.last_estimate
        rows["qd"].append(np.array(out.qd))
        rows["clearances"].append(np.array(out.clearances))
        rows["feedback"].append(np.array(fb.force_in_device))
        rows["estimate"].append(np.full(3, np.nan) if est is None
                                else np.array(est.tip_force_in_tip[0]))
        rows["status"].append(out.status)
        rows["message"].append(out.message)
        rows["reason"].append(fb.reason)
        rows["force_status"].append(s.force_status)
        rows["saturated"].append(fb.saturated)
        rows["valid"].append(fb.valid)
        rows["holding"].append(s.holding)
        rows["clutch"].append(s.mapping.clutch)
        rows["estimate_status"].append(-1 if est is None else int(est.status[0]))

    result = run_stream(session, samples, DURATION + TAIL,
                        measured=measured if (glitch is not None or k == HOLD_STREAM) else None,
                        fbg_fault=None if fault is None and pushed is None else fbg_fault, on_cycle=on_cycle)
    session.request_hold(False)
    out = {name: np.array(rows[name]) for name in FLOATS + FLAGS}
    for name in STRINGS:  # as indices into the stream's distinct strings (a small file)
        values = sorted(set(rows[name]))
        out[name] = np.array([values.index(v) for v in rows[name]], dtype=np.int32)
        out[name + "_values"] = np.array(values)
    out["counters"] = np.array(json.dumps(counters(session, result), sort_keys=True))
    return out


def counters(session: TeleopSession, result) -> dict:
    """A session's counters after a stream (floats as repr: compared exactly)."""
    m, loop, c = session.mapping, session.loop, session.min_clearances
    return {"cycles": session.cycles, "hold_cycles": session.hold_cycles,
            "statuses": dict(session.statuses), "accepted": m.accepted, "rejected": m.rejected,
            "rejections": dict(m.rejections), "watchdog_trips": m.watchdog_trips,
            "exceptions": loop.exceptions, "last_exception": loop.last_exception,
            "measurement_jumps": loop.measurement_jumps,
            "max_rcm_error": repr(session.max_rcm_error),
            "min_clearances": None if c is None else [repr(float(v)) for v in c],
            "stream": session.player.counters(), "haptics_rejected": session.haptics.rejected,
            "monitor_faults": sorted(session.monitor.faults),
            "result": {"cycles": result.cycles, "escaped": result.escaped,
                       "caught": result.caught, "messages": list(result.messages),
                       "max_hold_latency": result.max_hold_latency,
                       "speed_violations": result.speed_violations,
                       "rejected": result.rejected}}


def record(robot) -> dict[str, np.ndarray]:
    """Every stream's outputs, keyed ``"<k>/<field>"``."""
    starts = valid_starts(robot, CONFIG, np.random.default_rng(SEED), STREAMS)
    session = TeleopSession(robot, controller_config=CONFIG, q0=starts[0])
    sensor = FbgSensor.from_robot(robot)
    out = {}
    for k in range(STREAMS):
        for name, value in record_stream(session, sensor, starts, k).items():
            out[f"{k}/{name}"] = value
    return out


if __name__ == "__main__":
    from sheris import Robot

    PATH.parent.mkdir(exist_ok=True)
    np.savez_compressed(PATH, **record(Robot.reference()))
    print(f"wrote {PATH}")
