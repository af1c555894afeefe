"""What a study runs for each sample: its cases (``[[cases]]``), each a mode with its options.

- ``trajectory``: the standard trajectories (``names``, default all of them) tracked under the
  constrained controller, as ``sheris evaluate`` does; ``settle`` (s) of hold after the end.
- ``teleop``: a device stream played through a teleoperation session (mapping, controller,
  force feedback): ``stream`` = ``circle``, ``square``, ``still`` (scripted) or
  ``adversarial`` (drawn per run: tremor, dropouts, NaNs, jumps, ...), ``duration`` (s).
- ``planned``: a trajectory planned and written by ``sheris plan -o FILE`` (``file``, relative
  to the study file), tracked like a standard one.
- ``cooperative``: the simulated surgeon's hand on the handle along standard trajectories
  (``names``, default all), as ``sheris evaluate --mode cooperative`` runs it: ``adaptive``
  (the sclera-force term on, the default, or off), ``settle`` (s), ``eye_rotation`` (the eye
  free to turn under the surgeon's load on it, the default, unless the study varies
  ``sim.eye_rotation``), ``[cases.cooperative]`` (``CooperativeConfig`` fields) and
  ``[cases.surgeon]`` (``SurgeonParams`` fields). Scored on the cooperative goals
  (:data:`sheris.study.record.MODE_GOALS`); its runs need at least 1 s (the tremor's spectrum).

Each case gives the labels of its runs (``circle``, ``teleop-adversarial``, ``planned-<stem>``,
``cooperative-circle`` or ``cooperative-off-circle``; ``label`` renames a teleop or planned
case, and is the prefix of a cooperative one's). A mode is a class with ``from_table(table,
base_dir)``, ``labels``, ``digest()`` and ``run(context, label) -> (EvaluationRun, metrics)``;
adding one is one entry of :data:`MODES`.
"""

from __future__ import annotations

import dataclasses
import hashlib
import re
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

import numpy as np

from ..model.fields import ParameterError, Table

_LABEL = re.compile(r"^[A-Za-z0-9_][A-Za-z0-9_.-]*$")
STREAMS = ("circle", "square", "still", "adversarial")


@dataclass
class RunContext:
    """What a run needs: the simulated (true) robot, the robot the controller knows, the
    controller configuration, the simulation options (noise seed drawn), the run's own
    generator, the cap on its simulated time (s) and a cache for what is the same in every
    run of a worker (built trajectories)."""

    true_robot: object
    model_robot: object
    nominal_robot: object
    config: object
    sim_options: object
    rng: np.random.Generator
    duration: float | None
    cache: dict
    robot_info: object  # the run file's RobotInfo of the simulated robot
    varied: tuple = ()  # the study's varied fields ("sim.eye_rotation", ...)


def _label(t: Table, default: str) -> str:
    label = t.string("label", default)
    if not _LABEL.match(label):
        raise ParameterError(f"{t.path}.label", "expected letters, digits, '_', '-' or '.'",
                             label)
    return label


def track(ctx: RunContext, trajectory, settle: float):
    """Track ``trajectory`` (built for the controller's robot) under the controller on the
    simulated robot; the held reference after its end for ``settle`` s, the whole capped at
    ``ctx.duration``. The run embeds the simulated robot (its metrics are the real tool's)."""
    from ..control import Controller
    from ..control.modes import ControlLoop, TrajectoryMode
    from ..evaluation.runfile import ControlLog, EvaluationRun, TrajectoryInfo
    from ..sim import Simulation

    options = ctx.sim_options
    sim = Simulation(ctx.true_robot, options)
    sim.reset(trajectory.q_start)
    loop = ControlLoop(Controller(ctx.model_robot, ctx.config),
                       TrajectoryMode(trajectory, start_time=0.0))
    total = trajectory.duration + settle
    if ctx.duration is not None:
        total = min(total, ctx.duration)
    wall0 = time.perf_counter()
    sim.start_recording()
    steps = max(1, int(round(total / options.timestep)))
    sim.run(steps * options.timestep, controller=loop, record=False)
    recording = sim.stop_recording()
    wall = time.perf_counter() - wall0
    ref_p, ref_d = trajectory.reference(recording.t)
    return EvaluationRun(TrajectoryInfo.of(trajectory), recording, ref_p, ref_d,
                         ControlLog.from_loop(loop), ctx.config, ctx.robot_info, wall)


def scored(ctx: RunContext, run):
    """``(run, its tracking metrics)``."""
    from .record import run_metrics

    return run, run_metrics(ctx.true_robot, ctx.model_robot, run)


