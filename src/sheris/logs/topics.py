"""A run as the ROS 2 topics of ``sheris serve`` (docs/ros2.md) plus the simulation's truth, the
clearances, the controller's cycles and ``/tf``: the topic table of docs/viewing.md, "Logs".

Every recorded sample (the sensor rate, 1 kHz by default) gives one message on each stream
topic, stamped (header and MCAP log time) with the simulated time; ``/tf`` carries the robot's
link frames at :data:`TF_RATE`. Frames: ``base`` (the robot base B, the root), ``eye`` (the
eye's centre, axes of B: where ``measured_cp`` and the wrenches are given), the link frames
named as the URDF's links (``sher_x_link`` ... ``tool``, ``snake_base``, ``snake_..._link``,
``tip``) and ``eyeball`` (the eye turned in its orbit). Units: m, rad, N, s.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from . import encode

NAMESPACE = "/SHER"
BASE_FRAME, EYE_FRAME, EYEBALL_FRAME, TOOL_FRAME = "base", "eye", "eyeball", "tool"
#: Rate of ``/tf`` (Hz): the 3-D view needs no more, and the frames are most of a log's bytes.
TF_RATE = 100.0
#: Columns of ``clearances`` (m): RCM error, retina depth, lens and light-pipe gaps.
CLEARANCE_COLUMNS = ("rcm_error", "retina", "lens", "light_pipe")
#: Columns of ``controller/cycle``: the command (m/s, rad/s), the controller's wall time (s),
#: QP iterations, its clearances (m), errors (m, rad), target position (m, eye) and direction
#: (unit; NaN in position-only mode).
CYCLE_COLUMNS = (*(f"qd{i}" for i in range(7)), "seconds", "iterations",
                 *(f"clearance_{c}" for c in CLEARANCE_COLUMNS), "position_error",
                 "direction_error", "target_x", "target_y", "target_z", "target_direction_x",
                 "target_direction_y", "target_direction_z")

JOINT_STATE, POSE, TWIST = ("sensor_msgs/msg/JointState", "geometry_msgs/msg/PoseStamped",
                            "geometry_msgs/msg/TwistStamped")
WRENCH, VECTOR, ARRAY = ("geometry_msgs/msg/WrenchStamped", "geometry_msgs/msg/Vector3Stamped",
                         "std_msgs/msg/Float64MultiArray")
STRING, TF, STATE = "std_msgs/msg/String", "tf2_msgs/msg/TFMessage", "crtk_msgs/msg/OperatingState"

#: Topic (under the namespace unless absolute) -> ROS 2 type.
TOPICS = {
    "measured_js": JOINT_STATE,  # q, qd
    "setpoint_js": JOINT_STATE,  # q + q_cmd * 1 ms, q_cmd
    "measured_cp": POSE,  # the recorded tip, eye frame
    "measured_cv": TWIST,  # J(q) qd, eye frame
    "measured_cf": WRENCH,  # estimated tip force (stamp 0: no estimate)
    "sclera/measured_cf": WRENCH,  # estimated sclera force
    "fbg/measured": ARRAY,  # the 9 wavelength shifts, m
    "/tool/wrench": WRENCH,  # the true tissue forces at the tool mount, tool frame
    "sim/measured_cf": WRENCH,  # the simulation's true tip force, eye frame
    "sim/sclera/measured_cf": WRENCH,  # the true sclera force
    "sim/eye_rotation": VECTOR,  # the eyeball's rotation, axis * angle (rad), base frame
    "sim/tip_pose": ARRAY,  # the recorded tip pose in B, its 3 x 4 upper rows (full precision)
    "clearances": ARRAY,  # CLEARANCE_COLUMNS, m
    "reference_cp": POSE,  # an evaluated run's reference, eye frame (z axis: direction)
    "reference": ARRAY,  # the same, full precision: position (m, eye), direction (unit)
    "controller/cycle": ARRAY,  # CYCLE_COLUMNS, one message per controller cycle
    "controller/status": STRING,  # ok, relaxed, safe_stop, fault, deadline per cycle
    "status": STRING,  # a line when the controller's status changes
    "operating_state": STATE,  # sheris serve's CRTK state
    "error": STRING, "warning": STRING,  # sheris serve's lines
    "/tf": TF, "/tf_static": TF,
    "/robot_description": STRING,  # the URDF, once (latched)
}
LATCHED = ("/tf_static", "/robot_description", "operating_state")
#: sheris serve's GAZEBO /joint_states is the same JointState as measured_js.
SERVE_ONLY = {"/joint_states": JOINT_STATE,
              "handle/measured_cf": WRENCH}  # the handle sensor's reading, its frame H


#: Fixed-shape topic -> its packer in :func:`packers`.
PACKED = {"measured_js": "js", "setpoint_js": "js", "measured_cp": "pose", "measured_cv": "eye6",
          "measured_cf": "eye6", "sclera/measured_cf": "eye6", "/tool/wrench": "tool",
          "sim/measured_cf": "eye6", "sim/sclera/measured_cf": "eye6",
          "sim/eye_rotation": "base3", "fbg/measured": "fbg", "clearances": "gaps",
          "sim/tip_pose": "pose12", "reference_cp": "pose", "reference": "ref6",
          "controller/cycle": "cycle"}
#: The packed topics without a header (Float64MultiArray): their values carry no stamp.
UNSTAMPED = ("fbg/measured", "clearances", "sim/tip_pose", "reference", "controller/cycle")


def packers(joint_names) -> dict:
    """The fixed-shape CDR packers of :data:`PACKED` (the stamped ones take sec, nanosec
    first)."""
    n = len(CYCLE_COLUMNS)
    return {"js": encode.joint_state(list(joint_names)),
            "pose": encode.stamped_doubles(EYE_FRAME, 7),
            "eye6": encode.stamped_doubles(EYE_FRAME, 6),
            "base3": encode.stamped_doubles(BASE_FRAME, 3),
            "tool": encode.stamped_doubles(TOOL_FRAME, 6),
            "fbg": encode.float64_array([("gratings", 9, 9)], 9),
            "gaps": encode.float64_array([(",".join(CLEARANCE_COLUMNS), 4, 4)], 4),
            "pose12": encode.float64_array([("row", 3, 12), ("column", 4, 4)], 12),
            "ref6": encode.float64_array([("position,direction", 6, 6)], 6),
            "cycle": encode.float64_array([(",".join(CYCLE_COLUMNS), n, n)], n)}


def topic_name(namespace: str, name: str) -> str:
    return name if name.startswith("/") else f"{namespace}/{name}"


def link_names(robot) -> tuple[str, ...]:
    """The URDF link of each of ``robot.link_frames``' frames (a joint's frame is its child
    link's: ``sher_x`` -> ``sher_x_link``)."""
    plain = (TOOL_FRAME, "snake_base", "tip")
    return tuple(n if n in plain else f"{n}_link" for n in robot.frame_names)


