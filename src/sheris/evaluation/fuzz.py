"""The fault campaign: the closed teleoperation loop under adversarial input, every cycle checked.

Each *stream* is one short teleoperation run in the simulation, from a random valid start pose,
driven by a random adversarial device stream (:func:`sheris.teleop.fuzz.adversarial_stream`:
NaN samples, jumps, spikes, bad quaternions, dropouts past the watchdog, time going backwards,
clutch storms), with, at random instants,

- an FBG grating fault (dies, sticks, saturates, jumps or drifts) fed to the streaming force
  monitor (:class:`sheris.force.ForceMonitor`), whose estimate drives the haptic feedback;
- a glitch of the joint measurement (the controller sees a jumped ``q`` for a few cycles while
  the simulated robot stays where it is).

Every cycle's true state is checked afterwards against the geometry by the evaluation's own
measures (:func:`sheris.evaluation.metrics.keepout_series`, numpy, independent of the
controller's C++ rows): RCM tolerance, retina margin, lens and light-pipe clearances (per rigid piece), joint
position limits, and the command against the speed limits. The campaign also measures how fast
the watchdog holds the robot once input stops (cycles after the timeout), how fast an injected
grating fault is flagged (samples), whether feedback is ever rendered from a flagged estimate,
the worst cycle's thread CPU time, and counts every exception (a cycle must never raise, and
the control loop must not have to turn one into a safe stop).

Streams are independent and each has its own seed (``SeedSequence(seed).spawn``), so a campaign's
results do not depend on the number of worker processes.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Callable, NamedTuple

import numpy as np

from ..control.config import ControllerConfig
from . import metrics

#: Grating faults injected by the campaign (see :func:`inject`).
FAULTS = ("dead", "stuck", "saturated", "jump", "drift")
#: Samples within which an injected grating fault must be flagged (issue: every single-grating
#: fault within 100 samples).
FAULT_LATENCY = 100
#: Constraint names of a stream's violation counts, in table order.
CONSTRAINTS = ("rcm", "retina", "lens", "light_pipe", "joint_limits", "joint_speed")


@dataclass(frozen=True)
class GratingFault:
    """A fault of one grating from ``t_start`` (s): ``kind`` in :data:`FAULTS`; ``size`` is the
    jump (m), the drift rate (m/s) or unused."""

    kind: str
    grating: int
    t_start: float
    size: float = 0.0

    def apply(self, t: float, shifts: np.ndarray, saturation: float, stuck_value: float) -> np.ndarray:
        """The 9 shifts (m) as the faulty interrogator reports them at time t (s)."""
        if t < self.t_start:
            return shifts
        out = np.array(shifts, dtype=float)
        g, kind = self.grating, self.kind
        if kind == "dead":
            out[g] = 0.0
        elif kind == "stuck":
            out[g] = stuck_value
        elif kind == "saturated":
            out[g] = math.copysign(saturation, out[g] if out[g] else 1.0)
        elif kind == "jump":
            out[g] += self.size
        else:  # drift
            out[g] += self.size * (t - self.t_start)
        return out


class StreamReport(NamedTuple):
    """One stream's results (SI units; latencies in cycles/samples, None when not applicable)."""

    index: int
    cycles: int
    exceptions: tuple[str, ...]
    violations: dict
    watchdog_latency: int | None     #: worst cycles from the timeout to the hold
    watchdog_events: int             #: timeouts that should have held the robot
    fault: str                       #: the injected grating fault ("" for none)
    fault_latency: int | None        #: samples from the fault to its first flag (None: never)
    feedback_while_flagged: int      #: cycles whose rendered force grew on a flagged estimate
    worst_cycle: float               #: thread CPU time of the worst controller step (s)
    statuses: dict                   #: controller status -> cycles


