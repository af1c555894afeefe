"""Motion planning inside the eye: validity (ValidQ), linear interpolation, PRM roadmaps with
OMPL, and timing with Ruckig. Units: m, rad, s. See docs/planning.md."""

from .options import PlanningOptions, ValidityOptions
from .validity import CHECKS, CheckResult, ValidityChecker, ValidityReport

__all__ = ["CHECKS", "CheckResult", "PlanningOptions", "ValidityChecker", "ValidityOptions",
           "ValidityReport"]
