"""Planned trajectories on disk: the timed joint and tip trajectory of a plan, as CSV or npz.

``save_planned(path, trajectory, robot)`` writes a :class:`~.timing.TimedTrajectory` on its
uniform grid (``TimedTrajectory.uniform_samples``) with the tip's path by forward kinematics;
``load_planned(path)`` reads either format back, checked, as a :class:`PlannedFile` whose
:meth:`PlannedFile.trajectory` is the reference ``sheris sim --reference`` and ``sheris
evaluate --reference`` run. The format follows the file's extension (``.csv`` or ``.npz``).

Columns (CSV) and arrays (npz), M samples, SI units, tip quantities in the eye frame E:

- ``t`` (M,) s, uniform at the plan's rate, from 0;
- ``q`` (M, 7) joints (m, rad), ``qd`` (M, 7) m/s, rad/s, ``qdd`` (M, 7) m/s², rad/s²; CSV
  columns ``q_<joint>``, ``qd_<joint>``, ``qdd_<joint>``;
- ``q_eye`` (M, 5) eye coordinates (dist m, then rad); CSV ``eye_<coordinate>``;
- ``tip_position_in_eye`` (M, 3) m, ``tip_direction_in_eye`` (M, 3) unit,
  ``tip_velocity_in_eye`` (M, 3) m/s, ``tip_angular_velocity_in_eye`` (M, 3) rad/s; CSV
  ``tip_x, tip_y, tip_z``, ``tip_dx ..``, ``tip_vx ..``, ``tip_wx ..``.

The CSV starts with ``#`` lines: the format (:data:`FORMAT`) and a JSON line of metadata (rate,
duration, robot name and fingerprint); the npz holds the same JSON as ``meta``. Loading never
unpickles.
"""

from __future__ import annotations

import csv
import io
import json
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..kinematics.robot import EYE_COORDINATES

FORMAT = "sheris.planned-trajectory/1"
_AXES = "xyz"
#: The arrays of a file: (columns per row, CSV column prefix or names).
_ARRAYS = {
    "t": 1, "q": 7, "qd": 7, "qdd": 7, "q_eye": 5, "tip_position_in_eye": 3,
    "tip_direction_in_eye": 3, "tip_velocity_in_eye": 3, "tip_angular_velocity_in_eye": 3,
}
_TIP_PREFIX = {"tip_position_in_eye": "tip_", "tip_direction_in_eye": "tip_d",
               "tip_velocity_in_eye": "tip_v", "tip_angular_velocity_in_eye": "tip_w"}


def columns(joint_names) -> dict[str, list[str]]:
    """The CSV column names of each array, for a robot's 7 joint names."""
    out = {"t": ["t"]}
    for name in ("q", "qd", "qdd"):
        out[name] = [f"{name}_{j}" for j in joint_names]
    out["q_eye"] = [f"eye_{c}" for c in EYE_COORDINATES]
    for name, prefix in _TIP_PREFIX.items():
        out[name] = [prefix + a for a in _AXES]
    return out


@dataclass(frozen=True)
class PlannedFile:
    """A planned trajectory read from a file: the arrays of the module doc, ``meta`` (rate Hz,
    duration s, robot name and fingerprint, joint names) and the path it came from."""

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    q_eye: np.ndarray
    tip_position_in_eye: np.ndarray
    tip_direction_in_eye: np.ndarray
    tip_velocity_in_eye: np.ndarray
    tip_angular_velocity_in_eye: np.ndarray
    meta: dict
    path: str

    def trajectory(self, robot, name: str | None = None):
        """The file as a tip reference (:class:`sheris.trajectories.Trajectory`) for ``robot``,
        from its joints by forward kinematics; ``ValueError`` when the file was planned for
        another robot (its fingerprint) or its joints leave this robot's limits."""
        from ..trajectories import Trajectory

        fp = self.meta.get("robot_fingerprint")
        if fp is not None and fp != _fingerprint(robot.params):
            raise ValueError(f"{self.path}: planned for another robot ({self.meta.get('robot')!r}, "
                             f"fingerprint {fp!r}); give its parameter file with --robot")
        tol = 1e-9  # the rounding of a file's numbers
        outside = np.any((self.q < robot.lower - tol) | (self.q > robot.upper + tol), axis=1)
        if outside.any():
            i = int(np.argmax(outside))
            raise ValueError(f"{self.path}: sample {i} (t = {self.t[i]:.3f} s) leaves the joint "
                             f"limits (q = {np.round(self.q[i], 6).tolist()})")
        return Trajectory.from_joints(robot, name or Path(self.path).stem, self.t, self.q,
                                      self.qd, description=f"planned trajectory from {self.path}")


