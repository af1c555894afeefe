"""Cooperative mode in simulation: the simulated surgeon on the handle, with and without the
adaptive sclera-force term (``sheris evaluate --mode cooperative``).

One run: a :class:`~sheris.sim.Simulation` with the eye free to turn in its orbit, started at a
trajectory's start configuration; each 1 kHz cycle the :class:`~sheris.evaluation.surgeon.
Surgeon` computes the hand's wrench on the handle (and its joystick), the handle sensor
(:class:`~sheris.sim.handle.HandleSensor`) reads it with bias and noise, the eye gets its load,
and the :class:`~sheris.control.cooperative.CooperativeLoop` commands the joints.

Metrics (:class:`CooperativeMetrics`), from the true per-cycle state, recomputed in numpy
(independent of the controller): tip RMS and max against the intended path; the tremor at the
tip against the hand's (referred to the tip: the tremor a freely held tool would have), as the
power ratio in the 8-12 Hz band (Welch, 1 s Hann segments, the estimator in
:func:`band_power`), in dB; the true sclera force's max, the fraction of the run above the bound
and the max over the bound; the RCM error against the pivot the controller holds (the trocar
plus the logged offset: the fixture) and the port's offset from the shaft (the sim's RCM error
to the turned eye's port, which the sclera force follows); violations as in
:mod:`.metrics` (RCM against the pivot, retina, lens, light pipe, joint limits, speeds);
the cycles whose estimate was refused and the constraints that resisted the hand.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from ..control import Controller, ControllerConfig
from ..control.bodies import SNAKE_BASE_FRAME, TOOL_FRAME
from ..control.cooperative import CooperativeConfig, CooperativeLoop, CooperativeMode
from .metrics import TOLERANCE, keepout_series
from .surgeon import TREMOR_BAND, Surgeon, SurgeonParams


@dataclass(frozen=True)
class CooperativeRun:
    """Per-cycle arrays of a cooperative run (N cycles, SI units, base frame unless E):
    t, q, qd (commands), tip_in_eye, intended_in_eye, tremor (the hand's, referred to the tip),
    sclera_force (true, (N, 3)), port_offset (the sim's RCM error to the port), pivot_offset
    (N, 3), levels (cue 0-3), actions, resisting (per cycle, comma-joined), statuses (the
    controller's), controller_seconds; the configurations."""

    name: str
    adaptive: bool
    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    tip_in_eye: np.ndarray
    intended_in_eye: np.ndarray
    tremor: np.ndarray
    sclera_force: np.ndarray
    port_offset: np.ndarray
    pivot_offset: np.ndarray
    levels: np.ndarray
    actions: np.ndarray
    resisting: np.ndarray
    statuses: np.ndarray
    controller_seconds: np.ndarray
    config: ControllerConfig
    cooperative: CooperativeConfig
    surgeon: SurgeonParams
    wall: float


def run_cooperative(robot, trajectory, *, adaptive: bool = True,
                    config: ControllerConfig | None = None,
                    cooperative: CooperativeConfig | None = None,
                    surgeon: SurgeonParams | None = None, seed: int = 0,
                    duration: float | None = None, settle: float = 0.5,
                    fault=None) -> CooperativeRun:
    """Simulate the surgeon following ``trajectory`` in cooperative mode (the reference's
    duration plus ``settle`` s, or ``duration`` s). ``fault(t, shifts) -> shifts`` may alter
    each FBG sample the mode sees (fault injection)."""
    return simulate_cooperative(robot, trajectory, adaptive=adaptive, config=config,
                                cooperative=cooperative, surgeon=surgeon, seed=seed,
                                duration=duration, settle=settle, fault=fault)[0]


def simulate_cooperative(robot, trajectory, *, adaptive: bool = True,
                         config: ControllerConfig | None = None,
                         cooperative: CooperativeConfig | None = None,
                         surgeon: SurgeonParams | None = None, seed: int = 0,
                         duration: float | None = None, settle: float = 0.5, fault=None,
                         sim_robot=None, sim_options=None, record: bool = False):
    """:func:`run_cooperative` with what a study changes: the simulation may be another robot
    (``sim_robot``, the drawn one; the surgeon and the handle sensor act on it, the mode and
    the controller know ``robot``) under other options (``sim_options``; default: the
    controller's timestep, ``seed``, the eye free to turn), and ``record`` keeps the
    simulation's recording and the controller's cycles. ``(CooperativeRun, Recording or None,
    CooperativeLoop)``."""
    from ..sim import SimOptions, Simulation
    from ..sim.handle import HandleSensor

    config = ControllerConfig() if config is None else config
    coop = (CooperativeConfig() if cooperative is None else cooperative).replace(
        adaptive=adaptive, timestep=config.timestep)
    total = trajectory.duration + settle if duration is None else duration
    real = robot if sim_robot is None else sim_robot
    options = (SimOptions(timestep=config.timestep, seed=seed, eye_rotation=True)
               if sim_options is None else sim_options)
    sim = Simulation(real, options)
    sim.reset(trajectory.q_start)
    mode = CooperativeMode(robot, coop)
    loop = CooperativeLoop(Controller(robot, config), mode, keep_log=record)
    hand = Surgeon(real, trajectory, surgeon, duration=total + 1.0, dt=config.timestep,
                   seed=seed, joystick_rate=coop.joystick_rate)
    sensor = HandleSensor(real, rng=np.random.default_rng((seed, 0x4A4D)))
    trocar = np.array(real.eye.instrument_trocar_in_base)
    centre = np.array(real.eye.centre_in_base)
    eye_free = sim.options.eye_rotation  # a fixed eye takes no load
    log: dict[str, list] = {k: [] for k in (
        "t", "q", "qd", "tip", "intended", "tremor", "sclera", "port", "pivot", "level",
        "action", "resisting", "status", "seconds")}

    def cycle(state):
        if fault is not None:
            state = _Faulted(state, fault)
        force, torque, joystick = hand.hand(state)
        if eye_free:
            sim.push_eye(hand.eye_force(state.t), trocar)
        mode.set_inputs(sensor.read(state.t, state.q, force, torque), joystick)
        qd = loop(state)
        s = mode.status
        log["t"].append(state.t)
        log["q"].append(np.array(state.q))
        log["qd"].append(qd)
        log["tip"].append(state.tip_pose[:3, 3] - centre)
        log["intended"].append(hand.intended(state.t).position_in_eye)
        log["tremor"].append(hand.tremor_at(state.t)[0])
        log["sclera"].append(np.array(state.sclera_force_in_base))
        log["port"].append(state.rcm_error)
        log["pivot"].append(s.pivot_offset)
        log["level"].append(s.cue)
        log["action"].append(s.action)
        log["resisting"].append(",".join(s.resisting))
        log["status"].append(loop.last.status)
        log["seconds"].append(loop.last_cpu_seconds)
        return qd

    wall0 = time.perf_counter()
    if record:
        sim.start_recording()
    sim.run(round(total / config.timestep) * config.timestep, controller=cycle, record=False)
    recording = sim.stop_recording() if record else None
    a = {k: np.array(v) for k, v in log.items()}
    run = CooperativeRun(trajectory.name, adaptive, a["t"], a["q"], a["qd"], a["tip"],
                         a["intended"], a["tremor"], a["sclera"], a["port"], a["pivot"],
                         a["level"], a["action"], a["resisting"], a["status"], a["seconds"],
                         config, coop, hand.params, time.perf_counter() - wall0)
    return run, recording, loop


class _Faulted:
    """A state whose FBG shifts pass through a fault function (the rest unchanged)."""

    def __init__(self, state, fault):
        self._state, self._fault = state, fault

    def __getattr__(self, name):
        return getattr(self._state, name)

    @property
    def fbg_shifts(self):
        return self._fault(self._state.t, np.array(self._state.fbg_shifts))


def band_power(x: np.ndarray, dt: float, band=TREMOR_BAND, segment: float = 1.0) -> float:
    """The power of ``x`` (N, 3) in ``band`` (Hz), summed over the axes: Welch's average of
    Hann-windowed periodograms of ``segment`` s, half overlapping, each segment's mean removed
    (m^2, the same scale for any signal, so a ratio of two is a power ratio)."""
    x = np.asarray(x, dtype=float)
    n = int(round(segment / dt))
    if len(x) < n:
        raise ValueError(f"x: need at least {n} samples for {segment} s segments (got {len(x)})")
    window = np.hanning(n)
    freqs = np.fft.rfftfreq(n, dt)
    inside = (freqs >= band[0]) & (freqs <= band[1])
    total, count = 0.0, 0
    for start in range(0, len(x) - n + 1, n // 2):
        seg = x[start:start + n]
        seg = (seg - seg.mean(axis=0)) * window[:, None]
        spectrum = np.fft.rfft(seg, axis=0)
        total += float(np.sum(np.abs(spectrum[inside]) ** 2))
        count += 1
    return total / (count * float(np.sum(window ** 2)))


def welch_spectrum(x: np.ndarray, dt: float, segment: float = 1.0):
    """The one-sided power spectral density of ``x`` (N, 3) summed over the axes, by the
    estimator of :func:`band_power` (Welch: Hann segments of ``segment`` s, half overlapping,
    each segment's mean removed): ``(frequencies Hz, density m^2/Hz)`` for x in m."""
    x = np.asarray(x, dtype=float)
    n = int(round(segment / dt))
    if len(x) < n:
        raise ValueError(f"x: need at least {n} samples for {segment} s segments (got {len(x)})")
    window = np.hanning(n)
    total, count = np.zeros(n // 2 + 1), 0
    for start in range(0, len(x) - n + 1, n // 2):
        seg = x[start:start + n]
        seg = (seg - seg.mean(axis=0)) * window[:, None]
        total += np.sum(np.abs(np.fft.rfft(seg, axis=0)) ** 2, axis=1)
        count += 1
    density = total * dt / (count * float(np.sum(window ** 2)))
    density[1:-1] *= 2.0  # one-sided: the negative frequencies' power
    return np.fft.rfftfreq(n, dt), density


@dataclass(frozen=True)
class CooperativeMetrics:
    """The summary of a cooperative run (SI units)."""

    name: str
    adaptive: bool
    duration: float
    tip_rms: float
    tip_max: float
    tremor_hand_rms: float
    tremor_tip_rms: float
    tremor_attenuation_db: float
    sclera_force_max: float
    sclera_bound: float
    time_above_bound: float
    sclera_max_over_bound: float
    rcm_max: float
    port_offset_max: float
    pivot_offset_max: float
    violations: dict
    violations_total: int
    refused_cycles: int
    resisting: dict
    statuses: dict
    controller_median: float
    controller_p99: float

    def row(self) -> dict:
        """The table's row in display units (um, mN, %, dB, us)."""
        return {
            "trajectory": self.name, "adaptive": "on" if self.adaptive else "off",
            "duration [s]": self.duration, "tip RMS [um]": self.tip_rms * 1e6,
            "tip max [um]": self.tip_max * 1e6,
            "tremor hand [um]": self.tremor_hand_rms * 1e6,
            "tremor tip [um]": self.tremor_tip_rms * 1e6,
            "tremor attenuation [dB]": self.tremor_attenuation_db,
            "sclera F max [mN]": self.sclera_force_max * 1e3,
            "above bound [%]": self.time_above_bound * 100.0,
            "max / bound": self.sclera_max_over_bound,
            "RCM max [um]": self.rcm_max * 1e6,
            "port offset max [um]": self.port_offset_max * 1e6,
            "violations": self.violations_total,
            "ctrl median [us]": self.controller_median * 1e6,
            "ctrl p99 [us]": self.controller_p99 * 1e6,
        }


def rcm_to_pivot(robot, q, pivot_offset) -> np.ndarray:
    """Distance (m) from each pivot (the trocar plus its offset, (N, 3)) to the shaft line of
    each configuration q (N, 7), in numpy from the link frames."""
    frames = robot.link_frames_batch(np.asarray(q, dtype=float))
    o = frames[:, TOOL_FRAME, :3, 3]
    u = frames[:, TOOL_FRAME, :3, 2]
    c = np.asarray(robot.eye.instrument_trocar_in_base) + np.asarray(pivot_offset)
    w = c - o
    return np.linalg.norm(w - np.einsum("ij,ij->i", w, u)[:, None] * u, axis=1)


def summarise_cooperative(robot, run: CooperativeRun) -> CooperativeMetrics:
    """The :class:`CooperativeMetrics` of a run."""
    dt = run.config.timestep
    err = np.linalg.norm(run.tip_in_eye - run.intended_in_eye, axis=1)
    deviation = run.tip_in_eye - run.intended_in_eye
    hand_power = band_power(run.tremor, dt)
    tip_power = band_power(deviation, dt)
    sclera = np.linalg.norm(run.sclera_force, axis=1)
    bound = run.cooperative.sclera_bound
    rcm = rcm_to_pivot(robot, run.q, run.pivot_offset)
    retina, lens, pipe = keepout_series(robot, run.q)
    c, eye = run.config, robot.eye
    joints = (run.q < robot.lower - TOLERANCE) | (run.q > robot.upper + TOLERANCE)
    speed = np.abs(run.qd) > robot.velocity_limit + TOLERANCE
    violations = {
        "rcm": int(np.sum(rcm > c.rcm_tolerance + TOLERANCE)),
        "retina": int(np.sum(retina < eye.retina_margin - TOLERANCE)),
        "lens": int(np.sum(lens < c.lens_clearance - TOLERANCE)),
        "light_pipe": int(np.sum(pipe < c.light_pipe_clearance - TOLERANCE)),
        "joint_limits": int(np.sum(joints.any(axis=1))),
        "joint_speed": int(np.sum(speed.any(axis=1))),
    }
    resisting: dict[str, int] = {}
    for entry in run.resisting:
        for name in filter(None, str(entry).split(",")):
            resisting[name] = resisting.get(name, 0) + 1
    statuses = {k: int(np.sum(run.statuses == k)) for k in np.unique(run.statuses)}
    return CooperativeMetrics(
        name=run.name, adaptive=run.adaptive, duration=float(run.t[-1] - run.t[0] + dt),
        tip_rms=float(np.sqrt(np.mean(err ** 2))), tip_max=float(err.max()),
        tremor_hand_rms=float(np.sqrt(np.mean(np.sum(run.tremor ** 2, axis=1)))),
        tremor_tip_rms=float(np.sqrt(hand_power and tip_power / hand_power)
                             * np.sqrt(np.mean(np.sum(run.tremor ** 2, axis=1)))),
        tremor_attenuation_db=float(10.0 * np.log10(hand_power / tip_power)),
        sclera_force_max=float(sclera.max()), sclera_bound=bound,
        time_above_bound=float(np.mean(sclera > bound)),
        sclera_max_over_bound=float(sclera.max() / bound),
        rcm_max=float(rcm.max()), port_offset_max=float(run.port_offset.max()),
        pivot_offset_max=float(np.linalg.norm(run.pivot_offset, axis=1).max()),
        violations=violations, violations_total=int(sum(violations.values())),
        refused_cycles=int(np.sum(run.actions == "hold")), resisting=resisting,
        statuses=statuses, controller_median=float(np.median(run.controller_seconds)),
        controller_p99=float(np.percentile(run.controller_seconds, 99)))
