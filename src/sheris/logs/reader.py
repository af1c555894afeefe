"""A sheris MCAP log read back into a :class:`~sheris.sim.recording.Recording` (and, for an
evaluated run, an :class:`~sheris.evaluation.runfile.EvaluationRun`): what ``sheris report``
reads.

The channels come back from the topics of :mod:`.topics` (SI units): ``t`` from the log time of
``measured_js`` (ns), ``q`` and ``qd`` from it, ``q_cmd`` from ``setpoint_js``' velocity,
``tip_pose`` from ``sim/tip_pose``, ``rcm_error`` from ``clearances``, the true forces,
``fbg`` and ``eye_rotation`` from theirs; an evaluated run's reference and controller log from
``reference`` and ``controller/...``. Every value but the times (integer ns) is stored as its
float64, so it reads back bit for bit. The fixed-shape messages are unpacked with the layout
they were written with (each message checked against it: size, names, frame), which reads
some 1e6 messages/s; the test suite decodes them with rosbags and mcap-ros2-support too.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ..sim.recording import UnreadableFile
from . import encode
from .topics import (CLEARANCE_COLUMNS, CYCLE_COLUMNS, NAMESPACE, PACKED, UNSTAMPED, packers,
                     topic_name)
from .writer import FORMAT, METADATA

_STREAMS = ("measured_js", "setpoint_js", "sim/tip_pose", "clearances", "sim/measured_cf",
            "sim/sclera/measured_cf", "fbg/measured", "sim/eye_rotation")
_RUN = ("reference", "controller/cycle", "controller/status")
_MAGIC = b"\x89MCAP0\r\n"


def _metadata(reader) -> dict:
    for record in reader.iter_metadata():
        if record.name == METADATA:
            data = dict(record.metadata)
            if data.get("format") != FORMAT:
                raise ValueError(f"format: expected {FORMAT!r} (got {data.get('format')!r})")
            try:
                return {k: json.loads(v) for k, v in data.items() if k != "format"}
            except json.JSONDecodeError as exc:
                raise ValueError(f"metadata: not valid JSON ({exc})") from None
    raise ValueError(f"metadata: no {METADATA!r} record (not a log written by sheris)")


def _collect(path: Path):
    """The ``sheris`` metadata, and per topic of interest its (log times, data) in time order."""
    from mcap.exceptions import McapError
    from mcap.reader import make_reader

    try:
        fh = open(path, "rb")
    except OSError as exc:
        raise ValueError(f"cannot open: {exc.strerror or exc}") from None
    with fh:
        magic = fh.read(len(_MAGIC))
        if not magic:
            raise ValueError("the file is empty")
        if magic != _MAGIC:
            raise ValueError("not an MCAP file")
        fh.seek(0)
        try:
            reader = make_reader(fh)
            meta = _metadata(reader)
            ns = meta.get("namespace", NAMESPACE)
            wanted = {topic_name(ns, name): name for name in (*_STREAMS, *_RUN)}
            got: dict[str, tuple[list, list]] = {name: ([], []) for name in wanted.values()}
            for _, channel, message in reader.iter_messages(topics=list(wanted),
                                                            log_time_order=False):
                times, datas = got[wanted[channel.topic]]
                times.append(message.log_time)
                datas.append(message.data)
        except McapError as exc:
            raise ValueError(f"damaged MCAP ({type(exc).__name__}: {exc})") from None
        except ValueError:
            raise
        except Exception as exc:  # noqa: BLE001 - the mcap, lz4 and zstd layers on damaged
            # bytes raise nearly anything (RuntimeError, struct.error, EOFError, KeyError...):
            # for a file, every one of them means "truncated or damaged", never a traceback
            raise ValueError(f"truncated or damaged ({type(exc).__name__}: {exc})") from None
    ordered = {}
    for name, (times, datas) in got.items():
        order = np.argsort(np.array(times, dtype=np.int64), kind="stable")
        ordered[name] = (np.array(times, dtype=np.int64)[order], [datas[i] for i in order])
    return meta, ordered


def _values(name: str, datas, pk) -> np.ndarray:
    """The values of a fixed-shape topic's messages (the stamp dropped)."""
    key = PACKED[name]
    values = encode.unpack(pk[key], datas)
    if values is None:
        raise ValueError(f"{name}: messages not in the layout sheris writes (another robot's "
                         "joints, frame or size)")
    return values if name in UNSTAMPED else values[:, 2:]


