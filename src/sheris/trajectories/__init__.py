"""The standard tip trajectories in the eye, time-parameterised with Ruckig and checked with
the inverse kinematics. Units: m, rad, s; eye frame E. Start with :func:`standard_set`."""

from .._lazy import lazy_exports
from .names import STANDARD

# The rest loaded on first use (PEP 562): scipy's spatial module costs ~1 s to import, and
# reading run files needs only the names.
_EXPORTS = {"Path": "paths", "Segment": "paths", "curve": "paths", "line": "paths",
            "build": "standard", "build_path": "standard", "standard_path": "standard",
            "standard_set": "standard", "TimedSamples": "timing", "TimingLimits": "timing",
            "time_parameterise": "timing", "Trajectory": "trajectory"}

__all__ = sorted(["STANDARD", *_EXPORTS])

__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