def _standard_names(t: Table) -> tuple[str, ...]:
    from ..trajectories import STANDARD

    names = t.raw("names", list(STANDARD))
    if not isinstance(names, list) or not names:
        raise ParameterError(f"{t.path}.names", f"expected a non-empty array of "
                             f"{list(STANDARD)}", names)
    for i, n in enumerate(names):
        if n not in STANDARD:
            raise ParameterError(f"{t.path}.names[{i}]", f"expected one of {list(STANDARD)}", n)
    if len(set(names)) != len(names):
        raise ParameterError(f"{t.path}.names", "names a trajectory twice", names)
    return tuple(names)


def _standard(ctx: RunContext, name: str):
    """Standard trajectory ``name`` built for the controller's robot (once per worker)."""
    from ..evaluation.runfile import fingerprint
    from ..trajectories import build

    key = ("trajectory", name, fingerprint(ctx.model_robot.params), ctx.config.timestep)
    if key not in ctx.cache:
        ctx.cache[key] = build(ctx.model_robot, name, dt=ctx.config.timestep)
    return ctx.cache[key]


@dataclass(frozen=True)
class TrajectoryCase:
    names: tuple[str, ...]
    settle: float = 0.5
    mode = "trajectory"

    @classmethod
    def from_table(cls, t: Table, base: Path) -> TrajectoryCase:
        case = cls(_standard_names(t), t.number("settle", 0.5, nonnegative=True))
        t.finish()
        return case

    @property
    def labels(self) -> tuple[str, ...]:
        return self.names

    def digest(self) -> str:
        return repr(self)

    def run(self, ctx: RunContext, label: str):
        return scored(ctx, track(ctx, _standard(ctx, label), self.settle))


@dataclass(frozen=True)
class TeleopCase:
    stream: str
    duration: float
    label: str
    mode = "teleop"

    @classmethod
    def from_table(cls, t: Table, base: Path) -> TeleopCase:
        stream = t.string("stream", choices=STREAMS)
        case = cls(stream, t.number("duration", 2.0, positive=True),
                   _label(t, f"teleop-{stream}"))
        t.finish()
        return case

    @property
    def labels(self) -> tuple[str, ...]:
        return (self.label,)

    def digest(self) -> str:
        return repr(self)

    def run(self, ctx: RunContext, label: str):
        from ..evaluation.runfile import ControlLog, EvaluationRun, TrajectoryInfo
        from ..sim import Simulation
        from ..teleop import StreamPlayer, TeleopSession, scripted_stream
        from ..teleop.fuzz import adversarial_stream
    
        options = ctx.sim_options
        duration = self.duration if ctx.duration is None else min(self.duration, ctx.duration)
        samples = (adversarial_stream(ctx.rng, duration, 1.0 / ctx.config.timestep)
                   if self.stream == "adversarial" else scripted_stream(self.stream, duration))
        session = TeleopSession(ctx.model_robot, controller_config=ctx.config,
                                sim_options=options)
        if ctx.true_robot is not ctx.model_robot:  # the controller's model, the real robot
            q0 = session.sim.state().q
            session.sim = Simulation(ctx.true_robot, options)
            session.restart(q0, seed=options.seed)
        session.loop.keep_log = True
        player = StreamPlayer(samples)
        steps = int(round(duration / options.timestep))
        wall0 = time.perf_counter()
        session.sim.start_recording()
        for _ in range(steps):
            session.play(player)
        recording = session.sim.stop_recording()
        wall = time.perf_counter() - wall0
        control = ControlLog.from_loop(session.loop)
        # the reference: the mapping's target of the latest cycle at each recorded instant
        i = np.clip(np.searchsorted(control.t, recording.t, side="right") - 1, 0, len(control) - 1)
        ref_p = control.target_position[i]
        ref_d = control.target_direction[i]
        own = ~np.all(np.isfinite(ref_d), axis=1)  # no direction asked: the tip's own
        ref_d = np.where(own[:, None], recording.tip_pose[:, :3, 2], ref_d)
        info = TrajectoryInfo(label, f"teleoperation, {self.stream} device stream", duration, ())
        return scored(ctx, EvaluationRun(info, recording, ref_p, ref_d, control, ctx.config,
                                         ctx.robot_info, wall))


@dataclass(frozen=True)
class PlannedCase:
    file: str
    label: str
    settle: float
    planned: object  # the PlannedFile, read when the study is
    mode = "planned"

    @classmethod
    def from_table(cls, t: Table, base: Path) -> PlannedCase:
        from ..planning.export import load_planned

        name = t.string("file")
        path = base / name
        try:
            planned = load_planned(path)
        except ValueError as exc:
            raise ParameterError(f"{t.path}.file", str(exc), str(path)) from None
        case = cls(str(path), _label(t, f"planned-{Path(name).stem}"),
                   t.number("settle", 0.5, nonnegative=True), planned)
        t.finish()
        return case

    @property
    def labels(self) -> tuple[str, ...]:
        return (self.label,)

    def digest(self) -> str:
        h = hashlib.sha256(np.ascontiguousarray(self.planned.q).tobytes())
        return f"planned {self.label} {self.settle} {h.hexdigest()}"

    def run(self, ctx: RunContext, label: str):
        key = ("planned", label)
        if key not in ctx.cache:  # planned for the robot file: its tip path is the reference
            ctx.cache[key] = self.planned.trajectory(ctx.nominal_robot, label)
        return scored(ctx, track(ctx, ctx.cache[key], self.settle))


