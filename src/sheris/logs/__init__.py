"""Logs in MCAP with ROS 2 schemas: a run as the ROS 2 topics of ``sheris serve``, which
Foxglove, rosbags and the ROS 2 tools open (docs/viewing.md, "Logs").

- :func:`write_recording`, :func:`write_run`: a simulated run (a ``Recording``, or an
  evaluated ``EvaluationRun``) to an ``.mcap`` file.
- :func:`read_recording`, :func:`read_run`: back, for ``sheris report FILE.mcap``.
- :class:`~sheris.logs.live.LiveRecorder`: ``sheris serve``'s live topics as they are written.
"""

from __future__ import annotations

from pathlib import Path

from .reader import read_recording, read_run
from .topics import NAMESPACE, TOPICS
from .writer import FORMAT, McapLog


def write_recording(path, robot, recording, *, control=None, namespace: str = NAMESPACE,
                    option: str = "path") -> Path:
    """Write a :class:`~sheris.sim.recording.Recording` (and the controller's
    :class:`~sheris.evaluation.runfile.ControlLog`, if given) to the MCAP file ``path``;
    returns the path. ``ValueError`` naming ``option`` if the file cannot be written."""
    from .topics import write_recording as write

    with McapLog(path, option=option) as log:
        write(log, robot, recording, control=control, namespace=namespace)
    return Path(path)


def write_run(path, robot, run, *, namespace: str = NAMESPACE, option: str = "path") -> Path:
    """Write an :class:`~sheris.evaluation.runfile.EvaluationRun` (recording, reference,
    controller log, and the run's description as metadata: what ``read_run`` needs)."""
    from .topics import write_recording as write

    with McapLog(path, option=option) as log:
        write(log, robot, run.recording, control=run.control,
              reference=(run.reference_position, run.reference_direction),
              namespace=namespace, meta=run.to_recording().meta)
    return Path(path)


__all__ = ["FORMAT", "NAMESPACE", "TOPICS", "McapLog", "read_recording", "read_run",
           "write_recording", "write_run"]
