"""Running a study: the runs not yet done in its directory, on the chosen engine, each stored
as it finishes; Ctrl-C stops it with what was done kept (the next start resumes)."""

from __future__ import annotations

import time
from dataclasses import dataclass, field

from . import engines
from .store import StudyDir
from .task import run_id


@dataclass
class StudyRun:
    """What a call of :func:`run_study` did: the records of every done run (``{id: record}``),
    how many were done before (skipped) and now, whether Ctrl-C stopped it, its wall time (s)."""

    directory: StudyDir
    records: dict = field(default_factory=dict)
    skipped: int = 0
    computed: int = 0
    interrupted: bool = False
    seconds: float = 0.0


def run_study(study, out, *, workers: int = 1, ray: str | None = None,
              on_start=None, on_result=None) -> StudyRun:
    """Run ``study`` into the directory ``out``: ``workers`` local processes (1: this process)
    or Ray at ``ray`` (``"local"``: a local cluster of ``workers`` CPUs). ``on_start(todo,
    skipped)`` once the runs to do are known, ``on_result(record)`` after each is stored."""
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ValueError(f"--workers: expected an integer >= 1 (got {workers!r})")
    directory = StudyDir(out, study)
    keys = [(label, k) for k in range(study.samples) for label in study.labels]
    outcome = StudyRun(directory)
    outcome.records = directory.done(run_id(label, k) for label, k in keys)
    outcome.skipped = len(outcome.records)
    todo = [(label, k) for label, k in keys if run_id(label, k) not in outcome.records]
    if on_start is not None:
        on_start(len(todo), outcome.skipped)

    def store(result) -> None:
        directory.write(result)
        outcome.records[result.record["id"]] = result.record
        outcome.computed += 1
        if on_result is not None:
            on_result(result.record)

    t0 = time.perf_counter()
    try:
        if ray is not None:
            engines.ray_engine(study, todo, store, ray, workers)
        elif workers == 1 or len(todo) <= 1:
            engines.serial(study, todo, store)
        else:
            engines.pool(study, todo, store, min(workers, len(todo)))
    except KeyboardInterrupt:
        outcome.interrupted = True
    outcome.seconds = time.perf_counter() - t0
    return outcome


def keep_run_files(study, directory: StudyDir, rids) -> list[str]:
    """Give the runs ``rids`` (done, by their records) their run files: a run whose file was not
    kept (``keep_runs``) is run again here, which reproduces it (its numbers depend on the
    study, the sample and the label only); ``ValueError`` if the run's metrics come out
    otherwise than its record says. Returns the ids run again."""
    from .record import TIMING
    from .task import run_task

    again = []
    for rid in rids:
        record = directory.load_record(rid)
        if record is None or record.get("file") or record.get("error"):
            continue
        result = run_task(study, record["label"], record["sample"], keep=True)

        def behaviour(r):
            return {k: v for k, v in (r.get("metrics") or {}).items() if k not in TIMING}

        if behaviour(result.record) != behaviour(record) or result.data is None:
            raise ValueError(f"{rid}: run again, its metrics differ from its record's (was "
                             "the study's code or robot changed since it ran?)")
        directory.write(result)
        again.append(rid)
    return again
