"""Input device samples (a Phantom Omni's stylus), their file format, and scripted streams.

A :class:`DeviceSample` is what a device driver reports at its rate: the stylus pose in the
device frame D and the clutch button. Samples are raw data: a driver may deliver garbage (NaN,
a non-unit quaternion), so they are not validated here; the mapping rejects bad samples and its
watchdog holds the robot when no good one arrives.

Stream file format (``sheris.device-stream/1``), CSV, one sample per line, SI units::

    # sheris.device-stream/1
    t,x,y,z,qw,qx,qy,qz,clutch
    0.000,0.0,0.0,0.0,1.0,0.0,0.0,0.0,0

- ``t``: time of the sample (s), non-decreasing; gaps are allowed (the watchdog sees them).
- ``x, y, z``: stylus position in the device frame D (m). The Omni's frame: x to the user's
  right, y up, z toward the user.
- ``qw, qx, qy, qz``: stylus orientation in D as a unit quaternion (scalar first).
- ``clutch``: 1 while the clutch button is held (the stylus moves without moving the robot).

Lines starting with ``#`` are comments. ``nan`` values are read as NaN (a recorded glitch).
"""

from __future__ import annotations

import bisect
import csv
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable, Iterator

import numpy as np

FORMAT = "sheris.device-stream/1"
COLUMNS = ("t", "x", "y", "z", "qw", "qx", "qy", "qz", "clutch")


@dataclass(frozen=True)
class DeviceSample:
    """One device report: time (s), stylus position in D (3,) (m), stylus orientation in D as
    a unit quaternion (w, x, y, z), and whether the clutch button is held."""

    t: float
    position_in_device: np.ndarray
    quaternion_in_device: np.ndarray
    clutch: bool = False

    @classmethod
    def at(cls, t, position_in_device, quaternion_in_device=(1.0, 0.0, 0.0, 0.0),
           clutch: bool = False) -> DeviceSample:
        """A sample from plain numbers (arrays are copied, not validated)."""
        return cls(float(t), np.array(position_in_device, dtype=float),
                   np.array(quaternion_in_device, dtype=float), bool(clutch))


