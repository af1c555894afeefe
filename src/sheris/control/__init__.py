"""Constrained control of SHER + I²RIS in the eye: the QP velocity controller and its modes.

Units: m, rad, s. Targets are in the eye frame E. Start with :class:`Controller`.
"""

from .config import ControllerConfig
from .constraints import GROUPS, Clearances
from .controller import ControlOutput, Controller, ControllerData
from .target import TipTarget

__all__ = ["Controller", "ControllerConfig", "ControllerData", "ControlOutput", "TipTarget",
           "Clearances", "GROUPS"]
