"""One study run as an independent task: ``run_task(study, label, k)`` builds sample ``k``,
runs case ``label`` on it and returns its record and its run file's bytes. The same function
on every engine (in this process, a process pool, Ray): its result depends on its arguments
only (:mod:`sheris.study.sample`).

A task never raises for the run's sake: a run that fails (an unreachable trajectory on a
drawn robot, say) is a record with its ``error`` and no file, which fails every goal.
"""

from __future__ import annotations

import dataclasses
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .record import FORMAT, passed, plain
from .sample import build, robot_info, run_seeds

#: What a worker process keeps between its tasks, per study digest: the nominal robot and the
#: trajectories built for the controller's robot (the same for every run of a study).
_CACHE: dict = {}


@dataclass(frozen=True)
class RunResult:
    """A finished run: its JSON record and its run file (``.npz`` bytes; None if it failed)."""

    record: dict
    data: bytes | None


def run_id(label: str, k: int) -> str:
    """The name of a run (and of its files): ``<label>-<k, 5 digits>``."""
    return f"{label}-{k:05d}"


def _nominal_robot(study, cache):
    from ..kinematics.robot import Robot
    from ..model import params as model_params

    if "nominal" not in cache:
        cache["nominal"] = Robot(model_params.loads(study.robot_text, source=study.robot_source))
    return cache["nominal"]


def keeps_file(study, record: dict) -> bool:
    """Whether the run of ``record`` keeps its run file while the study runs (``keep_runs``)."""
    if study.keep_runs == "worst":
        return False
    return study.keep_runs == "all" or not all(passed(record).values())


def run_task(study, label: str, k: int, keep: bool | None = None) -> RunResult:
    """Run ``label`` on sample ``k`` of ``study``; see the module doc. ``keep``: write its run
    file (None: as the study's ``keep_runs`` says)."""
    from ..kinematics.robot import Robot
    from ..sim import SimOptions
    from .modes import RunContext

    wall0, cpu0 = time.perf_counter(), time.process_time()
    cache = _CACHE.setdefault(study.digest, {})
    rid = run_id(label, k)
    case = study.case(label)
    record = {"format": FORMAT, "id": rid, "label": label, "mode": case.mode, "sample": k,
              "values": None, "metrics": None, "error": None, "file": None}
    data = None
    try:
        sample = build(study, k)
        record["values"] = plain(sample.values)
        nominal = _nominal_robot(study, cache)
        varied = any(v.domain == "robot" for v in study.vary)
        true_robot = Robot(sample.robot_params) if varied else nominal
        model = nominal if study.controller_model == "nominal" else true_robot
        noise, run_ss = run_seeds(study.seed, k, study.labels.index(label))
        options = SimOptions(timestep=sample.config.timestep, seed=noise, plant=sample.plant,
                             **sample.sim)
        ctx = RunContext(true_robot, model, nominal, sample.config, options,
                         np.random.default_rng(run_ss), study.duration, cache,
                         robot_info(sample), tuple(v.field for v in study.vary))
        run, metrics = case.run(ctx, label)
        record["metrics"] = plain(metrics)
        if not (keeps_file(study, record) if keep is None else keep):
            _timing(record, wall0, cpu0)
            return RunResult(record, None)
        meta = dict(run.recording.meta)
        meta["study"] = {"name": study.name, "digest": study.digest, "id": rid,
                         "label": label, "sample": k, "values": record["values"]}
        run = dataclasses.replace(run, recording=dataclasses.replace(run.recording, meta=meta))
        with tempfile.TemporaryDirectory(prefix="sheris-study-") as tmp:
            data = run.save(Path(tmp) / f"{rid}.npz").read_bytes()
        record["file"] = f"{rid}.npz"
    except Exception as exc:  # noqa: BLE001: any failure of one run is that run's result
        record["error"] = f"{type(exc).__name__}: {exc}"
        data = None
    _timing(record, wall0, cpu0)
    return RunResult(record, data)


def _timing(record: dict, wall0: float, cpu0: float) -> None:
    """The task's wall and CPU seconds (this process's: the host's share, not the run's)."""
    record["wall_seconds"] = time.perf_counter() - wall0
    record["cpu_seconds"] = time.process_time() - cpu0
