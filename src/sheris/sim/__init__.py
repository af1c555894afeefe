"""Simulation of SHER + I²RIS in the eye on MuJoCo: velocity-controlled joints, sclera and retina
contact models, FBG sensors, headless video, recordings.

``Simulation(robot, SimOptions(...))``; ``reset(q0)``, ``command_velocity(qd)``, ``step(n)``,
``state()`` -> ``SimState``, ``run(duration, controller)`` -> ``Recording``. Units SI.
"""

from . import gl as _gl  # noqa: F401  (picks MUJOCO_GL before mujoco is imported)
from .mjcf import to_mjcf
from .options import SimOptions
from .recording import Recording, SimState
from .simulation import Simulation

__all__ = ["Recording", "SimOptions", "SimState", "Simulation", "to_mjcf"]
