"""ControlLoop's measurement check: a joint measurement beyond its reach is not believed, and
an offset that lasts is not believed later either (its reach stops growing once the loop has
told the robot to stop), so it latches a fault instead of steering the real tool off the RCM."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from sheris import Robot
from sheris.control import Controller, ControllerConfig
from sheris.control.modes import (JUMP_MARGIN, JUMP_TIMEOUT, RESUME_CYCLES, STOPPING_TIME,
                                  ControlLoop, HoldMode)
from sheris.evaluation import fuzz
from sheris.evaluation.fuzz import CampaignOptions, StreamRunner

TILT = 4


@pytest.fixture(scope="module")
def robot():
    return Robot.reference()


@pytest.fixture(scope="module")
def q0(robot):
    return fuzz.valid_starts(robot, ControllerConfig(), np.random.default_rng(3), 1)[0]


def state(robot, t, q, qd=None):
    q = np.asarray(q, dtype=float)
    return SimpleNamespace(t=t, q=q, qd=np.zeros(7) if qd is None else qd,
                           tip_pose=robot.forward(q))


def loop_for(robot, q0):
    controller = Controller(robot, ControllerConfig(cycle_budget=1.0))
    loop = ControlLoop(controller, HoldMode(robot.eye), keep_log=False)
    return loop, controller.config.timestep


def test_a_lasting_offset_is_never_believed_and_latches_a_fault(robot, q0):
    loop, dt = loop_for(robot, q0)
    reach = JUMP_MARGIN * robot.velocity_limit[TILT]
    loop(state(robot, 0.0, q0))
    assert loop.last.status == "ok"
    # 4 cycles' reach at the speed limit: the old check believed it from the 4th cycle on
    offset = np.zeros(7)
    offset[TILT] = 4.0 * reach * dt
    statuses = []
    for k in range(1, 40):
        loop(state(robot, k * dt, q0 + offset))
        statuses.append(loop.last.status)
        assert not np.any(loop.last.qd), (k, loop.last)  # never acts on it
    first_fault = statuses.index("fault") + 1
    assert set(statuses[:first_fault - 1]) == {"safe_stop"}
    assert first_fault * dt == pytest.approx(JUMP_TIMEOUT + dt, abs=1.5 * dt)
    assert "sher_tilt" in loop.last.message


def test_a_glitch_that_ends_is_forgotten_and_the_coast_is_believed(robot, q0):
    loop, dt = loop_for(robot, q0)
    speed = np.zeros(7)
    speed[TILT] = 0.5 * robot.velocity_limit[TILT]
    loop(state(robot, 0.0, q0, speed))
    glitch = np.zeros(7)
    glitch[TILT] = 5e-3
    for k in (1, 2, 3):
        loop(state(robot, k * dt, q0 + glitch))
        assert loop.last.status == "safe_stop"
    # the glitch ends: the robot coasted (the simulation's lag, 5 ms, at that speed) and is
    # within one cycle plus the coast bound of where it was believed
    coast = np.zeros(7)
    coast[TILT] = speed[TILT] * 0.005
    assert coast[TILT] < JUMP_MARGIN * speed[TILT] * STOPPING_TIME
    # believed once it has stayed there, steady, for RESUME_CYCLES cycles (a debounce)
    for k in range(4, 4 + RESUME_CYCLES - 1):
        loop(state(robot, k * dt, q0 + coast))
        assert loop.last.status == "safe_stop" and "settling" in loop.last.message
        assert not np.any(loop.last.qd)
    loop(state(robot, (4 + RESUME_CYCLES - 1) * dt, q0 + coast))
    assert loop.last.status == "ok", loop.last.message
    assert loop.measurement_jumps == 3 + RESUME_CYCLES - 1
    assert (4 + RESUME_CYCLES) * dt < JUMP_TIMEOUT  # a glitch of a few cycles latches no fault


def test_a_glitch_within_the_coast_bound_is_never_acted_on(robot, q0):
    """A small offset while the robot moves fast: after the first cycle it lies within the
    coast bound, so the old check believed it on its third cycle and the controller "corrected"
    it (found by `sheris fuzz --streams 500 --seed 2002`, stream 161: 27 µm off the RCM). Now
    nothing moves until the measurement has been steady for RESUME_CYCLES cycles, and the
    glitch's end (a step back) restarts the count."""
    loop, dt = loop_for(robot, q0)
    speed = 0.8 * np.asarray(robot.velocity_limit, dtype=float)
    loop(state(robot, 0.0, q0, speed))
    glitch = np.zeros(7)
    glitch[TILT] = 1.2 * JUMP_MARGIN * robot.velocity_limit[TILT] * dt  # beyond one cycle
    assert glitch[TILT] < JUMP_MARGIN * speed[TILT] * STOPPING_TIME   # within the coast bound
    k = 1
    for _ in range(5):  # the glitch: rejected, then settling, never believed
        loop(state(robot, k * dt, q0 + glitch))
        assert loop.last.status == "safe_stop" and not np.any(loop.last.qd), loop.last.message
        k += 1
    assert "settling" in loop.last.message and "4 of" in loop.last.message
    loop(state(robot, k * dt, q0))  # the glitch ends: a step back, the count starts again
    assert "1 of" in loop.last.message
    k += 1
    for _ in range(RESUME_CYCLES - 1):
        loop(state(robot, k * dt, q0))
        k += 1
    assert loop.last.status == "ok", loop.last.message


