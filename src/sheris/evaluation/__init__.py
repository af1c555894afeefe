"""Evaluation of the constrained controller on the standard trajectories in simulation:
runs (saved to and loaded from run files), metrics and the self-contained HTML report
(``sheris evaluate``, ``sheris report``)."""

from .metrics import Metrics, Series, series, summarise, violations
from .run import run_trajectory
from .runfile import ControlLog, EvaluationRun, RobotInfo, TrajectoryInfo

__all__ = ["ControlLog", "EvaluationRun", "Metrics", "RobotInfo", "Series", "TrajectoryInfo",
           "run_trajectory", "series", "summarise", "violations"]
