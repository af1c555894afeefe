"""``SimState`` (one instant) and ``Recording`` (a time series, saved as ``.npz``).

Units: s, m, rad, N; wavelength shifts in m. Frames: base B unless the name says otherwise.
"""

from __future__ import annotations

import json
import zipfile
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Mapping

import numpy as np

from ..geometry.arrays import frozen_array as _frozen

FORMAT = "sheris.recording/1"

#: Recorded channels and the shape of one sample of each.
CHANNELS = {
    "t": (), "q": (7,), "qd": (7,), "q_cmd": (7,), "tip_pose": (4, 4), "rcm_error": (),
    "tip_force_in_base": (3,), "sclera_force_in_base": (3,), "fbg": (9,), "eye_rotation": (3,),
}

#: Key prefix of the optional extra arrays in the ``.npz`` (``extra/<name>``). Readers that do
#: not know them skip them, so extras need no new format version.
EXTRA_PREFIX = "extra/"
#: Kinds of array an extra may hold: bool, integers, floats, unicode strings (``np.load`` with
#: ``allow_pickle=False`` reads all of them; object arrays it cannot).
_EXTRA_KINDS = "biufU"


class SimState:
    """The simulation at one instant. Immutable; arrays are read-only.

    Attributes:
        t: simulated time (s).
        q, qd: joint positions (m, rad) and velocities (m/s, rad/s), (7,).
        q_cmd: the commanded joint velocities in effect from this instant (m/s, rad/s), (7,).
        tip_pose: the tip frame T in the base frame (4x4).
        rcm_error: distance from the instrument trocar (where the eye holds it) to the shaft
            line (m).
        tip_force_in_base: force ON the tool tip from the retina (N), base frame (or from the
            eye's outer wall, for a tip that entered the eye away from the trocar's port).
        sclera_force_in_base: force ON the shaft from the sclera at the trocar (N), base frame;
            zero unless the shaft passes through the trocar's port.
        fbg_shifts: the 9 FBG wavelength shifts of the latest sensor sample (m). A
            simulation's state computes them when first read (the sensor model costs far more
            for one sample than per sample of a batch), so a controller that does not read
            them does not pay for them.
        eye_rotation: the eyeball's rotation in its orbit, axis * angle (rad), base frame.
    """

    __slots__ = ("t", "q", "qd", "q_cmd", "tip_pose", "rcm_error", "tip_force_in_base",
                 "sclera_force_in_base", "eye_rotation", "_fbg")

    def __init__(self, t: float, q, qd, q_cmd, tip_pose, rcm_error: float, tip_force_in_base,
                 sclera_force_in_base, fbg_shifts, eye_rotation):
        """``fbg_shifts``: the (9,) shifts, or a function returning them (read lazily)."""
        put = object.__setattr__
        put(self, "t", float(t))
        put(self, "rcm_error", float(rcm_error))
        for name, value in (("q", q), ("qd", qd), ("q_cmd", q_cmd), ("tip_pose", tip_pose),
                            ("tip_force_in_base", tip_force_in_base),
                            ("sclera_force_in_base", sclera_force_in_base),
                            ("eye_rotation", eye_rotation)):
            put(self, name, _frozen(value))
        put(self, "_fbg", fbg_shifts if callable(fbg_shifts) else _frozen(fbg_shifts))

    @classmethod
    def packed(cls, t: float, q, qd, q_cmd, tip_pose, rcm_error: float, tip_force_in_base,
               sclera_force_in_base, fbg_shifts, eye_rotation) -> SimState:
        """The state of :meth:`__init__` from float64 arrays of the right shapes (a
        simulation's own buffers), copied at once into one read-only block that the fields
        view (a 1 kHz loop makes one a cycle: ~5 µs here, ~25 µs field by field)."""
        block = np.concatenate((q, qd, q_cmd, tip_pose.ravel(), tip_force_in_base,
                                sclera_force_in_base, eye_rotation))
        block.setflags(write=False)
        self = object.__new__(cls)
        put = object.__setattr__
        put(self, "t", float(t))
        put(self, "rcm_error", float(rcm_error))
        put(self, "q", block[0:7])
        put(self, "qd", block[7:14])
        put(self, "q_cmd", block[14:21])
        put(self, "tip_pose", block[21:37].reshape(4, 4))
        put(self, "tip_force_in_base", block[37:40])
        put(self, "sclera_force_in_base", block[40:43])
        put(self, "eye_rotation", block[43:46])
        put(self, "_fbg", fbg_shifts if callable(fbg_shifts) else _frozen(fbg_shifts))
        return self

    @property
    def fbg_shifts(self) -> np.ndarray:
        fbg = self._fbg
        if callable(fbg):
            fbg = _frozen(fbg())
            object.__setattr__(self, "_fbg", fbg)
        return fbg

    @property
    def tip_force_in_tip(self) -> np.ndarray:
        """The tip force in the tip frame T (N)."""
        return self.tip_pose[:3, :3].T @ self.tip_force_in_base

    def __setattr__(self, name, value):
        raise AttributeError(f"SimState is immutable: cannot set {name!r}")

    def __delattr__(self, name):
        raise AttributeError(f"SimState is immutable: cannot delete {name!r}")

    def __repr__(self) -> str:
        return (f"SimState(t={self.t!r}, q={self.q.tolist()!r}, rcm_error={self.rcm_error!r}, "
                f"tip_force_in_base={self.tip_force_in_base.tolist()!r}, "
                f"sclera_force_in_base={self.sclera_force_in_base.tolist()!r})")


