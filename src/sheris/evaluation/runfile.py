"""An evaluated run as one object and one file: what the metrics and the report read.

An :class:`EvaluationRun` holds the simulation's (or, later, the robot's) :class:`Recording`,
the reference the tip was to follow at each recorded sample, the controller's per-cycle log,
the trajectory's name and description, the controller configuration and the robot's
parameters. A run just simulated and a run loaded from a file are the same object, so the
metrics and the report have one code path.

The file is a ``sheris.recording/1`` ``.npz`` (``Recording.load`` and any tool that reads
recordings open it) whose optional extras hold the arrays below and whose JSON ``meta`` holds
an ``evaluation`` table (:data:`FORMAT`, the trajectory, the controller configuration, the
robot). With N recorded samples and M controller cycles, all SI units, frame E = eye:

- ``extra/reference_position`` (N, 3) m, ``extra/reference_direction`` (N, 3) unit: the
  reference at the recorded instants (what the tracking errors compare against).
- ``extra/control_t`` (M,) s; ``extra/control_qd`` (M, 7) the command; ``extra/control_status``
  (M,) str (``ok``, ``relaxed``, ``safe_stop``, ``fault``, ``deadline``); ``extra/control_seconds`` (M,) the
  controller's wall time per cycle; ``extra/control_iterations`` (M,) QP iterations;
  ``extra/control_clearances`` (M, 4) m: RCM error, retina depth, lens and light-pipe gaps by
  the controller's own measure; ``extra/control_position_error`` (M,) m and
  ``extra/control_direction_error`` (M,) rad as the controller saw them;
  ``extra/control_target_position`` (M, 3) m and ``extra/control_target_direction`` (M, 3)
  (NaN in position-only mode): the targets it was given.
"""

from __future__ import annotations

import dataclasses
import hashlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..control import ControllerConfig
from ..control.constraints import Clearances
from ..model import params as model_params
from ..model.fields import ParameterError, Table
from ..sim.recording import EXTRA_PREFIX, Recording, UnreadableFile

FORMAT = "sheris.evaluation-run/1"
#: Controller statuses a cycle may report.
STATUSES = ("ok", "relaxed", "safe_stop", "fault", "deadline")
#: Columns of ``control_clearances``.
CLEARANCE_COLUMNS = Clearances._fields

#: ControlLog fields: (shape of one row, dtype kinds accepted, must be finite).
_CONTROL = {
    "t": ((), "f", True), "qd": ((7,), "f", True), "status": ((), "U", False),
    "seconds": ((), "f", True), "iterations": ((), "iu", False),
    "clearances": ((len(CLEARANCE_COLUMNS),), "f", False), "position_error": ((), "f", False),
    "direction_error": ((), "f", False), "target_position": ((3,), "f", True),
    "target_direction": ((3,), "f", False),
}
_REFERENCE = {"reference_position": ((3,), "f", True), "reference_direction": ((3,), "f", True)}


def _array(field: str, value, rows: int | None, shape: tuple, kinds: str,
           finite: bool) -> np.ndarray:
    """``value`` as a read-only array of ``rows`` rows (any number if None) of ``shape``."""
    a = np.array(value)
    if a.dtype.kind not in kinds:
        raise ValueError(f"{field}: expected dtype of kind {kinds!r} (got {a.dtype})")
    if a.ndim != 1 + len(shape) or a.shape[1:] != shape or rows not in (None, a.shape[0]):
        raise ValueError(f"{field}: expected shape {('M' if rows is None else rows, *shape)} "
                         f"(got {a.shape})")
    if finite and not np.all(np.isfinite(a)):
        raise ValueError(f"{field}: must be finite (got {int(np.sum(~np.isfinite(a)))} "
                         "non-finite values)")
    a.setflags(write=False)
    return a


def _control_arrays(arrays: dict, prefix: str) -> dict:
    """The controller log's arrays checked (one row per cycle, at least one cycle); errors name
    each field as ``prefix + name``."""
    out, rows = {}, None
    for name, (shape, kinds, finite) in _CONTROL.items():
        out[name] = _array(prefix + name, arrays[name], rows, shape, kinds, finite)
        rows = len(out[name]) if rows is None else rows
    if rows == 0:
        raise ValueError(f"{prefix}t: expected at least one cycle (got 0)")
    bad = sorted(set(out["status"].tolist()) - set(STATUSES))
    if bad:
        raise ValueError(f"{prefix}status: expected values in {list(STATUSES)} (got {bad[0]!r})")
    return out


