"""``SimState`` (one instant) and ``Recording`` (a time series, saved as ``.npz``).

Units: s, m, rad, N; wavelength shifts in m. Frames: base B unless the name says otherwise.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..geometry.arrays import frozen_array as _frozen

FORMAT = "sheris.recording/1"

#: Recorded channels and the shape of one sample of each.
CHANNELS = {
    "t": (), "q": (7,), "qd": (7,), "q_cmd": (7,), "tip_pose": (4, 4), "rcm_error": (),
    "tip_force_in_base": (3,), "sclera_force_in_base": (3,), "fbg": (9,), "eye_rotation": (3,),
}


class SimState:
    """The simulation at one instant. Immutable; arrays are read-only.

    Attributes:
        t: simulated time (s).
        q, qd: joint positions (m, rad) and velocities (m/s, rad/s), (7,).
        q_cmd: the commanded joint velocities in effect from this instant (m/s, rad/s), (7,).
        tip_pose: the tip frame T in the base frame (4x4).
        rcm_error: distance from the instrument trocar (where the eye holds it) to the shaft
            line (m).
        tip_force_in_base: force ON the tool tip from the retina (N), base frame.
        sclera_force_in_base: force ON the shaft from the sclera at the trocar (N), base frame.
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
    (m); ``eye_rotation`` (N, 3) rad. ``meta``: the options, robot name and joint names.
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
        np.savez_compressed(path, format=np.array(FORMAT), meta=np.array(json.dumps(self.meta)),
                            **arrays)
        return path

    @classmethod
    def load(cls, path: str | Path) -> Recording:
        """Read a recording written by :meth:`save`; ``ValueError`` for a file that is not one."""
        path = Path(path)
        try:
            with np.load(path, allow_pickle=False) as npz:
                data = {key: npz[key] for key in npz.files}
        except (OSError, ValueError) as exc:
            raise ValueError(f"path: not a readable .npz recording ({exc}) (got {str(path)!r})"
                             ) from None
        fmt = str(data.get("format", ""))
        if fmt != FORMAT:
            raise ValueError(f"format: expected {FORMAT!r} (got {fmt!r} in {str(path)!r})")
        missing = [name for name in CHANNELS if name not in data]
        if missing:
            raise ValueError(f"{missing[0]}: channel missing from {str(path)!r}")
        meta = json.loads(str(data["meta"])) if "meta" in data else {}
        return cls(**{name: data[name] for name in CHANNELS}, meta=meta)
