"""A sheris MCAP log read back into a :class:`~sheris.sim.recording.Recording` (and, for an
evaluated run, an :class:`~sheris.evaluation.runfile.EvaluationRun`): what ``sheris report``
reads. Messages are decoded by mcap-ros2-support from the schemas in the file.

The channels come back from the topics of :mod:`.topics` (SI units): ``t`` from the log time of
``measured_js`` (ns), ``q`` and ``qd`` from it, ``q_cmd`` from ``setpoint_js``' velocity,
``tip_pose`` from ``measured_cp`` (plus the eye's centre, ``/tf_static``), ``rcm_error`` from
``clearances``, the true forces from ``sim/...``, ``fbg`` and ``eye_rotation``; an evaluated
run's reference and controller log from ``reference_cp`` and ``controller/...``. Every value but
the times (ns) and the rotations (quaternions) is stored as its float64, so it reads back bit
for bit; those to float precision.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from ..sim.recording import UnreadableFile
from .topics import CLEARANCE_COLUMNS, CYCLE_COLUMNS, EYE_FRAME, NAMESPACE, topic_name
from .writer import FORMAT, METADATA

_STREAMS = ("measured_js", "setpoint_js", "measured_cp", "clearances", "sim/measured_cf",
            "sim/sclera/measured_cf", "fbg/measured", "sim/eye_rotation")
_RUN = ("reference_cp", "controller/cycle", "controller/status")


def _metadata(reader) -> dict:
    for record in reader.iter_metadata():
        if record.name == METADATA:
            data = dict(record.metadata)
            if data.get("format") != FORMAT:
                raise ValueError(f"format: expected {FORMAT!r} (got {data.get('format')!r})")
            return {k: json.loads(v) for k, v in data.items() if k != "format"}
    raise ValueError(f"metadata: no {METADATA!r} record (not a log written by sheris)")


def _collect(path: Path):
    from mcap.exceptions import McapError
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    try:
        fh = open(path, "rb")
    except OSError as exc:
        raise ValueError(f"cannot open: {exc.strerror or exc}") from None
    with fh:
        if fh.read(8) != b"\x89MCAP0\r\n":
            raise ValueError("not an MCAP file")
        fh.seek(0)
        try:
            reader = make_reader(fh, decoder_factories=[DecoderFactory()])
            meta = _metadata(reader)
            ns = meta.get("namespace", NAMESPACE)
            wanted = {topic_name(ns, name): name for name in (*_STREAMS, *_RUN)}
            wanted["/tf_static"] = "/tf_static"
            got: dict[str, list] = {name: [] for name in wanted.values()}
            for _, channel, message, decoded in reader.iter_decoded_messages(
                    topics=list(wanted)):
                got[wanted[channel.topic]].append((message.log_time, decoded))
        except McapError as exc:
            raise ValueError(f"damaged MCAP ({type(exc).__name__}: {exc})") from None
    return meta, got


def _eye_centre(static) -> np.ndarray:
    for _, msg in static:
        for tf in msg.transforms:
            if tf.child_frame_id == EYE_FRAME:
                v = tf.transform.translation
                return np.array([v.x, v.y, v.z])
    raise ValueError(f"/tf_static: no transform to {EYE_FRAME!r}")


def _vector(v) -> list[float]:
    return [v.x, v.y, v.z]


def _pose_rows(messages) -> tuple[np.ndarray, np.ndarray]:
    p = np.array([_vector(m.pose.position) for _, m in messages]).reshape(-1, 3)
    o = [m.pose.orientation for _, m in messages]
    R = Rotation.from_quat([[q.x, q.y, q.z, q.w] for q in o]).as_matrix() if o else \
        np.zeros((0, 3, 3))
    return p, R


def read_recording(path: str | Path):
    """The :class:`~sheris.sim.recording.Recording` of a log (an evaluated run's extras and
    ``meta['evaluation']`` included). ``UnreadableFile`` ("not a readable log: <why>") for a
    file that is not one."""
    from ..sim.recording import Recording

    path = Path(path)
    try:
        meta, got = _collect(path)
        for name in _STREAMS:
            if not got[name]:
                raise ValueError(f"{name}: no messages")
        counts = {name: len(got[name]) for name in _STREAMS}
        if len(set(counts.values())) != 1:
            raise ValueError(f"topics: expected one message per sample on each stream "
                             f"(got {counts})")
        js = got["measured_js"]
        t = np.array([ns for ns, _ in js], dtype=np.int64) * 1e-9
        position, rotation = _pose_rows(got["measured_cp"])
        n = len(js)
        tip_pose = np.zeros((n, 4, 4))
        tip_pose[:, :3, :3] = rotation
        tip_pose[:, :3, 3] = position + _eye_centre(got["/tf_static"])
        tip_pose[:, 3, 3] = 1.0
        gaps = np.array([m.data for _, m in got["clearances"]], dtype=float)
        if gaps.shape[1:] != (len(CLEARANCE_COLUMNS),):
            raise ValueError(f"clearances: expected {len(CLEARANCE_COLUMNS)} values per "
                             f"message (got shape {gaps.shape})")
        extra = _run_extras(got, n) if got["controller/cycle"] else {}
        return Recording(
            t=t, q=np.array([m.position for _, m in js]), qd=np.array([m.velocity for _, m in js]),
            q_cmd=np.array([m.velocity for _, m in got["setpoint_js"]]), tip_pose=tip_pose,
            rcm_error=gaps[:, 0],
            tip_force_in_base=np.array([_vector(m.wrench.force)
                                        for _, m in got["sim/measured_cf"]]),
            sclera_force_in_base=np.array([_vector(m.wrench.force)
                                           for _, m in got["sim/sclera/measured_cf"]]),
            fbg=np.array([m.data for _, m in got["fbg/measured"]]),
            eye_rotation=np.array([_vector(m.vector) for _, m in got["sim/eye_rotation"]]),
            meta=meta.get("recording_meta", {}), extra=extra)
    except UnreadableFile:
        raise
    except (ValueError, KeyError, AttributeError, TypeError) as exc:
        raise UnreadableFile("log", path, str(exc)) from None


def _run_extras(got, n: int) -> dict:
    """An evaluated run's extras (as :meth:`EvaluationRun.to_recording` names them)."""
    ref_p, ref_R = _pose_rows(got["reference_cp"])
    if len(ref_p) != n:
        raise ValueError(f"reference_cp: expected one message per sample ({n}) "
                         f"(got {len(ref_p)})")
    cycles = got["controller/cycle"]
    values = np.array([m.data for _, m in cycles], dtype=float)
    if values.shape[1:] != (len(CYCLE_COLUMNS),):
        raise ValueError(f"controller/cycle: expected {len(CYCLE_COLUMNS)} values per message "
                         f"(got shape {values.shape})")
    statuses = [m.data for _, m in got["controller/status"]]
    if len(statuses) != len(cycles):
        raise ValueError(f"controller/status: expected one message per cycle ({len(cycles)}) "
                         f"(got {len(statuses)})")
    col = {name: i for i, name in enumerate(CYCLE_COLUMNS)}
    span = lambda first, k: values[:, col[first]:col[first] + k]  # noqa: E731
    return {
        "reference_position": ref_p, "reference_direction": ref_R[:, :, 2],
        "control_t": np.array([ns for ns, _ in cycles], dtype=np.int64) * 1e-9,
        "control_qd": span("qd0", 7), "control_status": np.array(statuses, dtype=str),
        "control_seconds": values[:, col["seconds"]],
        "control_iterations": values[:, col["iterations"]].astype(np.int64),
        "control_clearances": span("clearance_rcm_error", 4),
        "control_position_error": values[:, col["position_error"]],
        "control_direction_error": values[:, col["direction_error"]],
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