def read_stream(path: str | Path) -> list[DeviceSample]:
    """Read a device stream file; ``ValueError`` naming the line for a malformed one."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise ValueError(f"{path}: cannot read: {exc.strerror}") from None
    lines = [(i + 1, line) for i, line in enumerate(text.splitlines())
             if line.strip() and not line.lstrip().startswith("#")]
    if not lines or [c.strip() for c in lines[0][1].split(",")] != list(COLUMNS):
        raise ValueError(f"{path}: expected the header line {','.join(COLUMNS)!r}")
    samples, last_t = [], -math.inf
    for number, row in zip((n for n, _ in lines[1:]), csv.reader(line for _, line in lines[1:])):
        if len(row) != len(COLUMNS):
            raise ValueError(f"{path}:{number}: expected {len(COLUMNS)} values (got {len(row)})")
        try:
            values = [float(v) for v in row]
        except ValueError:
            raise ValueError(f"{path}:{number}: not a number in {row!r}") from None
        t = values[0]
        if not math.isfinite(t) or t < last_t:
            raise ValueError(f"{path}:{number}: t must be finite and non-decreasing (got {t!r})")
        if values[8] not in (0.0, 1.0):
            raise ValueError(f"{path}:{number}: clutch must be 0 or 1 (got {row[8]!r})")
        last_t = t
        samples.append(DeviceSample.at(t, values[1:4], values[4:8], values[8] == 1.0))
    return samples


def write_stream(path: str | Path, samples: Iterable[DeviceSample]) -> Path:
    """Write samples in the stream file format; returns the path."""
    path = Path(path)
    with path.open("w", encoding="utf-8", newline="") as f:
        f.write(f"# {FORMAT}\n")
        w = csv.writer(f)
        w.writerow(COLUMNS)
        for s in samples:
            w.writerow([repr(float(s.t)), *map(repr, map(float, s.position_in_device)),
                        *map(repr, map(float, s.quaternion_in_device)), int(s.clutch)])
    return path


def scripted_stream(kind: str = "circle", duration: float = 6.0, rate: float = 1000.0, *,
                    radius: float = 0.01, period: float = 4.0,
                    gap: tuple[float, float] | None = None) -> list[DeviceSample]:
    """A synthetic stylus motion (device frame, m): ``"circle"`` (a horizontal circle of
    ``radius`` in ``period`` s, started and ended at rest by a 1 s ramp), ``"square"`` (the
    same path as straight edges) or ``"still"``. ``gap=(t0, t1)`` drops the samples in between
    (a device that stops reporting)."""
    for name, value in (("duration", duration), ("rate", rate), ("radius", radius),
                        ("period", period)):
        if not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0:
            raise ValueError(f"{name}: expected a number > 0 (got {value!r})")
    if kind not in ("circle", "square", "still"):
        raise ValueError(f"kind: must be one of ['circle', 'square', 'still'] (got {kind!r})")
    t = np.arange(0.0, duration + 0.5 / rate, 1.0 / rate)
    # the phase rate ramps up as t^2 over the first second, so the stylus starts at rest
    phase = np.where(t < 1.0, 2.0 * np.pi / period * t ** 3 / 3.0, 2.0 * np.pi / period
                     * (t - 2.0 / 3.0))
    if kind == "circle":
        xy = radius * np.stack((np.cos(phase) - 1.0, np.sin(phase)), axis=1)
    elif kind == "square":
        s = np.mod(phase / (2.0 * np.pi), 1.0) * 4.0
        corners = radius * np.array([[0, 0], [1, 0], [1, 1], [0, 1], [0, 0]], dtype=float)
        k = np.minimum(s.astype(int), 3)
        xy = corners[k] + (s - k)[:, None] * (corners[k + 1] - corners[k])
    else:
        xy = np.zeros((len(t), 2))
    out = []
    for ti, (x, z) in zip(t, xy):
        if gap is not None and gap[0] < ti < gap[1]:
            continue
        out.append(DeviceSample.at(ti, (x, 0.0, z)))
    return out


class StreamPlayer:
    """Replays samples by time: :meth:`due` returns the samples with ``t <= now`` not yet
    returned (in order). Mutable.

    A stream from a driver or a file may be damaged; one bad timestamp must not stall the rest.
    The player keeps the longest run of the samples, in their order, whose times are finite
    and never go back, and skips the others, counted: :attr:`rejected_non_finite` (NaN or
    infinite times) and :attr:`rejected_out_of_order` (a time that goes back, or a jump ahead
    that later times go back from). The kept samples are delivered whatever else the stream
    holds; their contents are not checked here (the mapping does)."""

    def __init__(self, samples: Iterable[DeviceSample], time_offset: float = 0.0):
        if not isinstance(time_offset, (int, float)) or not math.isfinite(time_offset):
            raise ValueError(f"time_offset: expected a finite number of s (got {time_offset!r})")
        samples = list(samples)
        times = [_time(s) for s in samples]
        finite = [i for i, t in enumerate(times) if math.isfinite(t)]
        kept = _longest_ordered(finite, times)
        self._samples = [samples[i] for i in kept]
        self._times = [times[i] + float(time_offset) for i in kept]
        self._offset = float(time_offset)
        self._next = 0
        self.rejected_non_finite = len(samples) - len(finite)
        self.rejected_out_of_order = len(finite) - len(kept)

    def due(self, now: float) -> Iterator[DeviceSample]:
        s, times = self._samples, self._times
        while self._next < len(s) and times[self._next] <= now + 1e-12:
            sample = s[self._next]
            t = times[self._next]
            self._next += 1
            yield DeviceSample(t, sample.position_in_device, sample.quaternion_in_device,
                               sample.clutch)

    @property
    def delivered(self) -> int:
        """Samples returned so far."""
        return self._next

    @property
    def rejected(self) -> int:
        """Samples the player skips (non-finite or out-of-order times)."""
        return self.rejected_non_finite + self.rejected_out_of_order

    def counters(self) -> dict[str, int]:
        """``delivered``, ``rejected_non_finite``, ``rejected_out_of_order`` (for a status)."""
        return {"delivered": self.delivered, "rejected_non_finite": self.rejected_non_finite,
                "rejected_out_of_order": self.rejected_out_of_order}

    @property
    def exhausted(self) -> bool:
        return self._next >= len(self._samples)

    @property
    def end_time(self) -> float:
        return self._times[-1] if self._times else self._offset


def _time(sample) -> float:
    """A sample's time as a float (NaN when it is not a number)."""
    try:
        t = sample.t
        return float(t) if isinstance(t, (int, float)) and not isinstance(t, bool) else math.nan
    except (AttributeError, TypeError, ValueError, OverflowError):
        return math.nan


def _longest_ordered(indices: list[int], times: list[float]) -> list[int]:
    """The longest subsequence of indices whose times never decrease (patience sorting,
    O(n log n))."""
    tails: list[float] = []  # tails[k]: the smallest last time of a run of length k + 1
    tail_at: list[int] = []  # its position in indices
    parent = [-1] * len(indices)
    for j, i in enumerate(indices):
        k = bisect.bisect_right(tails, times[i])
        if k == len(tails):
            tails.append(times[i])
            tail_at.append(j)
        else:
            tails[k] = times[i]
            tail_at[k] = j
        parent[j] = tail_at[k - 1] if k else -1
    out, j = [], tail_at[-1] if tail_at else -1
    while j >= 0:
        out.append(indices[j])
        j = parent[j]
    return out[::-1]