@dataclass(frozen=True)
class Recording:
    """Sensor samples of a run, one row per sample at the sensor rate (arrays read-only).

    Channels (N samples): ``t`` (N,) s; ``q``, ``qd``, ``q_cmd`` (N, 7) joint positions,
    velocities and commanded velocities; ``tip_pose`` (N, 4, 4); ``rcm_error`` (N,) m;
    ``tip_force_in_base``, ``sclera_force_in_base`` (N, 3) N; ``fbg`` (N, 9) wavelength shifts
    (m); ``eye_rotation`` (N, 3) rad. ``meta``: the options, robot name and joint names (a
    JSON-serialisable dict; other layers add their own keys).

    ``extra``: optional named arrays saved with the channels (as ``extra/<name>`` in the
    ``.npz``), any shape, of bool, integer, float or string; the layer that adds them (the
    evaluation's run files, for instance) documents and checks them. Unlike the channels they
    may hold NaN (a missing value) and need not have one row per sample.
    """

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    q_cmd: np.ndarray
    tip_pose: np.ndarray
    rcm_error: np.ndarray
    tip_force_in_base: np.ndarray
    sclera_force_in_base: np.ndarray
    fbg: np.ndarray
    eye_rotation: np.ndarray
    meta: dict = field(default_factory=dict)
    extra: Mapping[str, np.ndarray] = field(default_factory=dict)

    def __post_init__(self):
        n = None
        for name, shape in CHANNELS.items():
            a = np.asarray(getattr(self, name), dtype=float)
            if n is None:
                n = a.shape[0] if a.ndim else -1
            if a.shape != (n, *shape):
                raise ValueError(f"{name}: expected shape {(n, *shape)} (got {a.shape})")
            if not np.all(np.isfinite(a)):
                raise ValueError(f"{name}: must be finite")
            object.__setattr__(self, name, _frozen(a))
        if not isinstance(self.meta, Mapping):
            raise ValueError(f"meta: expected a dict (got {type(self.meta).__name__})")
        if not isinstance(self.extra, Mapping):
            raise ValueError(f"extra: expected a dict of arrays (got {type(self.extra).__name__})")
        extra = {}
        for name, value in self.extra.items():
            if not isinstance(name, str) or not name.isidentifier():
                raise ValueError(f"extra: names must be identifiers (got {name!r})")
            a = np.array(value)
            if a.dtype.kind not in _EXTRA_KINDS:
                raise ValueError(f"{EXTRA_PREFIX}{name}: expected bool, integer, float or string "
                                 f"values (got dtype {a.dtype})")
            a.setflags(write=False)
            extra[name] = a
        object.__setattr__(self, "extra", MappingProxyType(extra))

    def __len__(self) -> int:
        return int(self.t.shape[0])

    @property
    def duration(self) -> float:
        """Time from the first to the last sample (s)."""
        return float(self.t[-1] - self.t[0]) if len(self) else 0.0

    def state(self, i: int) -> SimState:
        """Sample ``i`` as a :class:`SimState`."""
        return SimState(t=float(self.t[i]), q=self.q[i], qd=self.qd[i], q_cmd=self.q_cmd[i],
                        tip_pose=self.tip_pose[i], rcm_error=float(self.rcm_error[i]),
                        tip_force_in_base=self.tip_force_in_base[i],
                        sclera_force_in_base=self.sclera_force_in_base[i],
                        fbg_shifts=self.fbg[i], eye_rotation=self.eye_rotation[i])

    def save(self, path: str | Path) -> Path:
        """Write the recording to ``path`` (compressed ``.npz``); returns the path written."""
        path = Path(path)
        if path.suffix != ".npz":
            path = path.with_name(path.name + ".npz")
        arrays = {name: getattr(self, name) for name in CHANNELS}
        arrays.update({EXTRA_PREFIX + name: a for name, a in self.extra.items()})
        try:
            meta = json.dumps(self.meta)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"meta: not JSON-serialisable ({exc})") from None
        np.savez_compressed(path, format=np.array(FORMAT), meta=np.array(meta), **arrays)
        return path

    @classmethod
    def load(cls, path: str | Path) -> Recording:
        """Read a recording written by :meth:`save`. Never unpickles (``allow_pickle=False``).
        :class:`UnreadableFile` (a ``ValueError``: "not a readable recording: <why>") for a
        file that is not one: missing, empty, truncated or damaged, not an ``.npz``, another
        kind of ``.npz``, or a field of the wrong shape."""
        path = Path(path)
        try:
            data = _read_npz(path)
            fmt = str(data.get("format", ""))
            if fmt != FORMAT:
                raise ValueError(f"format: expected {FORMAT!r} (got {fmt!r})")
            missing = [name for name in CHANNELS if name not in data]
            if missing:
                raise ValueError(f"{missing[0]}: channel missing")
            try:
                meta = json.loads(str(data["meta"])) if "meta" in data else {}
            except json.JSONDecodeError as exc:
                raise ValueError(f"meta: not valid JSON ({exc})") from None
            extra = {key[len(EXTRA_PREFIX):]: a for key, a in data.items()
                     if key.startswith(EXTRA_PREFIX)}
            return cls(**{name: data[name] for name in CHANNELS}, meta=meta, extra=extra)
        except ValueError as exc:
            raise UnreadableFile("recording", path, str(exc)) from None