def _fingerprint(params) -> str:
    from ..evaluation.runfile import fingerprint  # lazily: evaluation sits above planning

    return fingerprint(params)


def planned_arrays(trajectory, robot) -> dict[str, np.ndarray]:
    """The arrays of the module doc for a :class:`~.timing.TimedTrajectory` of ``robot``."""
    t, q, qd, qdd, q_eye = trajectory.uniform_samples()
    poses = robot.forward_batch(q)
    twist = np.einsum("nij,nj->ni", robot.jacobian_batch(q), qd)
    return {"t": t, "q": q, "qd": qd, "qdd": qdd, "q_eye": q_eye,
            "tip_position_in_eye": robot.eye.to_eye(poses[:, :3, 3]),
            "tip_direction_in_eye": poses[:, :3, 2].copy(),
            "tip_velocity_in_eye": twist[:, :3], "tip_angular_velocity_in_eye": twist[:, 3:]}


def _kind(path: Path, option: str) -> str:
    kind = path.suffix.lower()
    if kind not in (".csv", ".npz"):
        raise ValueError(f"{option}: expected a .csv or .npz file name (got {str(path)!r})")
    return kind


def check_output(path, option: str = "path") -> Path:
    """The output path, checked before any planning: a known extension, an existing
    directory. ``ValueError`` naming ``option`` otherwise."""
    path = Path(path)
    _kind(path, option)
    if not path.parent.is_dir():
        raise ValueError(f"{option}: cannot write: no such directory (got {str(path)!r})")
    return path


def save_planned(path, trajectory, robot) -> Path:
    """Write the timed trajectory (and its tip path) to ``path``, CSV or npz by extension;
    returns the path."""
    path = Path(path)
    kind = _kind(path, "path")
    arrays = planned_arrays(trajectory, robot)
    meta = {"format": FORMAT, "rate_hz": float(trajectory.rate),
            "duration_s": float(arrays["t"][-1]), "samples": int(len(arrays["t"])),
            "robot": robot.params.name, "robot_fingerprint": _fingerprint(robot.params),
            "joint_names": list(robot.joint_names)}
    if kind == ".npz":
        np.savez_compressed(path, meta=np.array(json.dumps(meta)), **arrays)
        return path
    cols = columns(robot.joint_names)
    table = np.hstack([arrays[name].reshape(len(arrays["t"]), -1) for name in _ARRAYS])
    with path.open("w", encoding="utf-8", newline="") as f:
        f.write(f"# {FORMAT}: a timed plan of sheris; SI units (m, rad, s), tip in the eye "
                "frame E\n")
        f.write("# " + json.dumps(meta) + "\n")
        w = csv.writer(f)
        w.writerow([c for name in _ARRAYS for c in cols[name]])
        w.writerows([repr(float(x)) for x in row] for row in table)
    return path


