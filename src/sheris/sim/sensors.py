"""The sensor log: samples at the sensor rate, FBG wavelengths computed in batches.

The rows are written by the simulation's stepper (``_core.SimStepper``: one row per sample,
straight into the current block); the log owns the blocks, computes their FBG columns and
keeps them while recording.

The FBG wavelengths are a pure function of a sample (joints, forces, temperature) plus noise,
and nothing in the physics depends on them, so they are computed when one is read, for every
sample since the last read, and at the latest every ``CHUNK`` samples: up to ``SMALL_BLOCK``
samples one by one in the C++ core (~1 µs each; a loop that reads every sample or two), more
as a batch (``FbgSensor.shifts_from_geometry``, ~1 µs a sample plus ~0.1 ms a call). Both give
the same numbers. The noise comes from one generator, drawn sample after sample, so the values
do not depend on when the batches are cut.

Samples live in chunks of ``CHUNK`` rows; a full chunk is never reused (a new one is
allocated, :meth:`SensorLog.retire`), so a reading handed out earlier still finds its row.
"""

from __future__ import annotations

import numpy as np

from .. import _core
from .recording import CHANNELS, Recording

CHUNK = 2048
#: Blocks of up to this many samples take the one-sample path (its cost grows with the samples,
#: the batch's has a fixed ~0.1 ms).
SMALL_BLOCK = 32

# Column layout of a sample row.
_WIDTHS = {name: int(np.prod(shape)) for name, shape in CHANNELS.items()}
_COLUMNS = {}
_start = 0
for _name, _w in _WIDTHS.items():
    _COLUMNS[_name] = slice(_start, _start + _w)
    _start += _w
WIDTH = _start
# add() writes the row by position: keep it in step with CHANNELS.
assert (_COLUMNS["tip_pose"], _COLUMNS["fbg"], WIDTH) == (slice(22, 38), slice(45, 54), 57)
FBG = _COLUMNS["fbg"]
_Q, _POSE, _TIP, _SCLERA = (_COLUMNS[k] for k in ("q", "tip_pose", "tip_force_in_base",
                                                 "sclera_force_in_base"))


class SensorLog:
    """Rows of samples; keeps them while recording, otherwise only the latest chunk.

    ``writer`` writes the rows: ``writer.set_block(chunk, rows)`` hands it a chunk with
    ``rows`` already used, ``writer.rows`` is how many it holds now (the stepper)."""

    def __init__(self, fbg_sensor, rng: np.random.Generator, noise: bool,
                 temperature_change: float, writer):
        self._sensor = fbg_sensor
        self._rng = rng
        self._noise = noise
        self._temperature = temperature_change
        self._writer = writer
        self._done = 0         # rows of the current chunk whose FBG is computed
        self._kept: list[np.ndarray] = []
        self._previous: np.ndarray | None = None  # the last full chunk (holds the latest row)
        self._new_chunk()
        self.recording = False

    def _new_chunk(self, first_row: np.ndarray | None = None) -> None:
        self._chunk = np.zeros((CHUNK, WIDTH))
        n = 0
        if first_row is not None:
            self._chunk[0] = first_row
            n = 1
        self._done = n
        self._writer.set_block(self._chunk, n)

    def _latest(self) -> tuple[np.ndarray, int] | None:
        """(chunk, row) of the latest sample."""
        n = self._writer.rows
        if n:
            return self._chunk, n - 1
        if self._previous is not None:
            return self._previous, CHUNK - 1
        return None

    def set_latest_command(self, q_cmd) -> None:
        """Replace the latest sample's command: a command given at a sample's instant is the
        one in effect from that sample on."""
        latest = self._latest()
        if latest is not None:
            chunk, i = latest
            chunk[i, 15:22] = q_cmd

    def _compute_fbg(self) -> None:
        n = self._writer.rows
        rows = self._chunk[self._done:n]
        if not len(rows):
            return
        t = self._temperature
        if len(rows) <= SMALL_BLOCK and type(t) is float and self._compute_small(rows, t):
            self._done = n
            return
        q = rows[:, _COLUMNS["q"]]
        R_base_tip = rows[:, _COLUMNS["tip_pose"]].reshape(-1, 4, 4)[:, :3, :3]
        tip_force_in_tip = np.einsum("nji,nj->ni", R_base_tip,
                                     rows[:, _COLUMNS["tip_force_in_base"]])
        geometry = self._sensor.kinematics.geometry(q)
        # The sensor model puts the sclera contact on the shaft at the nominal trocar; where it
        # sees the trocar beyond the snake base (only at the very edge of the shaft, or with
        # the eye turned) the shaft carries no sclera force for it.
        sclera = np.where(geometry.dist[:, None] < 0.0, 0.0,
                          rows[:, _COLUMNS["sclera_force_in_base"]])
        rows[:, FBG] = self._sensor.shifts_from_geometry(
            geometry, tip_force_in_tip, sclera,
            temperature_change=self._temperature, noise=self._noise, rng=self._rng)
        self._done = n

    def _compute_small(self, rows: np.ndarray, t: float) -> bool:
        """``_compute_fbg``'s numbers for a few rows, one core call each, written into their
        FBG columns; False if a row is not finite (the batch path then says where). The noise
        and the band edge as ``FbgSensor._finish`` does them (the same draws, one (n, 9)
        block), without its per-call lookups: a 1 kHz loop reads one row a cycle."""
        core, fbg_sim_shifts = self._sensor._core, _core.fbg_sim_shifts
        clamp = not self._noise
        for row in rows:
            if not fbg_sim_shifts(core, row[FBG], row[_Q], row[_POSE], row[_TIP], row[_SCLERA],
                                  t, t, t, clamp):
                return False
        if self._noise:
            shifts = rows[:, FBG]
            shifts += self._rng.normal(0.0, self._sensor.params.noise_std, shifts.shape)
            limit = self._sensor.params.saturation
            np.minimum(np.maximum(shifts, -limit, out=shifts), limit, out=shifts)
        return True

    def retire(self) -> None:
        """The current chunk is full: compute its FBG, keep it while recording, start a new
        one."""
        self._compute_fbg()
        if self.recording:
            self._kept.append(self._chunk)
        self._previous = self._chunk
        self._new_chunk()

    def fbg_reader(self):
        """A function returning the FBG shifts (9,) of the latest sample, computing them (and
        every sample before) only when called."""
        latest = self._latest()
        if latest is None:
            raise RuntimeError("no sample yet")
        chunk, i = latest

        def read() -> np.ndarray:
            if chunk is self._chunk and i >= self._done:
                self._compute_fbg()
            return chunk[i, FBG].copy()
        return read

    def start(self) -> None:
        """Keep the samples from now on (the latest one included, as the first row)."""
        self._compute_fbg()
        self._kept = []
        latest = self._latest()
        if latest is not None:
            chunk, i = latest
            self._new_chunk(chunk[i].copy())
            self._previous = None
        self.recording = True

    def stop(self, meta: dict) -> Recording:
        """The samples kept since :meth:`start` as a :class:`Recording`."""
        self._compute_fbg()
        rows = np.concatenate(self._kept + [self._chunk[:self._writer.rows]])
        self._kept = []
        self.recording = False
        n = len(rows)
        channels = {name: rows[:, cols].reshape(n, *CHANNELS[name])
                    for name, cols in _COLUMNS.items()}
        return Recording(**channels, meta=meta)
