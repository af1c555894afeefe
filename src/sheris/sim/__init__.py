"""Simulation of SHER + I²RIS in the eye on MuJoCo: velocity-controlled joints, sclera and retina
contact models, FBG sensors, headless video, recordings.

``Simulation(robot, SimOptions(...))``; ``reset(q0)``, ``command_velocity(qd)``, ``step(n)``,
``state()`` -> ``SimState``, ``run(duration, controller)`` -> ``Recording``. Units SI.
"""

from .._lazy import lazy_exports
from . import gl as _gl  # noqa: F401  (picks MUJOCO_GL before mujoco is imported)

# Loaded on first use (PEP 562): reading a recording or a run file (``sheris report``, ``sheris
# view RUN``) needs neither MuJoCo nor the plant's scipy fits, which cost seconds to import.
_EXPORTS = {"Recording": "recording", "SimState": "recording", "SimOptions": "options",
            "Simulation": "simulation", "to_mjcf": "mjcf"}

__all__ = sorted(_EXPORTS)

__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
