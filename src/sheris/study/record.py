"""The result of one study run as a small JSON record: its drawn values, its metrics (SI) and
which goals it met. What the aggregates read (the run file holds the rest)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from ..evaluation.report import GOALS as _REPORT_GOALS

FORMAT = "sheris.study-run/1"

#: The metrics of a run: name -> (unit, which way is worse: "high" or "low", description).
METRICS = {
    "tip_rms": ("m", "high", "tip position error, RMS over the run"),
    "tip_max": ("m", "high", "tip position error, max"),
    "direction_rms": ("rad", "high", "tip direction error, RMS"),
    "direction_max": ("rad", "high", "tip direction error, max"),
    "rcm_max": ("m", "high", "RCM error, max"),
    "retina_min": ("m", "low", "smallest depth of the snake inside the retina sphere"),
    "lens_min": ("m", "low", "smallest gap to the lens"),
    "light_pipe_min": ("m", "low", "smallest gap to the light pipe"),
    "tip_force_max": ("N", "high", "true tip force, max"),
    "sclera_force_max": ("N", "high", "true sclera force, max"),
    "tip_force_error_max": ("N", "high", "|estimated - true| tip force magnitude, max (the "
                            "controller's model of the FBG)"),
    "violations": ("samples", "high", "samples beyond a constraint, all constraints"),
    "safe_stops": ("cycles", "high", "controller cycles that stopped (safe_stop or fault)"),
}
#: Metrics that are this host's timing, not the run's behaviour (not compared across engines).
TIMING = ("controller_p99", "wall_seconds")
#: The goals: the evaluation's performance goals (``sheris.evaluation.report.GOALS``) as
#: name -> (metric, largest value that passes, SI).
GOALS = {"tip_rms": ("tip_rms", _REPORT_GOALS["tip RMS [um]"] / 1e6),
         "rcm": ("rcm_max", _REPORT_GOALS["RCM max [um]"] / 1e6),
         "violations": ("violations", _REPORT_GOALS["violations"])}


def _finite(x) -> float | None:
    x = float(x)
    return x if math.isfinite(x) else None


def _model_estimates(model_robot, recording):
    """Tip and sclera force magnitude estimates (N,) from the recorded FBG wavelengths with the
    estimator of the robot the controller knows (``metrics.series`` uses the run's own)."""
    from ..evaluation.metrics import FBG_AVERAGE
    from ..force import ForceEstimator

    rec = recording
    k = min(FBG_AVERAGE, len(rec.t))
    c = np.cumsum(np.vstack((np.zeros((1, 9)), rec.fbg)), axis=0)
    n = np.minimum(np.arange(1, len(rec.t) + 1), k)
    fbg = (c[1:] - c[np.arange(len(rec.t)) + 1 - n]) / n[:, None]
    est = ForceEstimator.from_robot(model_robot).estimate(fbg, rec.q, n_averaged=k)
    return (np.linalg.norm(est.tip_force_in_tip, axis=1),
            np.linalg.norm(est.sclera_force_in_base, axis=1))


def run_metrics(true_robot, model_robot, run) -> dict:
    """The :data:`METRICS` of ``run`` (geometry with the simulated robot: the real tool in the
    real eye; force estimates with the controller's model of the sensor), plus the timing."""
    from ..evaluation import series, summarise

    s = series(true_robot, run)
    if model_robot.params.sections.get("force_sensor") != \
            true_robot.params.sections.get("force_sensor"):
        tip, sclera = _model_estimates(model_robot, run.recording)
        s = dataclasses.replace(s, tip_force_estimate=tip, sclera_force_estimate=sclera)
    m = summarise(true_robot, run, s)
    err = np.abs(s.tip_force_estimate - s.tip_force)
    return {
        "tip_rms": m.position_rms, "tip_max": m.position_max,
        "direction_rms": m.direction_rms, "direction_max": m.direction_max,
        "rcm_max": m.rcm_max, "retina_min": m.retina_min, "lens_min": m.lens_min,
        "light_pipe_min": m.light_pipe_min, "tip_force_max": m.tip_force_max,
        "sclera_force_max": m.sclera_force_max,
        "tip_force_error_max": _finite(np.nanmax(err)) if np.any(np.isfinite(err)) else None,
        "violations": m.violations_total,
        **{f"violations_{k}": v for k, v in m.violations.items()},
        "safe_stops": m.statuses["safe_stop"] + m.statuses["fault"],
        "controller_p99": m.controller_p99,
    }


def passed(record: dict) -> dict:
    """``{goal: met}`` of a record; a run that failed to run meets none."""
    metrics = record.get("metrics")
    if metrics is None:
        return {g: False for g in GOALS}
    return {g: metrics[name] is not None and metrics[name] <= limit
            for g, (name, limit) in GOALS.items()}


def plain(x):
    """``x`` as JSON-ready Python: NaN and infinities as None, numpy scalars as numbers."""
    if isinstance(x, dict):
        return {str(k): plain(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [plain(v) for v in x]
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, (int, np.integer)):
        return int(x)
    if isinstance(x, (float, np.floating)):
        return _finite(x)
    return x
