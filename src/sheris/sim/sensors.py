"""The sensor log: samples at the sensor rate, FBG wavelengths computed in batches.

The FBG wavelengths are a pure function of a sample (joints, forces, temperature) plus noise,
and nothing in the physics depends on them, so they are computed for many samples at once
(``FbgSensor.wavelength_shifts_batch``) whenever they are read, or every ``CHUNK`` samples.
The noise comes from one generator, drawn sample after sample, so the values do not depend on
when the batches are cut.
"""

from __future__ import annotations

import numpy as np

from .recording import CHANNELS, Recording

CHUNK = 2048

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


class SensorLog:
    """Rows of samples; keeps them while recording, otherwise only the latest one."""

    def __init__(self, fbg_sensor, rng: np.random.Generator, noise: bool,
                 temperature_change: float):
        self._sensor = fbg_sensor
        self._rng = rng
        self._noise = noise
        self._temperature = temperature_change
        self._chunk = np.zeros((CHUNK, WIDTH))
        self._n = 0            # rows in the current chunk
        self._done = 0         # rows of the current chunk whose FBG is computed
        self._kept: list[np.ndarray] = []
        self.recording = False
        self._last = None

    def add(self, t, q, qd, q_cmd, tip_pose, rcm_error, tip_force, sclera_force, eye_rotation):
        """Append one sample (the FBG column is filled later)."""
        if self._n == CHUNK:
            self._retire()
        row = self._chunk[self._n]
        row[0] = t
        row[1:8] = q
        row[8:15] = qd
        row[15:22] = q_cmd
        row[22:38] = tip_pose.ravel()
        row[38] = rcm_error
        row[39:42] = tip_force
        row[42:45] = sclera_force
        row[54:57] = eye_rotation
        self._n += 1

    def set_latest_command(self, q_cmd) -> None:
        """Replace the latest sample's command: a command given at a sample's instant is the
        one in effect from that sample on."""
        if self._n:
            self._chunk[self._n - 1, 15:22] = q_cmd
        elif self._last is not None:
            self._last[15:22] = q_cmd

    def _compute_fbg(self) -> None:
        rows = self._chunk[self._done:self._n]
        if not len(rows):
            return
        q = rows[:, _COLUMNS["q"]]
        R_base_tip = rows[:, _COLUMNS["tip_pose"]].reshape(-1, 4, 4)[:, :3, :3]
        tip_force_in_tip = np.einsum("nji,nj->ni", R_base_tip, rows[:, _COLUMNS["tip_force_in_base"]])
        # The sensor model puts the sclera contact on the shaft at the nominal trocar; where it
        # sees the trocar beyond the snake base (only at the very edge of the shaft, or with
        # the eye turned) the shaft carries no sclera force for it.
        dist = self._sensor.robot.to_eye_batch(q)[0][:, 0]
        sclera = np.where(dist[:, None] < 0.0, 0.0, rows[:, _COLUMNS["sclera_force_in_base"]])
        rows[:, _COLUMNS["fbg"]] = self._sensor.wavelength_shifts_batch(
            q, tip_force_in_tip, sclera,
            temperature_change=self._temperature, noise=self._noise, rng=self._rng)
        self._done = self._n

    def _retire(self) -> None:
        self._compute_fbg()
        if self.recording:
            self._kept.append(self._chunk[:self._n].copy())
        self._last = self._chunk[self._n - 1].copy()
        self._n = self._done = 0

    def latest(self) -> np.ndarray | None:
        """The latest sample row, FBG included (None before the first sample)."""
        self._compute_fbg()
        if self._n:
            return self._chunk[self._n - 1]
        return self._last

    def start(self) -> None:
        """Keep the samples from now on (the latest one included, as the first row)."""
        self._compute_fbg()
        self._kept = []
        if self._n:  # keep only the latest sample of what came before
            self._chunk[0] = self._chunk[self._n - 1]
            self._n = self._done = 1
        self.recording = True

    def stop(self, meta: dict) -> Recording:
        """The samples kept since :meth:`start` as a :class:`Recording`."""
        self._compute_fbg()
        rows = np.concatenate(self._kept + [self._chunk[:self._n]]) if self._kept or self._n \
            else np.zeros((0, WIDTH))
        self._kept = []
        self.recording = False
        n = len(rows)
        channels = {name: rows[:, cols].reshape(n, *CHANNELS[name])
                    for name, cols in _COLUMNS.items()}
        return Recording(**channels, meta=meta)

    @staticmethod
    def unpack(row: np.ndarray) -> dict:
        """A row as named channels."""
        return {name: (row[cols].reshape(CHANNELS[name]) if CHANNELS[name] else float(row[cols][0]))
                for name, cols in _COLUMNS.items()}