@dataclass(frozen=True)
class CampaignOptions:
    """A campaign: ``streams`` random streams of ``duration`` (s) each from ``seed``, run in
    ``workers`` processes (1: in this process); ``cycle_budget`` (s of thread CPU time) is the
    controller's (a cycle past it returns ``deadline``: on a loaded host, a run's outcome can
    then depend on the load, so a comparison of runs takes a large one)."""

    streams: int = 200
    seed: int = 0
    duration: float = 0.5
    workers: int = 1
    fault_probability: float = 0.6
    glitch_probability: float = 0.3
    cycle_budget: float = ControllerConfig().cycle_budget

    def __post_init__(self):
        for name in ("streams", "seed", "workers"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < (0 if name == "seed" else 1):
                raise ValueError(f"{name}: expected an integer >= {0 if name == 'seed' else 1} "
                                 f"(got {v!r})")
        if not isinstance(self.duration, (int, float)) or isinstance(self.duration, bool) \
                or not 0.05 <= self.duration <= 60.0:
            raise ValueError(f"duration: expected 0.05 to 60 s per stream (got {self.duration!r})")
        if isinstance(self.cycle_budget, bool) or not isinstance(self.cycle_budget, (int, float)) \
                or not 0.0 < self.cycle_budget <= 1.0:
            raise ValueError(f"cycle_budget: expected 0 to 1 s of CPU time per cycle "
                             f"(got {self.cycle_budget!r})")
        for name in ("fault_probability", "glitch_probability"):
            v = getattr(self, name)
            if not isinstance(v, (int, float)) or isinstance(v, bool) or not 0.0 <= v <= 1.0:
                raise ValueError(f"{name}: expected a probability in [0, 1] (got {v!r})")


@dataclass
class CampaignReport:
    """Aggregates of a campaign (see :meth:`table`)."""

    options: CampaignOptions
    streams: list[StreamReport] = field(default_factory=list)
    seconds: float = 0.0

    def summary(self) -> dict:
        """The campaign's table as a dict (JSON-ready; times in s, latencies in cycles)."""
        s = self.streams
        viol = {c: sum(r.violations[c] for r in s) for c in CONSTRAINTS}
        wd = [r.watchdog_latency for r in s if r.watchdog_latency is not None]
        faulted = [r for r in s if r.fault]
        flagged = [r.fault_latency for r in faulted if r.fault_latency is not None]
        statuses: dict = {}
        for r in s:
            for k, v in r.statuses.items():
                statuses[k] = statuses.get(k, 0) + v
        return {
            "streams": len(s), "cycles": sum(r.cycles for r in s),
            "exceptions": sum(len(r.exceptions) for r in s),
            "violations": viol, "violations_total": sum(viol.values()),
            "watchdog_events": sum(r.watchdog_events for r in s),
            "watchdog_to_hold_max_cycles": max(wd) if wd else None,
            "worst_cycle_cpu_s": max((r.worst_cycle for r in s), default=0.0),
            "faults_injected": len(faulted), "faults_flagged": len(flagged),
            "fault_latency_max_samples": max(flagged) if flagged else None,
            "fault_latency_median_samples": float(np.median(flagged)) if flagged else None,
            "feedback_while_flagged": sum(r.feedback_while_flagged for r in s),
            "statuses": statuses, "seconds": self.seconds,
            "first_exceptions": [e for r in s for e in r.exceptions][:5],
            "first_failures": [r.index for r in s if not _stream_passed(r)][:10],
        }

    @property
    def passed(self) -> bool:
        """Every stream passed (see :func:`_stream_passed`)."""
        return all(map(_stream_passed, self.streams))


def _stream_passed(r: StreamReport) -> bool:
    """0 exceptions, 0 violations, the hold within one cycle of the watchdog's timeout, the
    injected fault flagged within :data:`FAULT_LATENCY` samples, no feedback growing on a
    flagged estimate."""
    return (not r.exceptions and not any(r.violations.values())
            and (r.watchdog_latency is None or r.watchdog_latency <= 1)
            and (not r.fault or (r.fault_latency is not None and r.fault_latency <= FAULT_LATENCY))
            and r.feedback_while_flagged == 0)


def stream_seeds(seed: int, streams: int) -> list[np.random.SeedSequence]:
    """One independent seed per stream, fixed by the campaign's seed."""
    return np.random.SeedSequence(seed).spawn(streams)


def run_campaign(robot, options: CampaignOptions | None = None, *,
                 progress: Callable[[int], None] | None = None) -> CampaignReport:
    """Run a campaign on ``robot``; ``progress(done)`` is called after each stream."""
    options = CampaignOptions() if options is None else options
    seeds = stream_seeds(options.seed, options.streams)
    report = CampaignReport(options)
    t0 = time.perf_counter()
    jobs = [(k, seeds[k]) for k in range(options.streams)]
    if options.workers == 1:
        runner = StreamRunner(robot, options)
        for k, ss in jobs:
            report.streams.append(runner.run(k, ss))
            if progress:
                progress(len(report.streams))
    else:
        import multiprocessing as mp

        # fork: the workers inherit the robot (its parameters need not pickle); the parent has
        # built no simulation, so no MuJoCo or solver state is copied.
        ctx = mp.get_context("fork")
        with ctx.Pool(options.workers, initializer=_worker_init,
                      initargs=(robot, options)) as pool:
            for r in pool.imap_unordered(_worker_run, jobs, chunksize=4):
                report.streams.append(r)
                if progress:
                    progress(len(report.streams))
        report.streams.sort(key=lambda r: r.index)
    report.seconds = time.perf_counter() - t0
    return report


_RUNNER = None


def _worker_init(robot, options) -> None:
    global _RUNNER
    _RUNNER = StreamRunner(robot, options)


def _worker_run(job) -> StreamReport:
    k, ss = job
    return _RUNNER.run(k, ss)


class StreamRunner:
    """Runs streams on one robot (mutable: one teleoperation session, restarted per stream,
    its force monitor fed every cycle)."""

    def __init__(self, robot, options: CampaignOptions):
        from ..control import ControllerConfig
        from ..teleop import TeleopSession

        self.robot = robot
        self.options = options
        self.config = ControllerConfig(cycle_budget=options.cycle_budget)
        self.starts = valid_starts(robot, self.config, np.random.default_rng(12345), 256)
        self.session = TeleopSession(robot, controller_config=self.config, q0=self.starts[0],
                                     force_every=1)
        self.saturation = self.session.monitor.estimator.params.saturation

    def run(self, index: int, seed: np.random.SeedSequence) -> StreamReport:
        from ..force.status import Status
        from ..teleop.fuzz import adversarial_stream, run_stream

        rng = np.random.default_rng(seed)
        opt, robot, session = self.options, self.robot, self.session
        dt = self.config.timestep
        cycles = int(round(opt.duration / dt))
        session.restart(self.starts[rng.integers(len(self.starts))],
                        seed=int(rng.integers(2 ** 31)))
        samples = adversarial_stream(rng, opt.duration, 1.0 / dt)
        fault = random_fault(rng, opt) if rng.random() < opt.fault_probability else None
        glitch = random_glitch(rng, cycles) if rng.random() < opt.glitch_probability else None
        flagged_bits = int(Status.NONFINITE | Status.SATURATED | Status.DEAD_GRATING
                           | Status.INCONSISTENT | Status.GRATING_FAULT)

        q, qd, rcm = np.zeros((cycles, 7)), np.zeros((cycles, 7)), np.zeros(cycles)
        worst = [0.0]
        watch = {"latency": None, "grew": 0, "force": 0.0}
        stuck = []  # the stuck grating's value, taken at the fault's onset

        def fbg_fault(t, shifts):
            if t >= fault.t_start and not stuck:
                stuck.append(float(shifts[fault.grating]))
            return fault.apply(t, shifts, self.saturation, stuck[0] if stuck else 0.0)

        def measured(k, state):
            return _glitched(robot, state, glitch[2]) if glitch[0] <= k < glitch[1] else None

        def on_cycle(k, s):
            worst[0] = max(worst[0], s.loop.last_cpu_seconds)
            state = s.sim.state()
            q[k], qd[k], rcm[k] = state.q, s.loop.last.qd, state.rcm_error
            est = s.last_estimate
            force = float(np.linalg.norm(s.feedback.force_in_device))
            if est is not None and int(est.status[0]) & flagged_bits:
                watch["grew"] += force > watch["force"] + 1e-15
                t = state.t - dt
                if fault is not None and t >= fault.t_start and watch["latency"] is None:
                    watch["latency"] = int(round((t - fault.t_start) / dt))
            watch["force"] = force

        r = run_stream(session, samples, opt.duration,
                       measured=None if glitch is None else measured,
                       fbg_fault=None if fault is None else fbg_fault, on_cycle=on_cycle)
        n = r.cycles
        exceptions = r.messages if (r.escaped or r.caught) else ()
        v = violations(robot, self.config, q[:n], qd[:n], rcm[:n])
        return StreamReport(index, n, tuple(f"stream {index}: {m}" for m in exceptions), v,
                            r.max_hold_latency if r.watchdog_trips or r.hold_cycles else None,
                            r.watchdog_trips, "" if fault is None else f"{fault.kind}@{fault.grating}",
                            watch["latency"], watch["grew"], worst[0], r.statuses)


def random_fault(rng: np.random.Generator, options: CampaignOptions) -> GratingFault:
    """A random fault of a random grating, starting in the first 40 % of the stream: jumps of
    20-200 pm, drifts of 0.4-4 nm/s (0.4-4 pm per sample)."""
    kind = str(rng.choice(FAULTS))
    size = float(rng.choice([-1.0, 1.0]) * rng.uniform(20e-12, 200e-12))
    if kind == "drift":
        size *= 20.0
    return GratingFault(kind, int(rng.integers(9)),
                        float(rng.uniform(0.05, 0.4) * options.duration), size)


def random_glitch(rng: np.random.Generator, cycles: int):
    """``(first, last, jump)``: cycles [first, last) whose joint measurement is off by jump (7,)
    (about 0.1 mm on the stages, 5 mrad on roll and tilt, 20 mrad on the snake)."""
    first = int(rng.integers(cycles // 5, cycles - 10))
    scale = np.array([1e-4, 1e-4, 1e-4, 5e-3, 5e-3, 2e-2, 2e-2])
    return first, first + int(rng.integers(1, 8)), rng.normal(0.0, 1.0, 7) * scale


def _glitched(robot, state, jump):
    """The state with its joint measurement jumped (within the limits)."""
    from ..sim.recording import SimState

    q = np.clip(state.q + jump, robot.lower, robot.upper)
    return SimState(state.t, q, state.qd, state.q_cmd, robot.forward(q), state.rcm_error,
                    state.tip_force_in_base, state.sclera_force_in_base, state.fbg_shifts,
                    state.eye_rotation)


def violations(robot, config, q, qd, rcm_error) -> dict:
    """Samples of true joints ``q`` (N, 7) and commands ``qd`` (N, 7) beyond each constraint by
    more than :data:`~sheris.evaluation.metrics.TOLERANCE` (counts per constraint)."""
    tol = metrics.TOLERANCE
    if len(q) == 0:
        return {c: 0 for c in CONSTRAINTS}
    retina, lens, pipe = metrics.keepout_series(robot, q)
    return {
        "rcm": int(np.sum(rcm_error > config.rcm_tolerance + tol)),
        "retina": int(np.sum(retina < robot.eye.retina_margin - tol)),
        "lens": int(np.sum(lens < config.lens_clearance - tol)),
        "light_pipe": int(np.sum(pipe < config.light_pipe_clearance - tol)),
        "joint_limits": int(np.sum(((q < robot.lower - tol) | (q > robot.upper + tol)).any(1))),
        "joint_speed": int(np.sum((np.abs(qd) > robot.velocity_limit + tol).any(1))),
    }


def valid_starts(robot, config, rng: np.random.Generator, n: int) -> np.ndarray:
    """n start configurations (n, 7) inside the eye, every clearance kept with 0.5 mm to spare
    and every joint 5 % of its range inside its limits."""
    from ..kinematics.workspace import random_reachable

    out = []
    span = robot.upper - robot.lower
    while sum(len(a) for a in out) < n:
        s = random_reachable(robot, 4 * n, rng, dist_range=(0.004, 0.02))
        retina, lens, pipe = metrics.keepout_series(robot, s.q)
        inner = np.all((s.q > robot.lower + 0.05 * span) & (s.q < robot.upper - 0.05 * span), 1)
        ok = (inner & (retina > robot.eye.retina_margin + 5e-4)
              & (lens > config.lens_clearance + 5e-4) & (pipe > config.light_pipe_clearance + 5e-4))
        out.append(s.q[ok])
    return np.concatenate(out)[:n]


def format_table(summary: dict) -> list[tuple[str, str]]:
    """The campaign's table rows (label, value) for display."""
    v = summary["violations"]
    wd = summary["watchdog_to_hold_max_cycles"]
    lat = summary["fault_latency_max_samples"]
    return [
        ("streams", f"{summary['streams']}"),
        ("cycles", f"{summary['cycles']}"),
        ("exceptions", f"{summary['exceptions']}"),
        *[(f"violations: {c}", f"{v[c]}") for c in CONSTRAINTS],
        ("watchdog timeouts", f"{summary['watchdog_events']}"),
        ("watchdog to hold, worst [cycles]", "-" if wd is None else f"{wd}"),
        ("worst controller cycle [us thread CPU]", f"{summary['worst_cycle_cpu_s'] * 1e6:.0f}"),
        ("grating faults injected / flagged",
         f"{summary['faults_injected']} / {summary['faults_flagged']}"),
        ("fault to flag, median / worst [samples]",
         "-" if lat is None else f"{summary['fault_latency_median_samples']:.0f} / {lat}"),
        ("feedback growing on a flagged estimate [cycles]", f"{summary['feedback_while_flagged']}"),
        ("wall time [s]", f"{summary['seconds']:.1f}"),
    ]
