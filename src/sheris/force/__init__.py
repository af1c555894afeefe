"""Force sensing with the instrument's fibre Bragg gratings (FBGs): forward model, estimator of
tip force, sclera force and insertion depth, calibration and fault status. See docs/force.md.

Wavelength shifts are in m (1 pm = 1e-12 m), in interrogator order (fibre by fibre: segment I
= shifts 0, 3, 6; II = 1, 4, 7; III = 2, 5, 8). Forces in N, positions in m.
"""

from .estimator import ForceEstimate, ForceEstimator
from .geometry import ShaftGeometry, ShaftKinematics
from .monitor import ForceMonitor, GratingFault
from .params import Calibration, EstimatorSettings, SensorParams
from .sensor import FbgSensor
from .status import Status, format_status, status_names

__all__ = ["FbgSensor", "ForceEstimator", "ForceEstimate", "ForceMonitor", "GratingFault",
           "Calibration", "SensorParams",
           "EstimatorSettings", "ShaftGeometry", "ShaftKinematics", "Status", "status_names",
           "format_status"]
