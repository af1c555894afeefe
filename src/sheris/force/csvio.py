"""CSV files of the force tools: rig readings, samples to estimate, estimates. SI units; one
header row naming the columns; numbers in full precision, ``nan`` for unknown values. Rig and
sample files carry ``n_averaged``, the interrogator samples averaged in each row, so that an
estimate of them knows its noise."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from .campaign import RigData
from .estimator import ForceEstimate
from .status import format_status

SHIFTS = tuple(f"dl_{k}" for k in range(9))  # m, interrogator order
RIG = ("tip_fx", "tip_fy", "tip_fz", "shaft_fx", "shaft_fy", "shaft_fz", "shaft_position")
AVERAGED = "n_averaged"  # interrogator samples per row (an integer >= 1)
TRUTH = ("true_tip_fx", "true_tip_fy", "true_tip_fz", "true_sclera_fx", "true_sclera_fy",
         "true_sclera_fz", "true_insertion_depth")


class CsvTable:
    """A CSV file read as named text columns; :meth:`numbers` converts with clear errors."""

    def __init__(self, path):
        self.path = Path(path)
        try:
            with self.path.open(newline="", encoding="utf-8") as fh:
                rows = list(csv.reader(fh))
        except OSError as exc:
            raise ValueError(f"{path}: cannot read: {exc.strerror}") from None
        rows = [r for r in rows if r and any(c.strip() for c in r)]
        if not rows:
            raise ValueError(f"{path}: empty, expected a header row and data rows")
        self.header = [h.strip() for h in rows[0]]
        self.rows = rows[1:]
        if not self.rows:
            raise ValueError(f"{path}: no data rows")
        for i, r in enumerate(self.rows):
            if len(r) != len(self.header):
                raise ValueError(f"{path}: row {i + 2} has {len(r)} fields, the header "
                                 f"{len(self.header)}")

    def numbers(self, names, *, finite: bool = True) -> np.ndarray:
        """(rows, len(names)) floats; ValueError naming the missing column or bad cell."""
        missing = [n for n in names if n not in self.header]
        if missing:
            raise ValueError(f"{self.path}: missing column {missing[0]!r} "
                             f"(needs {', '.join(names)})")
        cols = [self.header.index(n) for n in names]
        out = np.empty((len(self.rows), len(cols)))
        for i, r in enumerate(self.rows):
            for k, c in enumerate(cols):
                text = r[c].strip()
                try:
                    v = float(text)
                except ValueError:
                    raise ValueError(f"{self.path}: row {i + 2}, column {names[k]!r}: not a "
                                     f"number (got {text!r})") from None
                if finite and not np.isfinite(v):
                    raise ValueError(f"{self.path}: row {i + 2}, column {names[k]!r}: must "
                                     f"be finite (got {text!r})")
                out[i, k] = v
        return out

    def averaging(self) -> np.ndarray | None:
        """(rows,) int, the ``n_averaged`` column, or None if the file has none; ValueError
        naming the row unless each is an integer >= 1."""
        if AVERAGED not in self.header:
            return None
        a = self.numbers((AVERAGED,))[:, 0]
        bad = np.flatnonzero((a < 1) | (a != np.round(a)))
        if len(bad):
            raise ValueError(f"{self.path}: row {bad[0] + 2}, column {AVERAGED!r}: expected an "
                             f"integer >= 1 (got {a[bad[0]]!r})")
        return a.astype(int)


def _cell(v) -> str:
    if isinstance(v, str):
        return v
    if isinstance(v, (bool, int, np.integer, np.bool_)):
        return str(int(v))
    v = float(v)
    return repr(v) if np.isfinite(v) else ("nan" if np.isnan(v) else ("inf" if v > 0 else "-inf"))


def write_csv(path, header, columns) -> Path:
    """Write columns (each (rows,) numbers or strings) under ``header``."""
    path = Path(path)
    rows = zip(*columns)
    try:
        with path.open("w", newline="", encoding="utf-8") as fh:
            w = csv.writer(fh)
            w.writerow(header)
            for r in rows:
                w.writerow([_cell(v) for v in r])
    except OSError as exc:
        raise ValueError(f"{path}: cannot write: {exc.strerror}") from None
    return path


def read_rig(path) -> tuple[RigData, np.ndarray | None]:
    """``(readings, n_averaged (M,) or None)`` of a rig file."""
    t = CsvTable(path)
    loads = t.numbers(RIG)
    return RigData(loads[:, 0:3], loads[:, 3:6], loads[:, 6], t.numbers(SHIFTS, finite=False)), \
        t.averaging()


def write_rig(path, data: RigData, n_averaged: int) -> Path:
    cols = [*data.tip_force.T, *data.shaft_force.T, data.shaft_position, *data.shifts.T,
            [int(n_averaged)] * len(data)]
    return write_csv(path, RIG + SHIFTS + (AVERAGED,), cols)


def write_samples(path, joint_names, q, shifts, n_averaged: int, truth=None) -> Path:
    """Samples to estimate: joints (N, 7), shifts (N, 9) each the mean of ``n_averaged``
    interrogator samples, optional truth (N, 7) columns."""
    cols = [*np.asarray(q).T, *np.asarray(shifts).T, [int(n_averaged)] * len(q)]
    header = tuple(joint_names) + SHIFTS + (AVERAGED,)
    if truth is not None:
        cols += list(np.asarray(truth).T)
        header += TRUTH
    return write_csv(path, header, cols)


def read_samples(path, joint_names) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """``(q (N, 7), shifts (N, 9), n_averaged (N,) or None)``; joints must be finite, shifts
    may be NaN (faults); ``n_averaged`` is None when the file has no such column."""
    t = CsvTable(path)
    return t.numbers(tuple(joint_names)), t.numbers(SHIFTS, finite=False), t.averaging()


ESTIMATE = ("tip_fx", "tip_fy", "tip_fz", "tip_std_x", "tip_std_y", "tip_std_z",
            "tip_lateral_fx", "tip_lateral_fy", "tip_lateral_fz", "tip_lateral_std_x",
            "tip_lateral_std_y", "tip_lateral_std_z",
            "axial_observable", "axial_std", "lever_x", "lever_y", "lever_z",
            "sclera_fx", "sclera_fy", "sclera_fz", "sclera_std_x", "sclera_std_y",
            "sclera_std_z", "insertion_depth", "insertion_depth_std", "locating_force",
            "contact_x", "contact_y", "contact_z", "kinematic_insertion_depth", AVERAGED,
            "status", "status_names")
#: A tip-frame axis with less of the lever than this is not touched by the along-lever part.
LEVER_FREE = 1e-9


def write_estimate(path, e: ForceEstimate, lateral: ForceEstimate, n_averaged) -> Path:
    """Estimates: tip force in T, sclera force and contact point in B (N, m), status.

    ``tip_f*`` is the 3-D tip force: where the component along the lever is not observable
    (``AXIAL_UNOBSERVABLE``) each T component it enters is unknown and left NaN with its std
    (for a straight snake: ``tip_fz``), as the estimate does not know it. ``tip_lateral_f*``
    is the part across the lever (what segment I measures) with its std, from ``lateral``:
    the same samples estimated with every along-lever component unobservable.
    ``n_averaged``: (N,) or a number, the averaging the estimate assumed per row."""
    partial = ~e.axial_observable[:, None] & (np.abs(e.lever_direction_in_tip) > LEVER_FREE)
    tip = np.where(partial, np.nan, e.tip_force_in_tip)
    tip_std = np.where(partial, np.nan, e.tip_force_std_in_tip)
    averaged = np.broadcast_to(np.asarray(n_averaged, dtype=int), (len(e),))
    cols = [*tip.T, *tip_std.T, *lateral.tip_force_in_tip.T, *lateral.tip_force_std_in_tip.T,
            e.axial_observable.astype(int),
            e.axial_std, *e.lever_direction_in_tip.T, *e.sclera_force_in_base.T,
            *e.sclera_force_std_in_base.T, e.insertion_depth, e.insertion_depth_std,
            e.locating_force, *e.contact_point_in_base.T, e.kinematic_insertion_depth,
            averaged, [str(int(s)) for s in e.status], [format_status(s) for s in e.status]]
    return write_csv(path, ESTIMATE, cols)