def read_recording(path: str | Path):
    """The :class:`~sheris.sim.recording.Recording` of a log (an evaluated run's extras and
    ``meta['evaluation']`` included). ``UnreadableFile`` ("not a readable log: <why>") for a
    file that is not one: missing, empty, not an MCAP, damaged, not written by sheris, or
    missing a topic."""
    from ..sim.recording import Recording

    path = Path(path)
    try:
        meta, got = _collect(path)
        names = meta.get("joint_names")
        if not (isinstance(names, list) and len(names) == 7):
            raise ValueError(f"metadata joint_names: expected the 7 joint names (got {names!r})")
        pk = packers(names)
        counts = {name: len(got[name][1]) for name in _STREAMS}
        if not counts["measured_js"]:
            raise ValueError("measured_js: no messages")
        if len(set(counts.values())) != 1:
            raise ValueError(f"topics: expected one message per sample on each stream "
                             f"(got {counts})")
        v = {name: _values(name, got[name][1], pk) for name in _STREAMS}
        n = counts["measured_js"]
        tip_pose = np.zeros((n, 4, 4))
        tip_pose[:, :3, :] = v["sim/tip_pose"].reshape(n, 3, 4)
        tip_pose[:, 3, 3] = 1.0
        gaps = v["clearances"]
        extra = _run_extras(got, n, pk) if len(got["controller/cycle"][1]) else {}
        recording_meta = meta.get("recording_meta", {})
        return Recording(
            t=got["measured_js"][0] * 1e-9, q=v["measured_js"][:, :7],
            qd=v["measured_js"][:, 7:], q_cmd=v["setpoint_js"][:, 7:], tip_pose=tip_pose,
            rcm_error=gaps[:, CLEARANCE_COLUMNS.index("rcm_error")],
            tip_force_in_base=v["sim/measured_cf"][:, :3],
            sclera_force_in_base=v["sim/sclera/measured_cf"][:, :3], fbg=v["fbg/measured"],
            eye_rotation=v["sim/eye_rotation"], meta=recording_meta, extra=extra)
    except UnreadableFile:
        raise
    except ValueError as exc:
        raise UnreadableFile("log", path, str(exc)) from None


def _run_extras(got, n: int, pk) -> dict:
    """The controller's log as extras (as :meth:`EvaluationRun.to_recording` names them), and
    an evaluated run's reference (teleoperation has none)."""
    ref = _values("reference", got["reference"][1], pk)
    if len(ref) not in (0, n):
        raise ValueError(f"reference: expected one message per sample ({n}) (got {len(ref)})")
    times, datas = got["controller/cycle"]
    values = _values("controller/cycle", datas, pk)
    statuses = [encode.read_string(d) for d in got["controller/status"][1]]
    if len(statuses) != len(values):
        raise ValueError(f"controller/status: expected one message per cycle ({len(values)}) "
                         f"(got {len(statuses)})")
    col = {name: i for i, name in enumerate(CYCLE_COLUMNS)}

    def span(first, k=1):
        i = col[first]
        return values[:, i:i + k] if k > 1 else values[:, i]

    reference = {"reference_position": ref[:, :3], "reference_direction": ref[:, 3:]} \
        if len(ref) else {}
    return {
        **reference, "control_t": times * 1e-9, "control_qd": span("qd0", 7),
        "control_status": np.array(statuses, dtype=str), "control_seconds": span("seconds"),
        "control_iterations": span("iterations").astype(np.int64),
        "control_clearances": span("clearance_rcm_error", 4),
        "control_position_error": span("position_error"),
        "control_direction_error": span("direction_error"),
        "control_target_position": span("target_x", 3),
        "control_target_direction": span("target_direction_x", 3),
    }


def read_run(path: str | Path):
    """The :class:`~sheris.evaluation.runfile.EvaluationRun` of a log written from one
    (``sheris evaluate --mcap``); ``UnreadableFile`` ("not a readable run log: <why>")."""
    from ..evaluation.runfile import EvaluationRun

    try:
        return EvaluationRun.from_recording(read_recording(path))
    except UnreadableFile as exc:
        raise UnreadableFile("run log", path, exc.why) from None
    except ValueError as exc:
        raise UnreadableFile("run log", path, str(exc)) from None
