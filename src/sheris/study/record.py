"""The result of one study run as a small JSON record: its drawn values, its metrics (SI) and
which goals it met (those of its mode). What the aggregates read (the run file holds the rest)."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from ..evaluation.report import GOALS as _REPORT_GOALS

FORMAT = "sheris.study-run/1"

#: The metrics of a tracking run (modes ``trajectory``, ``teleop``, ``planned``): name -> (unit,
#: which way is worse: "high" or "low", description).
TRACKING_METRICS = {
    "tip_rms": ("m", "high", "tip position error, RMS over the run"),
    "tip_max": ("m", "high", "tip position error, max"),
    "direction_rms": ("rad", "high", "tip direction error, RMS"),
    "direction_max": ("rad", "high", "tip direction error, max"),
    "rcm_max": ("m", "high", "RCM error, max (to the pivot the controller holds: the trocar, "
                "in cooperative runs plus the sclera-force term's offset)"),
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
#: The metrics of a cooperative run (``sheris.evaluation.cooperative.CooperativeMetrics``);
#: ``rcm_max``, ``sclera_force_max``, ``violations`` and ``safe_stops`` as above.
COOPERATIVE_METRICS = {
    "tip_rms_intended": ("m", "high", "tip error against the surgeon's intended path, RMS"),
    "tip_max_intended": ("m", "high", "tip error against the surgeon's intended path, max"),
    "tremor_attenuation": ("dB", "low", "hand tremor (referred to the tip) over the tip's, "
                           "power ratio in 8-12 Hz"),
    "tremor_tip_rms": ("m", "high", "tremor left at the tip, RMS"),
    "rcm_max": TRACKING_METRICS["rcm_max"],
    "port_offset_max": ("m", "high", "the shaft's offset from the (turned) eye's port, max"),
    "sclera_force_max": TRACKING_METRICS["sclera_force_max"],
    "sclera_above_bound": ("fraction", "high", "fraction of the run the true sclera force is "
                           "above the bound"),
    "sclera_over_bound": ("ratio", "high", "true sclera force's max over the bound"),
    "violations": TRACKING_METRICS["violations"],
    "refused_cycles": ("cycles", "high", "cycles the sclera-force term held (its FBG estimate "
                       "refused)"),
    "safe_stops": TRACKING_METRICS["safe_stops"],
}
#: Every metric a record may hold.
METRICS = {**TRACKING_METRICS, **COOPERATIVE_METRICS}
#: Metrics that are this host's timing, not the run's behaviour (not compared across engines).
TIMING = ("controller_p99", "wall_seconds", "cpu_seconds")


@dataclass(frozen=True)
class Goal:
    """A goal on one metric: met when its value is at most ``limit`` (at least, if
    ``at_least``); SI units."""

    metric: str
    limit: float
    at_least: bool = False

    def met(self, value) -> bool:
        if value is None:
            return False
        return value >= self.limit if self.at_least else value <= self.limit


#: The goals: the evaluation's performance goals (``sheris.evaluation.report.GOALS``) and the
#: cooperative mode's (``sheris evaluate --mode cooperative``, docs/control.md: attenuation
#: >= 20 dB, above the sclera bound < 1 % of the run, at most 1.5 times the bound).
GOALS = {"tip_rms": Goal("tip_rms", _REPORT_GOALS["tip RMS [um]"] / 1e6),
         "rcm": Goal("rcm_max", _REPORT_GOALS["RCM max [um]"] / 1e6),
         "violations": Goal("violations", _REPORT_GOALS["violations"]),
         "tremor": Goal("tremor_attenuation", 20.0, at_least=True),
         "sclera_time": Goal("sclera_above_bound", 0.01),
         "sclera_peak": Goal("sclera_over_bound", 1.5)}
#: Which goals a run of each mode is scored on (a mode not named: ``tracking``'s).
MODE_GOALS = {"tracking": ("tip_rms", "rcm", "violations"),
              "cooperative": ("tremor", "rcm", "violations", "sclera_time", "sclera_peak")}


def goals_of(mode: str | None) -> tuple[str, ...]:
    """The goals a run of ``mode`` is scored on."""
    return MODE_GOALS.get(mode, MODE_GOALS["tracking"])


def study_goals(modes) -> tuple[str, ...]:
    """The goals of runs of any of ``modes``, in :data:`GOALS` order."""
    wanted = {g for mode in modes for g in goals_of(mode)}
    return tuple(g for g in GOALS if g in wanted)


def mode_metrics(modes) -> tuple[str, ...]:
    """The metrics runs of any of ``modes`` have, in :data:`METRICS` order."""
    wanted = set()
    for mode in modes:
        wanted |= set(COOPERATIVE_METRICS if mode == "cooperative" else TRACKING_METRICS)
    return tuple(m for m in METRICS if m in wanted)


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
    """``{goal: met}`` over the goals of the record's mode; a run that failed to run meets
    none."""
    metrics = record.get("metrics")
    goals = goals_of(record.get("mode"))
    if metrics is None:
        return {g: False for g in goals}
    return {g: GOALS[g].met(metrics.get(GOALS[g].metric)) for g in goals}


def cooperative_metrics(robot, run) -> dict:
    """The :data:`COOPERATIVE_METRICS` of a cooperative run (the true ``robot``'s geometry),
    plus the timing."""
    from ..evaluation.cooperative import summarise_cooperative

    m = summarise_cooperative(robot, run)
    return {
        "tip_rms_intended": m.tip_rms, "tip_max_intended": m.tip_max,
        "tremor_attenuation": m.tremor_attenuation_db, "tremor_tip_rms": m.tremor_tip_rms,
        "rcm_max": m.rcm_max, "port_offset_max": m.port_offset_max,
        "sclera_force_max": m.sclera_force_max, "sclera_above_bound": m.time_above_bound,
        "sclera_over_bound": m.sclera_max_over_bound, "violations": m.violations_total,
        **{f"violations_{k}": v for k, v in m.violations.items()},
        "refused_cycles": m.refused_cycles,
        "safe_stops": m.statuses.get("safe_stop", 0) + m.statuses.get("fault", 0),
        "controller_p99": m.controller_p99,
    }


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
