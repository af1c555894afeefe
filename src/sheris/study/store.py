"""A study's output directory: its runs written as they finish, so that a study stopped at any
moment resumes where it stopped.

Layout of DIR: ``study.json`` (which study: its name, digest and file text), ``runs/<id>.npz``
(the run file, ``sheris report`` and ``sheris view`` read it) and ``runs/<id>.json`` (its
record, :mod:`sheris.study.record`), then ``summary.json`` and ``report.html`` at the end. Each
file is written to a temporary name beside it and renamed into place (atomic on POSIX), the
run file before its record: a run is done exactly when its record reads, and a run killed
half-way leaves at most a stray temporary file, removed on the next start.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

STUDY_FORMAT = "sheris.study-dir/1"


def write_atomic(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` through a temporary file and a rename."""
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    with open(tmp, "wb") as fh:
        fh.write(data)
    os.replace(tmp, path)


class StudyDir:
    """The output directory of ``study`` (created; ``ValueError`` naming ``-o`` if it holds
    another study's runs)."""

    def __init__(self, path, study, option: str = "-o"):
        self.path = Path(path)
        self.runs = self.path / "runs"
        self.runs.mkdir(parents=True, exist_ok=True)
        head = self.path / "study.json"
        if head.exists():
            try:
                old = json.loads(head.read_text(encoding="utf-8"))
            except (OSError, ValueError):
                old = {}
            if old.get("digest") != study.digest:
                raise ValueError(f"{option}: the directory holds the runs of another study "
                                 f"({old.get('name')!r}, digest {old.get('digest')!r}; this "
                                 f"one is {study.digest!r}): give a new directory "
                                 f"(got {str(self.path)!r})")
        else:
            write_atomic(head, json.dumps({
                "format": STUDY_FORMAT, "name": study.name, "digest": study.digest,
                "samples": study.samples, "labels": list(study.labels),
                "robot": study.robot_source, "study": study.text}, indent=2).encode("utf-8"))
        for stray in self.runs.glob(".*.tmp-*"):  # left by a run killed while it was written
            stray.unlink(missing_ok=True)

    def record_path(self, rid: str) -> Path:
        return self.runs / f"{rid}.json"

    def load_record(self, rid: str) -> dict | None:
        """The record of run ``rid`` if it is done (its record reads, its file exists)."""
        try:
            record = json.loads(self.record_path(rid).read_text(encoding="utf-8"))
        except (OSError, ValueError):
            return None
        if record.get("id") != rid:
            return None
        if record.get("file") and not (self.runs / record["file"]).exists():
            return None
        return record

    def done(self, rids) -> dict:
        """``{id: record}`` of the runs of ``rids`` already done."""
        out = {}
        for rid in rids:
            record = self.load_record(rid)
            if record is not None:
                out[rid] = record
        return out

    def write(self, result) -> None:
        """Store a :class:`~sheris.study.task.RunResult`: the run file, then its record."""
        record = result.record
        if result.data is not None:
            write_atomic(self.runs / record["file"], result.data)
        write_atomic(self.record_path(record["id"]),
                     json.dumps(record, indent=1).encode("utf-8"))

    def run_file(self, rid: str) -> Path:
        return self.runs / f"{rid}.npz"
