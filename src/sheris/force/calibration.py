"""Calibration: least-squares fit of K_I, K_II, K_III and the bias from rig readings, its
residuals and held-out validation, and calibration files (versioned JSON, validated).

Procedure (the seed's): the bias first, the mean of the unloaded readings; then each segment's
matrix by linear least squares of its bias-free shifts on the loads it carries, computed from
the known loads and positions on the straight tool — tip loads for K_I, tip and shaft loads
(known moments) for K_II and K_III.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..model.fields import ParameterError, Table
from .campaign import RigData
from .estimator import ForceEstimator
from .params import SEGMENT_GRATINGS, SEGMENTS, Calibration, check_bias, check_matrix
from .sensor import segment_loads

FORMAT = "sheris.force_calibration/1"
UNITS = {"K_I": "m/N", "K_II": "m/(N*m)", "K_III": "m/(N*m)", "bias": "m"}


@dataclass(frozen=True)
class FitReport:
    """How well the fit explains its data: per segment, the readings used and the RMS
    residual (m) of the three gratings; ``condition``: the condition number of each
    segment's load matrix (large means the loads did not span two lateral directions well)."""

    readings: tuple[int, int, int]
    unloaded: int
    residual_rms: tuple[float, float, float]
    condition: tuple[float, float, float]

    def to_dict(self) -> dict:
        return {"readings": list(self.readings), "unloaded": self.unloaded,
                "residual_rms": list(self.residual_rms), "condition": list(self.condition)}


def fit(sensor_or_estimator, data: RigData) -> tuple[Calibration, FitReport]:
    """Fit a calibration to rig data. ``sensor_or_estimator`` supplies the segment positions
    and the nominal lever arm (an ``FbgSensor`` or ``ForceEstimator``). ValueError when the
    data cannot determine a matrix (no unloaded reading, loads in fewer than two lateral
    directions for a segment, non-finite readings)."""
    params, lever = sensor_or_estimator.params, sensor_or_estimator.lever_I
    if not np.all(np.isfinite(data.shifts)):
        i = int(np.argmax(~np.isfinite(data.shifts).all(axis=1)))
        raise ValueError(f"shifts[{i}]: rig readings must be finite "
                         f"(got {data.shifts[i].tolist()!r})")
    snake = sensor_or_estimator.robot.params.snake.length
    loads = segment_loads(params, lever, data.geometry(snake), data.tip_force, data.shaft_force)
    unloaded = ~np.any(loads != 0.0, axis=(1, 2))
    if not unloaded.any():
        raise ValueError("rig data: no unloaded reading to take the bias from")
    bias = data.shifts[unloaded].mean(axis=0)
    mats, used, rms, cond = [], [], [], []
    for j, name in enumerate(SEGMENTS):
        idx = list(SEGMENT_GRATINGS[j])
        rows = np.any(loads[:, j] != 0.0, axis=1)
        A = loads[rows, j]
        s = np.linalg.svd(A, compute_uv=False) if len(A) >= 2 else np.zeros(2)
        if len(A) < 2 or s[1] <= 1e-9 * s[0]:
            raise ValueError(f"rig data: segment {name} needs loads in at least two lateral "
                             f"directions (got {int(rows.sum())} loaded readings)")
        B = data.shifts[rows][:, idx] - bias[idx]
        Kt, *_ = np.linalg.lstsq(A, B, rcond=None)
        mats.append(check_matrix(f"K_{name}", Kt.T.tolist()))
        resid = B - A @ Kt
        used.append(int(rows.sum()))
        rms.append(float(np.sqrt(np.mean(resid ** 2))))
        cond.append(float(s[0] / s[1]))
    report = FitReport(tuple(used), int(unloaded.sum()), tuple(rms), tuple(cond))
    return Calibration(*mats, bias=bias), report


def validate(estimator: ForceEstimator, data: RigData, *, n_averaged: int = 200) -> dict:
    """Errors of the estimator (with its calibration) on held-out rig loads: RMS and max of
    the tip force (lateral: the rig's snake is straight), of the sclera force, and of the
    contact position where the estimator reports it. N and m."""
    snake = estimator.robot.params.snake.length
    est = estimator.estimate_from_geometry(data.shifts, data.geometry(snake),
                                           n_averaged=n_averaged)
    tip_err = np.linalg.norm(est.tip_force_in_tip - data.tip_force * [1, 1, 0], axis=1)
    sclera_err = np.linalg.norm(est.sclera_force_in_base - data.shaft_force * [1, 1, 0], axis=1)
    known = est.depth_known
    depth_err = np.abs(est.insertion_depth[known] - data.shaft_position[known])

    def stats(e):
        e = e[np.isfinite(e)]
        return {"rms": float(np.sqrt(np.mean(e ** 2))) if len(e) else None,
                "max": float(e.max()) if len(e) else None, "count": int(len(e))}

    return {"readings": len(data), "tip_force": stats(tip_err),
            "sclera_force": stats(sclera_err), "contact_position": stats(depth_err)}


# ---- files ----------------------------------------------------------------------------------

def to_document(calibration: Calibration, *, report: FitReport | None = None,
                validation: dict | None = None, source: str | None = None) -> dict:
    doc = {"format": FORMAT, "units": dict(UNITS), **calibration.to_dict()}
    if report is not None or validation is not None:
        doc["fit"] = {**(report.to_dict() if report else {}), "validation": validation}
    if source is not None:
        doc["source"] = source
    return doc


def save_calibration(path, calibration: Calibration, **kwargs) -> Path:
    """Write a calibration file (JSON, ``format = sheris.force_calibration/1``);
    ``ParameterError`` naming the file when it cannot be written."""
    path = Path(path)
    text = json.dumps(to_document(calibration, **kwargs), indent=2) + "\n"
    try:
        path.write_text(text, encoding="utf-8")
    except OSError as exc:
        raise ParameterError("file", f"cannot write: {exc.strerror}", str(path)) from None
    return path


def calibration_from_document(doc) -> Calibration:
    """Validate a parsed calibration document; ``ParameterError`` names the bad field."""
    t = Table(doc, "")
    fmt = t.string("format")
    if fmt != FORMAT:
        raise ParameterError("format", f"unsupported calibration format, expected {FORMAT!r}",
                             fmt)
    units = t.table("units")
    for key, unit in UNITS.items():
        got = units.string(key)
        if got != unit:
            raise ParameterError(f"units.{key}", f"must be {unit!r}", got)
    units.finish()
    mats = {k: check_matrix(k, t.raw(k)) for k in ("K_I", "K_II", "K_III")}
    bias = check_bias("bias", t.raw("bias"))
    if t.has("fit"):
        t.table("fit")  # free-form record of the fit; only its type is checked
    if t.has("source"):
        t.string("source")
    t.finish()
    return Calibration(bias=bias, **mats)


def load_calibration(path) -> Calibration:
    """Read and validate a calibration file; ``ParameterError`` names the file or field."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise ParameterError("file", f"cannot read: {exc.strerror}", str(path)) from None
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ParameterError("file", f"not valid JSON: {exc}", str(path)) from None
    return calibration_from_document(doc)
