"""Evaluation of the constrained controller on the standard trajectories in simulation:
runs, metrics and the self-contained HTML report (``sheris evaluate``)."""

from .metrics import Metrics, Series, series, summarise, violations
from .run import ControlLog, RunResult, run_trajectory

__all__ = ["ControlLog", "Metrics", "RunResult", "Series", "run_trajectory", "series",
           "summarise", "violations"]
