"""Motion planning inside the eye: validity (the seed's ValidQ), linear interpolation, PRM
roadmaps with OMPL, and timing with Ruckig. Units: m, rad, s. See docs/planning.md.

Start with ``Planner(Robot.reference())``: ``plan_eye``, ``plan_q``, ``plan_tip``, ``time``.
"""

from .motion import MotionChecker, MotionResult, linear_eye
from .options import PlanningOptions, ValidityOptions
from ..kinematics.target import TipTarget
from .planner import METHODS, Planner, PlanResult
from .roadmap import PLANNERS, Roadmap, RoadmapPath
from .timing import TimedTrajectory, time_path
from .validity import CHECKS, CheckResult, ValidityChecker, ValidityReport

__all__ = ["CHECKS", "CheckResult", "METHODS", "MotionChecker", "MotionResult", "PLANNERS",
           "PlanResult", "Planner", "PlanningOptions", "Roadmap", "RoadmapPath", "TimedTrajectory",
           "TipTarget", "ValidityChecker", "ValidityOptions", "ValidityReport", "linear_eye",
           "time_path"]