@dataclass(frozen=True)
class CooperativeCase:
    names: tuple[str, ...]
    adaptive: bool
    settle: float
    eye_rotation: bool
    prefix: str
    cooperative: object  # CooperativeConfig
    surgeon: object  # SurgeonParams
    mode = "cooperative"
    #: The shortest run whose metrics exist (s): the tremor's Welch segments are 1 s long.
    min_duration = 1.0

    @classmethod
    def from_table(cls, t: Table, base: Path) -> CooperativeCase:
        from ..control.cooperative import CooperativeConfig

        names = _standard_names(t)
        adaptive = t.raw("adaptive", True)
        if not isinstance(adaptive, bool):
            raise ParameterError(f"{t.path}.adaptive", "expected true or false", adaptive)
        eye = t.raw("eye_rotation", True)
        if not isinstance(eye, bool):
            raise ParameterError(f"{t.path}.eye_rotation", "expected true or false", eye)
        settle = t.number("settle", 0.5, nonnegative=True)
        prefix = _label(t, "cooperative" if adaptive else "cooperative-off")
        coop = t.raw("cooperative", {})
        if not isinstance(coop, dict):
            raise ParameterError(f"{t.path}.cooperative", "expected a table", coop)
        if "adaptive" in coop or "timestep" in coop:
            raise ParameterError(f"{t.path}.cooperative", "adaptive is the case's own option "
                                 "and the timestep the controller's", coop)
        config = CooperativeConfig.from_dict(coop, f"{t.path}.cooperative")
        surgeon = _surgeon(t.raw("surgeon", {}), f"{t.path}.surgeon")
        t.finish()
        return cls(names, adaptive, settle, eye, prefix, config, surgeon)

    @property
    def labels(self) -> tuple[str, ...]:
        return tuple(f"{self.prefix}-{n}" for n in self.names)

    def digest(self) -> str:
        return repr(self)

    def run(self, ctx: RunContext, label: str):
        from .cooperative import run_cooperative_case
        from .record import cooperative_metrics

        name = self.names[self.labels.index(label)]
        if self.eye_rotation and "sim.eye_rotation" not in ctx.varied:
            ctx = dataclasses.replace(ctx, sim_options=dataclasses.replace(
                ctx.sim_options, eye_rotation=True))
        seed = int(ctx.rng.integers(0, 2 ** 63))
        run, evaluation = run_cooperative_case(
            ctx, _standard(ctx, name), adaptive=self.adaptive, cooperative=self.cooperative,
            surgeon=self.surgeon, settle=self.settle, seed=seed, label=label)
        return evaluation, cooperative_metrics(ctx.true_robot, run)


def _surgeon(data, path: str):
    """``SurgeonParams`` from a ``[cases.surgeon]`` table (``ParameterError`` naming
    ``path.<field>`` and the value)."""
    from ..evaluation.surgeon import SurgeonParams

    if not isinstance(data, dict):
        raise ParameterError(path, "expected a table", data)
    fields = {f.name: f for f in dataclasses.fields(SurgeonParams)}
    values = {}
    for key, value in data.items():
        if key not in fields:
            raise ParameterError(f"{path}.{key}", f"unknown field, expected one of "
                                 f"{sorted(fields)}", value)
        if key.endswith("_direction"):
            if not isinstance(value, list) or len(value) != 3 or not all(
                    isinstance(x, (int, float)) and not isinstance(x, bool) for x in value):
                raise ParameterError(f"{path}.{key}", "expected an array of 3 numbers", value)
            value = tuple(float(x) for x in value)
        elif not isinstance(value, (int, float)) or isinstance(value, bool):
            raise ParameterError(f"{path}.{key}", "expected a number", value)
        values[key] = value
    try:
        return SurgeonParams(**values)
    except ParameterError as exc:
        raise ParameterError(f"{path}.{exc.field}", str(exc).split(": ", 1)[1]
                             .rsplit(" (got", 1)[0], exc.value) from None


class Case(Protocol):
    """What a mode's class provides (each of :data:`MODES`)."""

    mode: str

    @classmethod
    def from_table(cls, t: Table, base: Path) -> Case: ...

    @property
    def labels(self) -> tuple[str, ...]: ...

    def digest(self) -> str: ...

    def run(self, ctx: RunContext, label: str): ...


#: The modes a case may name.
MODES: dict[str, type] = {"trajectory": TrajectoryCase, "teleop": TeleopCase,
                          "planned": PlannedCase, "cooperative": CooperativeCase}
