"""``--mcap``: a run written as an MCAP log of ROS 2 topics (:mod:`sheris.logs`), for
``sheris sim``, ``teleop``, ``evaluate`` (a directory: one ``<trajectory>.mcap`` per run, as
``--save-runs``) and ``serve`` (the live topics). An existing file is replaced, as ``--record``
replaces its ``.npz``; the path is checked writable before the run starts."""

from __future__ import annotations

from .outputs import output_directory, output_file

OPTION = "--mcap"


def add_mcap_option(p, *, directory: bool = False) -> None:
    """Add ``--mcap FILE`` (or ``--mcap DIR`` with ``directory``) to the parser ``p``."""
    if directory:
        p.add_argument(OPTION, metavar="DIR", default=None,
                       help="also write each trajectory's run to DIR/<name>.mcap: ROS 2 topics "
                       "(ros2msg schemas, CDR) that Foxglove and rosbags open, and `sheris "
                       "report` reads (docs/viewing.md)")
    else:
        p.add_argument(OPTION, metavar="FILE", default=None,
                       help="also write the run to FILE (.mcap): ROS 2 topics (ros2msg schemas, "
                       "CDR) that Foxglove and rosbags open (docs/viewing.md)")


def mcap_path(args, *, directory: bool = False):
    """The ``--mcap`` path, checked writable now (a directory created); None if not given."""
    value = getattr(args, "mcap", None)
    if directory:
        return output_directory(OPTION, value)
    return output_file(OPTION, value, suffix=".mcap")


def write_mcap(path, robot, recording, control=None) -> str:
    """Write a recording (and the controller's log) to ``path``; returns the path written."""
    from ..logs import write_recording

    return str(write_recording(path, robot, recording, control=control, option=OPTION))


def record_live(path, node):
    """A :class:`~sheris.logs.live.LiveRecorder` of ``sheris serve``'s robot node into
    ``path`` (None without ``--mcap``)."""
    if path is None:
        return None
    if not hasattr(node, "extra_topics"):
        raise ValueError(f"{OPTION}: records the robot node's topics; not with --driver "
                         f"(got {str(path)!r})")
    from ..logs.live import LiveRecorder

    return LiveRecorder.attach(path, node, option=OPTION)