@dataclass(frozen=True)
class ControlLog:
    """The controller's cycles (M of them), see the module doc for each array."""

    t: np.ndarray
    qd: np.ndarray
    status: np.ndarray
    seconds: np.ndarray
    iterations: np.ndarray
    clearances: np.ndarray
    position_error: np.ndarray
    direction_error: np.ndarray
    target_position: np.ndarray
    target_direction: np.ndarray

    def __post_init__(self):
        arrays = _control_arrays({name: getattr(self, name) for name in _CONTROL}, "control.")
        for name, a in arrays.items():
            object.__setattr__(self, name, a)

    def __len__(self) -> int:
        return int(self.t.shape[0])

    @classmethod
    def from_loop(cls, loop) -> ControlLog:
        """The log of a :class:`~sheris.control.modes.ControlLoop` (``keep_log`` on)."""
        log = loop.log
        if not log:
            raise ValueError("loop: its log is empty (was keep_log off, or did it never run?)")
        nan = np.full(3, np.nan)
        return cls(
            t=np.array([t for t, _, _, _ in log], dtype=float),
            qd=np.array([o.qd for _, o, _, _ in log], dtype=float),
            status=np.array([o.status for _, o, _, _ in log], dtype=str),
            seconds=np.array([s for _, _, s, _ in log], dtype=float),
            iterations=np.array([o.iterations for _, o, _, _ in log], dtype=np.int64),
            clearances=np.array([tuple(o.clearances) for _, o, _, _ in log], dtype=float),
            position_error=np.array([o.position_error for _, o, _, _ in log], dtype=float),
            direction_error=np.array([o.direction_error for _, o, _, _ in log], dtype=float),
            target_position=np.array([tg.position_in_eye for _, _, _, tg in log], dtype=float),
            target_direction=np.array([nan if tg.direction_in_eye is None
                                       else tg.direction_in_eye for _, _, _, tg in log],
                                      dtype=float))


@dataclass(frozen=True)
class TrajectoryInfo:
    """What the report says of the trajectory: name, description, duration (s) of the
    reference, the labels of its segments."""

    name: str
    description: str
    duration: float
    segment_labels: tuple[str, ...]

    @classmethod
    def of(cls, trajectory) -> TrajectoryInfo:
        return cls(str(trajectory.name), str(trajectory.description),
                   float(trajectory.duration), tuple(str(s) for s in trajectory.segment_labels))


def fingerprint(params) -> str:
    """A digest of a robot's parameters (its source path aside): two runs agree on the robot
    exactly when their fingerprints do."""
    text = repr(dataclasses.replace(params, source=""))
    return hashlib.sha256(text.encode("utf-8")).hexdigest()[:16]


@dataclass(frozen=True)
class RobotInfo:
    """The robot of a run: its name, :func:`fingerprint`, and the text of its parameter file
    (None when the parameters did not come from a file that still holds them)."""

    name: str
    fingerprint: str
    parameters: str | None

    @classmethod
    def of(cls, params) -> RobotInfo:
        text = None
        try:
            candidate = Path(params.source).read_text(encoding="utf-8")
            if model_params.loads(candidate, source=params.source) == params:
                text = candidate
        except (OSError, ValueError):
            pass  # not a file (an in-memory robot), unreadable, or edited since: not embedded
        return cls(params.name, fingerprint(params), text)


