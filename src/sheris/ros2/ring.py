"""The control loop's state, one row per cycle, in memory shared with the topic publisher.

The control thread writes each cycle's state into a preallocated ring of rows (float64, SI
units, base frame unless named) and never waits: a reader that falls more than a ring behind
loses the oldest rows, never the newest. Each slot is guarded by its own stamp (a per-slot
seqlock): the writer sets it to -1, writes the row, then sets it to the cycle; a reader copies
the row and keeps it only if the stamp was that cycle before and after the copy. ``head`` is the
last cycle written. The memory is a ``memfd`` (an anonymous file on Linux, a temporary file
elsewhere) whose descriptor a child process inherits: nothing is named, nothing to clean up.
"""

from __future__ import annotations

import mmap
import os
import tempfile
from dataclasses import dataclass

import numpy as np

#: Row layout: field -> (first column, size). Absent values are NaN (fbg, twist, wrench, the
#: simulation's true forces); ``force_valid`` is 0 or 1.
FIELDS = {"stamp": (0, 1), "wall": (1, 1), "q": (2, 7), "qd": (9, 7), "qd_cmd": (16, 7),
          "tip_pose": (23, 16), "tip_force": (39, 3), "sclera_force": (42, 3),
          "force_valid": (45, 1), "fbg": (46, 9), "twist": (55, 6), "tool_wrench": (61, 6),
          "true_tip_force": (67, 3), "true_sclera_force": (70, 3), "handle_wrench": (73, 6)}
WIDTH = 79
# put_parts writes the fields one after the other: keep them contiguous, in order
assert [a for a, _ in FIELDS.values()] == list(np.cumsum([0] + [n for _, n in FIELDS.values()])
                                               [:-1]) and sum(n for _, n in FIELDS.values()) \
    == WIDTH
SLOTS = 256
_HEAD = 8  # bytes before the rows: int64 head


@dataclass
class Snapshot:
    """One cycle's state as the publisher, the view and the recorder see it (SI units, base
    frame unless named)."""

    cycle: int
    wall: float
    q: np.ndarray
    qd: np.ndarray
    qd_cmd: np.ndarray
    tip_pose: np.ndarray
    tip_force: np.ndarray  # estimated, on the tip
    sclera_force: np.ndarray  # estimated, on the shaft
    force_valid: bool
    fbg: np.ndarray | None
    true_tip_force: np.ndarray | None
    true_sclera_force: np.ndarray | None
    handle_wrench: np.ndarray | None = None  # the handle sensor's reading (H frame), when due


def _maybe(row, name):
    a, n = FIELDS[name]
    v = row[a:a + n]
    return None if np.isnan(v[0]) else v.copy()


def snapshot(row: np.ndarray) -> Snapshot:
    """The :class:`Snapshot` of a row (copies)."""
    def f(name):
        a, n = FIELDS[name]
        return row[a:a + n].copy()
    return Snapshot(int(row[0]), float(row[1]), f("q"), f("qd"), f("qd_cmd"),
                    f("tip_pose").reshape(4, 4), f("tip_force"), f("sclera_force"),
                    bool(row[45]), _maybe(row, "fbg"), _maybe(row, "true_tip_force"),
                    _maybe(row, "true_sclera_force"), _maybe(row, "handle_wrench"))


class StateRing:
    """``slots`` rows of :data:`WIDTH` float64 in shared memory: ``put`` (one writer),
    ``rows_since`` / ``latest`` (readers, in this process or another)."""

    def __init__(self, slots: int = SLOTS, *, fd: int | None = None):
        if isinstance(slots, bool) or not isinstance(slots, int) or slots < 2:
            raise ValueError(f"slots: expected an integer >= 2 (got {slots!r})")
        self.slots = slots
        size = _HEAD + slots * WIDTH * 8
        self.owner = fd is None
        if fd is None:
            if hasattr(os, "memfd_create"):
                fd = os.memfd_create("sheris-state-ring", 0)  # not inherited unless passed
            else:  # pragma: no cover (not Linux)
                f = tempfile.TemporaryFile()
                fd = os.dup(f.fileno())
                f.close()
            os.ftruncate(fd, size)
        self.fd = fd
        self._map = mmap.mmap(fd, size)
        self._head = np.frombuffer(self._map, dtype=np.int64, count=1)
        self.rows = np.frombuffer(self._map, dtype=np.float64, offset=_HEAD,
                                  count=slots * WIDTH).reshape(slots, WIDTH)
        if self.owner:
            self._head[0] = 0
            self.rows[:, 0] = -1.0

    @property
    def head(self) -> int:
        """The last cycle written (0: none yet)."""
        return int(self._head[0])

    def put(self, cycle: int, row: np.ndarray) -> None:
        """Write ``row`` (:data:`WIDTH`,) as cycle ``cycle`` (> the last one)."""
        slot = self.rows[cycle % self.slots]
        slot[0] = -1.0
        slot[1:] = row[1:]
        slot[0] = cycle
        self._head[0] = cycle

    def put_parts(self, cycle: int, parts) -> None:
        """Write cycle ``cycle``'s row from its fields after the stamp, in :data:`FIELDS`
        order (arrays or sequences, :data:`WIDTH` - 1 numbers in all), straight into its slot:
        one copy, no staging row."""
        slot = self.rows[cycle % self.slots]
        slot[0] = -1.0
        np.concatenate(parts, out=slot[1:])
        slot[0] = cycle
        self._head[0] = cycle

    def get(self, cycle: int) -> np.ndarray | None:
        """A copy of cycle ``cycle``'s row, or None if it was overwritten (or is not there)."""
        slot = self.rows[cycle % self.slots]
        row = slot.copy()
        if row[0] != cycle or slot[0] != cycle:
            return None
        return row

    def rows_since(self, last: int) -> tuple[list[np.ndarray], int]:
        """The rows after cycle ``last`` still in the ring (oldest first) and how many were
        lost (overwritten before they were read)."""
        head = self.head
        first = max(last + 1, head - self.slots + 1)
        lost = first - (last + 1)
        rows = []
        for c in range(first, head + 1):
            row = self.get(c)
            if row is None:
                lost += 1
            else:
                rows.append(row)
        return rows, lost

    def latest(self) -> np.ndarray | None:
        """The newest row (None before the first)."""
        for _ in range(3):  # the writer may be overwriting it right now: take the next
            head = self.head
            if head == 0:
                return None
            row = self.get(head)
            if row is not None:
                return row
        return None

    def close(self) -> None:
        self._head = self.rows = None
        try:
            self._map.close()
        except BufferError:  # a view still exported somewhere: the GC closes it
            pass
        if self.fd is not None:
            os.close(self.fd)
            self.fd = None


class RowBuilder:
    """The control thread's staging row: fields set by name, then ``put`` into the ring."""

    def __init__(self):
        self.row = np.full(WIDTH, np.nan)
        self._slices = {name: slice(a, a + n) for name, (a, n) in FIELDS.items()}

    def set(self, name: str, value) -> None:
        self.row[self._slices[name]] = value

    def clear(self, name: str) -> None:
        self.row[self._slices[name]] = np.nan
