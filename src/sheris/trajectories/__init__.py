"""The standard tip trajectories in the eye, time-parameterised with Ruckig and checked with
the inverse kinematics. Units: m, rad, s; eye frame E. Start with :func:`standard_set`."""

from .paths import Path, Segment, curve, line
from .standard import STANDARD, build, build_path, standard_path, standard_set
from .timing import TimedSamples, TimingLimits, time_parameterise
from .trajectory import Trajectory

__all__ = ["STANDARD", "Path", "Segment", "TimedSamples", "TimingLimits", "Trajectory", "build",
           "build_path", "curve", "line", "standard_path", "standard_set", "time_parameterise"]