def load_planned(path) -> PlannedFile:
    """Read a file written by :func:`save_planned` (either format); ``ValueError`` naming the
    file and what is wrong (missing columns, shapes, non-finite values, uneven times)."""
    path = Path(path)
    kind = _kind(path, "reference")
    try:
        arrays, meta = (_read_npz if kind == ".npz" else _read_csv)(path)
    except OSError as exc:
        raise ValueError(f"{path}: cannot read ({exc.strerror or exc})") from None
    except (zipfile.BadZipFile, EOFError, UnicodeDecodeError, csv.Error) as exc:
        raise ValueError(f"{path}: not a readable planned trajectory ({exc})") from None
    if meta.get("format") != FORMAT:
        raise ValueError(f"{path}: format: expected {FORMAT!r} (got {meta.get('format')!r})")
    t = arrays["t"]
    m = len(t)
    for name, width in _ARRAYS.items():
        a = arrays[name]
        want = (m,) if width == 1 else (m, width)
        if a.shape != want:
            raise ValueError(f"{path}: {name}: expected shape {want} (got {a.shape})")
        if not np.all(np.isfinite(a)):
            raise ValueError(f"{path}: {name}: must be finite")
    dt = np.diff(t)
    if m < 2 or not np.all(dt > 0.0) or np.ptp(dt) > 1e-6 * dt[0]:
        raise ValueError(f"{path}: t: expected at least 2 uniform increasing times")
    return PlannedFile(**arrays, meta=meta, path=str(path))


def _read_npz(path: Path):
    try:
        npz = np.load(path, allow_pickle=False)
    except ValueError:  # numpy's "pickled data" message for a file that is no npz
        raise ValueError(f"{path}: not a readable planned trajectory (not an npz file)") from None
    if not isinstance(npz, np.lib.npyio.NpzFile):
        raise ValueError(f"{path}: not a readable planned trajectory (a .npy array, not an npz)")
    with npz:
        missing = [n for n in ("meta", *_ARRAYS) if n not in npz.files]
        if missing:
            raise ValueError(f"{path}: {missing[0]}: missing")
        try:
            meta = json.loads(str(npz["meta"]))
        except (ValueError, TypeError) as exc:
            raise ValueError(f"{path}: meta: not JSON ({exc})") from None
        arrays = {}
        for name in _ARRAYS:
            a = npz[name]
            if a.dtype.kind not in "fiu":
                raise ValueError(f"{path}: {name}: expected numbers (got dtype {a.dtype})")
            arrays[name] = a.astype(float)
    if not isinstance(meta, dict):
        raise ValueError(f"{path}: meta: expected a JSON object")
    return arrays, meta


def _read_csv(path: Path):
    text = path.read_text(encoding="utf-8")
    lines = text.splitlines()
    if len(lines) < 3 or not lines[0].startswith("#") or not lines[1].startswith("#"):
        raise ValueError(f"{path}: expected two '#' header lines (format, metadata)")
    try:
        meta = json.loads(lines[1][1:])
    except ValueError as exc:
        raise ValueError(f"{path}: line 2: metadata is not JSON ({exc})") from None
    if not isinstance(meta, dict):
        raise ValueError(f"{path}: line 2: expected a JSON object")
    rows = list(csv.reader(io.StringIO("\n".join(lines[2:]))))
    header, body = rows[0], rows[1:]
    joint_names = meta.get("joint_names")
    if not isinstance(joint_names, list) or len(joint_names) != 7:
        raise ValueError(f"{path}: joint_names: expected 7 names in the metadata")
    cols = columns(joint_names)
    index = {c: i for i, c in enumerate(header)}
    try:
        table = np.array([[float(x) for x in row] for row in body], dtype=float)
    except ValueError as exc:
        raise ValueError(f"{path}: not a number ({exc})") from None
    if table.ndim != 2 or table.shape[1] != len(header):
        raise ValueError(f"{path}: expected {len(header)} values on every row")
    arrays = {}
    for name, names in cols.items():
        missing = [c for c in names if c not in index]
        if missing:
            raise ValueError(f"{path}: column {missing[0]!r}: missing")
        a = table[:, [index[c] for c in names]]
        arrays[name] = a[:, 0] if _ARRAYS[name] == 1 else a
    return arrays, meta