@dataclass(frozen=True)
class EvaluationRun:
    """One trajectory run: its trajectory, the :class:`Recording` (the simulation's channels,
    N samples), the reference at the recorded instants (N, 3) each, the controller's log, the
    controller configuration, the robot and the wall-clock time of the run (s)."""

    trajectory: TrajectoryInfo
    recording: Recording
    reference_position: np.ndarray
    reference_direction: np.ndarray
    control: ControlLog
    config: ControllerConfig
    robot_info: RobotInfo
    wall_seconds: float

    def __post_init__(self):
        for name, kind in (("trajectory", TrajectoryInfo), ("recording", Recording),
                           ("control", ControlLog), ("config", ControllerConfig),
                           ("robot_info", RobotInfo)):
            if not isinstance(getattr(self, name), kind):
                raise ValueError(f"{name}: expected a {kind.__name__} "
                                 f"(got {type(getattr(self, name)).__name__})")
        n = len(self.recording)
        if n < 2:
            raise ValueError(f"recording: expected at least 2 samples (got {n})")
        for name, (shape, kinds, finite) in _REFERENCE.items():
            object.__setattr__(self, name,
                               _array(name, getattr(self, name), n, shape, kinds, finite))

    # ---- the robot -------------------------------------------------------------------------
    def robot(self, given=None):
        """The robot the run was recorded with: built from the embedded parameters; without
        them, ``given`` (default: the reference robot). ``ValueError`` when ``given`` (or the
        reference) has other parameters than the run's."""
        from ..kinematics.robot import Robot

        info = self.robot_info
        if info.parameters is not None:
            robot = Robot(model_params.loads(info.parameters, source=f"<run {info.name}>"))
            if fingerprint(robot.params) != info.fingerprint:
                raise ValueError(f"evaluation.robot.fingerprint: does not match the embedded "
                                 f"parameters (got {info.fingerprint!r})")
            if given is not None and fingerprint(given.params) != info.fingerprint:
                raise ValueError(f"robot: the parameters of {given.params.source!r} differ from "
                                 f"those the run was recorded with ({info.name!r})")
            return robot
        robot = Robot.reference() if given is None else given
        if fingerprint(robot.params) != info.fingerprint:
            raise ValueError(f"robot: the run does not embed its robot's parameters, and "
                             f"{robot.params.source!r} is not that robot ({info.name!r}, "
                             f"fingerprint {info.fingerprint!r}); give its parameter file")
        return robot

    # ---- the file --------------------------------------------------------------------------
    def to_recording(self) -> Recording:
        """The run as a :class:`Recording` with its extras and ``meta['evaluation']``."""
        extra = {name: getattr(self, name) for name in _REFERENCE}
        extra.update({f"control_{name}": getattr(self.control, name) for name in _CONTROL})
        t = self.trajectory
        meta = dict(self.recording.meta)
        meta["evaluation"] = {
            "format": FORMAT,
            "trajectory": {"name": t.name, "description": t.description,
                           "duration": t.duration, "segment_labels": list(t.segment_labels)},
            "controller": dataclasses.asdict(self.config),
            "robot": dataclasses.asdict(self.robot_info),
            "wall_seconds": self.wall_seconds,
        }
        return dataclasses.replace(self.recording, meta=meta, extra=extra)

    def save(self, path: str | Path) -> Path:
        """Write the run to ``path`` (``.npz`` added if missing); returns the path written."""
        return self.to_recording().save(path)

    @classmethod
    def from_recording(cls, recording: Recording) -> EvaluationRun:
        """The run a :meth:`to_recording` recording holds; ``ValueError`` naming the field and
        the value when something is missing, of the wrong shape or of another version."""
        meta = dict(recording.meta)
        if "evaluation" not in meta:
            raise ValueError("evaluation: missing from the recording's meta (a recording, not "
                             "an evaluation run)")
        ev = Table(meta.pop("evaluation"), "evaluation")
        fmt = ev.raw("format", None)
        if fmt != FORMAT:
            raise ParameterError("evaluation.format", f"expected {FORMAT!r}", fmt)
        tr = ev.table("trajectory")
        labels = tr.raw("segment_labels")
        if not isinstance(labels, list) or not all(isinstance(s, str) for s in labels):
            raise ParameterError("evaluation.trajectory.segment_labels",
                                 "expected a list of strings", labels)
        description = tr.raw("description")
        if not isinstance(description, str):
            raise ParameterError("evaluation.trajectory.description", "expected a string",
                                 description)
        trajectory = TrajectoryInfo(tr.string("name"), description,
                                    tr.number("duration", positive=True), tuple(labels))
        tr.finish()
        controller = ev.raw("controller")
        if isinstance(controller, dict):  # a saved run states every field: none defaulted
            missing = [f.name for f in dataclasses.fields(ControllerConfig)
                       if f.name not in controller]
            if missing:
                raise ParameterError(f"evaluation.controller.{missing[0]}", "missing",
                                     has_value=False)
        config = ControllerConfig.from_dict(controller, "evaluation.controller")
        rb = ev.table("robot")
        parameters = rb.raw("parameters")
        if parameters is not None and not isinstance(parameters, str):
            raise ParameterError("evaluation.robot.parameters",
                                 "expected the parameter file's text or null", parameters)
        robot_info = RobotInfo(rb.string("name"), rb.string("fingerprint"), parameters)
        rb.finish()
        wall = ev.number("wall_seconds", nonnegative=True)
        ev.finish()

        extra = recording.extra
        for name in (*_REFERENCE, *(f"control_{n}" for n in _CONTROL)):
            if name not in extra:
                raise ValueError(f"{EXTRA_PREFIX}{name}: missing")
        control = ControlLog(**_control_arrays(
            {name: extra[f"control_{name}"] for name in _CONTROL}, f"{EXTRA_PREFIX}control_"))
        refs = {name: _array(EXTRA_PREFIX + name, extra[name], len(recording), *spec)
                for name, spec in _REFERENCE.items()}
        plain = dataclasses.replace(recording, meta=meta, extra={})
        return cls(trajectory, plain, refs["reference_position"], refs["reference_direction"],
                   control, config, robot_info, wall)

    @classmethod
    def load(cls, path: str | Path) -> EvaluationRun:
        """Read a run written by :meth:`save` (never unpickling); ``UnreadableFile`` (a
        ``ValueError``: "not a readable run file: <why> (got '<path>')", the why naming the
        field and the value) for a file that is not one: missing, empty, truncated or damaged,
        not an ``.npz``, a plain recording or another kind of ``.npz``."""
        try:
            return cls.from_recording(Recording.load(path))
        except UnreadableFile as exc:
            raise UnreadableFile("run file", path, exc.why) from None
        except ValueError as exc:
            raise UnreadableFile("run file", path, str(exc)) from None