def test_the_campaign_stream_that_believed_a_small_glitch_now_keeps_the_rcm(robot):
    """`sheris fuzz --streams 500 --seed 2002`, stream 161: 323 RCM violations and a latched
    fault before the debounce."""
    runner = StreamRunner(robot, CampaignOptions(streams=500, seed=2002))
    report = runner.run(161, fuzz.stream_seeds(2002, 500)[161])
    assert report.statuses.get("safe_stop", 0) > 0  # the glitch was there
    assert "fault" not in report.statuses
    assert sum(report.violations.values()) == 0, report.violations


def test_the_campaign_stream_that_left_the_rcm_now_keeps_it(robot):
    """Found by `sheris fuzz --streams 50 --seed 0`: stream 22's 7-cycle measurement glitch
    came within the grown reach after 6 cycles, was believed, and its RCM "correction" moved
    the real tool 37 µm off the RCM (24 violating cycles)."""
    runner = StreamRunner(robot, CampaignOptions(streams=50, seed=0))
    report = runner.run(22, fuzz.stream_seeds(0, 50)[22])
    assert report.statuses.get("safe_stop", 0) > 0  # the glitch was there
    assert sum(report.violations.values()) == 0, report.violations


def test_the_watchdog_holds_on_time_while_a_measurement_is_not_believed(robot, q0):
    """Found by `sheris fuzz --streams 500 --seed 1006` (stream 177): the device went silent
    during a 7-cycle measurement glitch; the loop's safe stop skipped the mode, so the
    mapping's watchdog did not run and the hold began 7 cycles past the timeout (the robot was
    stopped, but not held). The mode now observes its clock in those cycles too."""
    from sheris.control.modes import TeleopMode
    from sheris.teleop import TeleopConfig, TeleopMapping
    from sheris.teleop.device import DeviceSample

    config = TeleopConfig()
    mapping = TeleopMapping(config, robot.eye)
    mode = TeleopMode(mapping, robot.eye)
    loop = ControlLoop(Controller(robot, ControllerConfig(cycle_budget=1.0)), mode,
                       keep_log=False)
    dt = loop.controller.config.timestep
    mapping.update(DeviceSample.at(0.0, [0.0, 0.0, 0.0]))
    loop(state(robot, 0.0, q0))
    assert loop.last.status == "ok" and not mode.holding
    timeout = config.watchdog_timeout
    first = int(round(timeout / dt)) - 4  # the glitch: 8 cycles across the timeout
    for k in range(1, first):
        loop(state(robot, k * dt, q0))
        assert not mode.holding
    glitched = q0.copy()
    glitched[TILT] += 0.05  # far beyond a cycle's reach: not believed
    for k in range(first, first + 8):
        loop(state(robot, k * dt, glitched))
        assert loop.last.status == "safe_stop" and not np.any(loop.last.qd)
        assert mode.holding == (k * dt > timeout), (k, mode.holding)
    assert mapping.watchdog_trips == 1
    # the measurement comes back (believed after RESUME_CYCLES steady cycles): the hold goes
    # on (no new sample), at the believed pose
    for k in range(first + 8, first + 8 + RESUME_CYCLES):
        loop(state(robot, k * dt, q0))
        assert mode.holding
    assert loop.last.status == "ok" and mode.holding
    assert np.allclose(loop.last.qd, 0.0, atol=1e-6)


def test_the_campaign_stream_with_a_late_hold_now_holds_within_a_cycle(robot):
    runner = StreamRunner(robot, CampaignOptions(streams=500, seed=1006))
    report = runner.run(177, fuzz.stream_seeds(1006, 500)[177])
    assert report.statuses.get("safe_stop", 0) > 0 and report.watchdog_events > 0
    assert report.watchdog_latency is not None and report.watchdog_latency <= 1