def nanoseconds(t) -> np.ndarray:
    """Times (s, >= 0) as integer ns; ``ValueError`` for a negative or non-finite time."""
    t = np.asarray(t, dtype=float)
    if t.size and not (np.all(np.isfinite(t)) and t.min() >= 0.0):
        raise ValueError(f"t: expected finite times >= 0 s (got min {t.min()!r})")
    return np.rint(t * 1e9).astype(np.int64)


def stamps(ns: np.ndarray) -> list[tuple[int, int]]:
    return list(zip((ns // 1_000_000_000).tolist(), (ns % 1_000_000_000).tolist()))


def quaternions(R) -> np.ndarray:
    """(..., 4) x, y, z, w (ROS order) of rotation matrices (..., 3, 3)."""
    R = np.asarray(R, dtype=float)
    return Rotation.from_matrix(R.reshape(-1, 3, 3).copy()).as_quat().reshape(*R.shape[:-2], 4)


def tool_wrench(robot, frames, tip_pose, tip_force, sclera_force) -> np.ndarray:
    """(N, 6) what Gazebo's F/T sensor on ``tool_mount`` measures (as ``sheris serve``'s
    ``/tool/wrench``): the tissue's forces on the instrument (N) and their moment about the
    mount (N m), in the tool frame."""
    tool = frames[:, robot.frame_names.index(TOOL_FRAME)]
    R, origin = tool[:, :3, :3], tool[:, :3, 3]
    trocar = np.asarray(robot.eye.instrument_trocar_in_base, dtype=float)
    force = tip_force + sclera_force
    torque = np.cross(tip_pose[:, :3, 3] - origin, tip_force) + np.cross(trocar - origin,
                                                                          sclera_force)
    return np.concatenate((np.einsum("nji,nj->ni", R, force),
                           np.einsum("nji,nj->ni", R, torque)), axis=1)


def estimated_forces(robot, recording):
    """Per sample, the estimated tip and sclera forces (N, 3) in B from the recorded FBG
    shifts (one sample each, as the node estimates them) and whether each is valid (finite)."""
    from ..force import ForceEstimator

    est = ForceEstimator.from_robot(robot).estimate(recording.fbg, recording.q)
    tip = np.einsum("nij,nj->ni", recording.tip_pose[:, :3, :3], est.tip_force_in_tip)
    sclera = np.asarray(est.sclera_force_in_base, dtype=float)
    valid = np.all(np.isfinite(tip), axis=1) & np.all(np.isfinite(sclera), axis=1)
    return np.where(valid[:, None], tip, 0.0), np.where(valid[:, None], sclera, 0.0), valid


def clearances(robot, recording, frames=None) -> np.ndarray:
    """(N, 4) :data:`CLEARANCE_COLUMNS` of each sample (m): the recorded RCM error, then the
    retina depth, lens and light-pipe gaps of the recorded joints by the controller's own
    measure (its C++ constraint model, as ``sheris serve --mcap`` logs them live; the
    evaluation's report measures them over every rigid piece instead)."""
    from ..control import ControllerConfig
    from ..control.constraints import ConstraintModel

    model = ConstraintModel(robot, ControllerConfig())
    frames = robot.link_frames_batch(recording.q) if frames is None else frames
    out = np.empty((len(recording), 4))
    out[:, 0] = recording.rcm_error
    for i, (f, e) in enumerate(zip(frames, rcm_error_vectors(robot, frames))):
        out[i, 1:] = tuple(model.clearances(f, e))[1:]
    return out


def rcm_error_vectors(robot, frames) -> np.ndarray:
    """(N, 3) from the instrument trocar to the nearest point of the shaft's line (m), from
    link frames (N, F, 4, 4) (the controller's rule)."""
    tool = frames[:, robot.frame_names.index(TOOL_FRAME)]
    o, u = tool[:, :3, 3], tool[:, :3, 2]
    trocar = np.asarray(robot.eye.instrument_trocar_in_base, dtype=float)
    foot = o + np.einsum("ij,ij->i", trocar - o, u)[:, None] * u
    return foot - trocar


def write_recording(log, robot, recording, *, control=None, reference=None,
                    namespace: str = NAMESPACE, meta: dict | None = None) -> None:
    """Write ``recording`` (a :class:`~sheris.sim.recording.Recording`) to ``log`` (a
    :class:`~sheris.logs.writer.McapLog`) as the topics of :data:`TOPICS`; with ``control``
    (a :class:`~sheris.evaluation.runfile.ControlLog`) the controller's cycles, with
    ``reference`` ((N, 3) positions in the eye frame, (N, 3) directions) the reference.
    ``meta``: the recording's meta to store (default ``recording.meta``)."""
    rec = recording
    n = len(rec)
    if n == 0:
        raise ValueError("recording: expected at least one sample (got 0)")
    ns = nanoseconds(rec.t)
    st = stamps(ns[:1])
    names = list(robot.joint_names)
    centre = np.asarray(robot.eye.centre_in_base, dtype=float)
    t = lambda name: topic_name(namespace, name)  # noqa: E731
    ch = {name: log.channel(t(name), TOPICS[name], latched=name in LATCHED)
          for name in TOPICS if name not in ("reference_cp", "reference", "controller/cycle",
                                             "controller/status", "status", "operating_state",
                                             "error", "warning")}
    log.metadata({"namespace": namespace, "joint_names": names,
                  "recording_meta": dict(rec.meta if meta is None else meta)})

    # the static part at the first instant
    t0 = int(ns[0])
    log.write(ch["/robot_description"], t0, encode.string(_urdf(robot)))
    log.write(ch["/tf_static"], t0, encode.Transforms(BASE_FRAME, [EYE_FRAME]).pack(
        (*st[0], *centre.tolist(), 0.0, 0.0, 0.0, 1.0)))

    # every stream, vectorised, then packed sample by sample
    frames = robot.link_frames_batch(rec.q)
    tip_est, sclera_est, valid = estimated_forces(robot, rec)
    twist = np.einsum("nij,nj->ni", robot.jacobian_batch(rec.q), rec.qd)
    wrench = tool_wrench(robot, frames, rec.tip_pose, rec.tip_force_in_base,
                         rec.sclera_force_in_base)
    cp = np.concatenate((rec.tip_pose[:, :3, 3] - centre, quaternions(rec.tip_pose[:, :3, :3])),
                        axis=1)
    gaps = clearances(robot, rec, frames)
    zeros3 = np.zeros((n, 3))
    pk = packers(names)
    rows = {  # name -> per-sample values (after the stamp, for the stamped ones)
        "measured_js": np.concatenate((rec.q, rec.qd), axis=1),
        "setpoint_js": np.concatenate((rec.q + rec.q_cmd * 1e-3, rec.q_cmd), axis=1),
        "measured_cp": cp,
        "measured_cv": twist,
        "measured_cf": np.concatenate((tip_est, zeros3), axis=1),
        "sclera/measured_cf": np.concatenate((sclera_est, zeros3), axis=1),
        "/tool/wrench": wrench,
        "sim/measured_cf": np.concatenate((rec.tip_force_in_base, zeros3), axis=1),
        "sim/sclera/measured_cf": np.concatenate((rec.sclera_force_in_base, zeros3), axis=1),
        "sim/eye_rotation": rec.eye_rotation,
        "fbg/measured": rec.fbg,
        "clearances": gaps,
        "sim/tip_pose": rec.tip_pose[:, :3, :].reshape(n, 12),
    }
    if reference is not None:
        ref_p, ref_d = (np.asarray(a, dtype=float) for a in reference)
        rows["reference_cp"] = np.concatenate((ref_p, quaternions(_frames_of(ref_d))), axis=1)
        rows["reference"] = np.concatenate((ref_p, ref_d), axis=1)
        for name in ("reference_cp", "reference"):
            ch[name] = log.channel(t(name), TOPICS[name])
    # every message of a topic packed at once (encode.pack_rows), then written in time order
    stamp_columns = np.column_stack((ns // 1_000_000_000, ns % 1_000_000_000))
    invalid = np.zeros_like(stamp_columns)
    packed = []
    for name, values in rows.items():
        if name not in UNSTAMPED:
            stamp = stamp_columns if name not in ("measured_cf", "sclera/measured_cf") else \
                np.where(valid[:, None], stamp_columns, invalid)  # CRTK: invalid, stamp 0
            values = np.concatenate((stamp, values), axis=1)
        packed.append((ch[name], encode.pack_rows(pk[PACKED[name]], values)))
    tf_every = max(1, int(round(1.0 / (TF_RATE * max(_sample_period(rec.t), 1e-9)))))
    tf_packer = encode.Transforms(BASE_FRAME, [*link_names(robot), EYEBALL_FRAME])
    tf_at = np.arange(0, n, tf_every)
    tf_messages = dict(zip(tf_at.tolist(), tf_packer.pack_rows(np.concatenate(
        (stamp_columns[tf_at], _tf_rows(frames[tf_at], centre, rec.eye_rotation[tf_at])),
        axis=1))))
    cycles = _CycleWriter(log, t, control, pk["cycle"]) if control is not None else None
    tf = ch["/tf"]
    write = log.write
    for i, time_ns in enumerate(ns.tolist()):
        if cycles is not None:
            cycles.until(time_ns)
        for cid, messages in packed:
            write(cid, time_ns, messages[i])
        if i in tf_messages:
            write(tf, time_ns, tf_messages[i])
    if cycles is not None:
        cycles.until(None)


def _sample_period(t) -> float:
    return float(np.median(np.diff(t))) if len(t) > 1 else 1.0


def _frames_of(directions) -> np.ndarray:
    """Rotations (N, 3, 3) whose z axis is each direction (unit, (N, 3)): the shortest turn
    from the z axis, so the direction reads back as the matrix's last column."""
    d = np.asarray(directions, dtype=float)
    z = np.array([0.0, 0.0, 1.0])
    axis = np.cross(z, d)
    s = np.linalg.norm(axis, axis=1)
    angle = np.arctan2(s, d[:, 2])
    unit = np.where(s[:, None] > 1e-300, axis / np.where(s > 1e-300, s, 1.0)[:, None],
                    np.array([1.0, 0.0, 0.0]))
    return Rotation.from_rotvec(unit * angle[:, None]).as_matrix()


def _tf_rows(frames, centre, eye_rotation) -> list:
    """Per sample, the /tf values: each link frame, then the eyeball."""
    q = quaternions(frames[:, :, :3, :3])
    links = np.concatenate((frames[:, :, :3, 3], q), axis=2).reshape(len(frames), -1)
    eyeball = np.concatenate((np.broadcast_to(centre, (len(frames), 3)),
                              Rotation.from_rotvec(np.array(eye_rotation)).as_quat()), axis=1)
    return np.concatenate((links, eyeball), axis=1)


class _CycleWriter:
    """The controller's cycles, written in time order among the samples: ``controller/cycle``
    and ``controller/status`` each cycle, a ``status`` line when the status changes."""

    def __init__(self, log, t, control, packer):
        self.log = log
        self.cycle = log.channel(t("controller/cycle"), ARRAY)
        self.status = log.channel(t("controller/status"), STRING)
        self.lines = log.channel(t("status"), STRING)
        c = control
        self.ns = nanoseconds(c.t).tolist()
        self.messages = encode.pack_rows(packer, np.column_stack((
            c.qd, c.seconds, c.iterations.astype(float), c.clearances, c.position_error,
            c.direction_error, c.target_position, c.target_direction)))
        self.statuses = [str(s) for s in c.status]
        self.texts = {s: encode.string(s) for s in set(self.statuses)}
        self.next = 0
        self.last = None

    def until(self, time_ns) -> None:
        """Write the cycles up to ``time_ns`` (inclusive; None: all the rest)."""
        while self.next < len(self.ns) and (time_ns is None or self.ns[self.next] <= time_ns):
            i, at = self.next, self.ns[self.next]
            self.log.write(self.cycle, at, self.messages[i])
            status = self.statuses[i]
            self.log.write(self.status, at, self.texts[status])
            if status != self.last:
                self.log.write(self.lines, at, encode.string(f"controller: {status}"))
                self.last = status
            self.next += 1


def _urdf(robot) -> str:
    from ..description.urdf import to_urdf

    return to_urdf(robot.params)