#: Longest "why" an UnreadableFile message carries (characters).
MESSAGE_LIMIT = 300


class UnreadableFile(ValueError):
    """A file that is not a readable ``kind`` (``recording``, ``run file``): the message is
    "not a readable <kind>: <why> (got '<path>')"; ``why`` and ``path`` are kept."""

    def __init__(self, kind: str, path, why: str):
        why = " ".join(str(why).split())  # one line, whatever the layer below said
        if len(why) > MESSAGE_LIMIT:
            why = why[:MESSAGE_LIMIT - 1] + "…"
        self.kind, self.path, self.why = kind, str(path), why
        super().__init__(f"not a readable {kind}: {why} (got {self.path!r})")


def _read_npz(path: Path) -> dict[str, np.ndarray]:
    """Every array of the ``.npz`` at ``path``, never unpickling; ``ValueError`` saying why a
    file cannot be read as one (the zip and npy layers' own errors, in words)."""
    try:
        with open(path, "rb") as fh:
            magic = fh.read(4)
    except OSError as exc:
        raise ValueError(f"cannot open: {exc.strerror or exc}") from None
    if not magic:
        raise ValueError("the file is empty")
    if magic != b"PK\x03\x04":
        raise ValueError("not an .npz (zip) file" + (": a single .npy array" if
                                                       magic == b"\x93NUM" else ""))
    try:
        with np.load(path, allow_pickle=False) as npz:
            return {key: npz[key] for key in npz.files}
    except (zipfile.BadZipFile, zlib.error, EOFError) as exc:
        raise ValueError(f"truncated or damaged ({type(exc).__name__}: {exc})") from None
    except ValueError as exc:
        if "allow_pickle" in str(exc):  # an object array: never unpickled
            raise ValueError("holds pickled (object) data, which sheris never loads") from None
        raise ValueError(f"damaged array ({exc})") from None
    except Exception as exc:  # noqa: BLE001 - numpy's header parser on damaged bytes can
        # raise nearly anything (SyntaxError, tokenize.TokenError, MemoryError, KeyError...):
        # for a file, every one of them means "damaged", never a traceback
        raise ValueError(f"damaged ({type(exc).__name__}: {exc})") from None
