"""CSV files of the force tools: rig readings, samples to estimate, estimates. SI units; one
header row naming the columns; numbers in full precision, ``nan`` for unknown values."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from .campaign import RigData
from .estimator import ForceEstimate
from .status import format_status

SHIFTS = tuple(f"dl_{k}" for k in range(9))  # m, interrogator order
RIG = ("tip_fx", "tip_fy", "tip_fz", "shaft_fx", "shaft_fy", "shaft_fz", "shaft_position")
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


def read_rig(path) -> RigData:
    t = CsvTable(path)
    loads = t.numbers(RIG)
    return RigData(loads[:, 0:3], loads[:, 3:6], loads[:, 6], t.numbers(SHIFTS, finite=False))


def write_rig(path, data: RigData) -> Path:
    cols = [*data.tip_force.T, *data.shaft_force.T, data.shaft_position, *data.shifts.T]
    return write_csv(path, RIG + SHIFTS, cols)


def write_samples(path, joint_names, q, shifts, truth=None) -> Path:
    """Samples to estimate: joints (N, 7), shifts (N, 9), optional truth (N, 7) columns."""
    cols = [*np.asarray(q).T, *np.asarray(shifts).T]
    header = tuple(joint_names) + SHIFTS
    if truth is not None:
        cols += list(np.asarray(truth).T)
        header += TRUTH
    return write_csv(path, header, cols)


def read_samples(path, joint_names) -> tuple[np.ndarray, np.ndarray]:
    """``(q (N, 7), shifts (N, 9))``; joints must be finite, shifts may be NaN (faults)."""
    t = CsvTable(path)
    return t.numbers(tuple(joint_names)), t.numbers(SHIFTS, finite=False)


ESTIMATE = ("tip_fx", "tip_fy", "tip_fz", "tip_std_x", "tip_std_y", "tip_std_z",
            "axial_observable", "axial_std", "lever_x", "lever_y", "lever_z",
            "sclera_fx", "sclera_fy", "sclera_fz", "sclera_std_x", "sclera_std_y",
            "sclera_std_z", "insertion_depth", "insertion_depth_std", "locating_force",
            "contact_x", "contact_y", "contact_z", "kinematic_insertion_depth", "status",
            "status_names")


def write_estimate(path, e: ForceEstimate) -> Path:
    """Estimates: tip force in T, sclera force and contact point in B (N, m), status."""
    cols = [*e.tip_force_in_tip.T, *e.tip_force_std_in_tip.T, e.axial_observable.astype(int),
            e.axial_std, *e.lever_direction_in_tip.T, *e.sclera_force_in_base.T,
            *e.sclera_force_std_in_base.T, e.insertion_depth, e.insertion_depth_std,
            e.locating_force, *e.contact_point_in_base.T, e.kinematic_insertion_depth,
            [str(int(s)) for s in e.status], [format_status(s) for s in e.status]]
    return write_csv(path, ESTIMATE, cols)
