"""What a study runs for each sample: its cases (``[[cases]]``), each a mode with its options.

- ``trajectory``: the standard trajectories (``names``, default all of them) tracked under the
  constrained controller, as ``sheris evaluate`` does; ``settle`` (s) of hold after the end.
- ``teleop``: a device stream played through a teleoperation session (mapping, controller,
  force feedback): ``stream`` = ``circle``, ``square``, ``still`` (scripted) or
  ``adversarial`` (drawn per run: tremor, dropouts, NaNs, jumps, ...), ``duration`` (s).
- ``planned``: a trajectory planned and written by ``sheris plan -o FILE`` (``file``, relative
  to the study file), tracked like a standard one.

Each case gives the labels of its runs (``circle``, ``teleop-adversarial``, ``planned-<stem>``;
``label`` renames a teleop or planned case). A mode is a class with ``from_table(table,
base_dir)``, ``labels``, ``digest()`` and ``run(context, label) -> EvaluationRun``; adding one
(``cooperative``) is one entry of :data:`MODES`.
"""

from __future__ import annotations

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


@dataclass(frozen=True)
class TrajectoryCase:
    names: tuple[str, ...]
    settle: float = 0.5
    mode = "trajectory"

    @classmethod
    def from_table(cls, t: Table, base: Path) -> TrajectoryCase:
        from ..trajectories import STANDARD

        names = t.raw("names", list(STANDARD))
        if not isinstance(names, list) or not names:
            raise ParameterError(f"{t.path}.names", f"expected a non-empty array of "
                                 f"{list(STANDARD)}", names)
        for i, n in enumerate(names):
            if n not in STANDARD:
                raise ParameterError(f"{t.path}.names[{i}]", f"expected one of {list(STANDARD)}",
                                     n)
        case = cls(tuple(names), t.number("settle", 0.5, nonnegative=True))
        t.finish()
        return case

    @property
    def labels(self) -> tuple[str, ...]:
        return self.names

    def digest(self) -> str:
        return repr(self)

    def run(self, ctx: RunContext, label: str):
        from ..evaluation.runfile import fingerprint
        from ..trajectories import build

        key = ("trajectory", label, fingerprint(ctx.model_robot.params), ctx.config.timestep)
        if key not in ctx.cache:
            ctx.cache[key] = build(ctx.model_robot, label, dt=ctx.config.timestep)
        return track(ctx, ctx.cache[key], self.settle)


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
        return EvaluationRun(info, recording, ref_p, ref_d, control, ctx.config,
                             ctx.robot_info, wall)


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
        return track(ctx, ctx.cache[key], self.settle)


class Case(Protocol):
    """What a mode's class provides (each of :data:`MODES`)."""

    mode: str

    @classmethod
    def from_table(cls, t: Table, base: Path) -> Case: ...

    @property
    def labels(self) -> tuple[str, ...]: ...

    def digest(self) -> str: ...

    def run(self, ctx: RunContext, label: str): ...


#: The modes a case may name: adding one (``"cooperative": CooperativeCase``) is an entry here.
MODES: dict[str, type] = {"trajectory": TrajectoryCase, "teleop": TeleopCase,
                          "planned": PlannedCase}
