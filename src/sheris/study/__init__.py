"""Monte Carlo robustness studies: many simulated runs under drawn perturbations of the robot,
the plant, the simulation and the controller, in parallel here or on Ray, with their
aggregates and report (``sheris study``; docs/studies.md).

The study file (:mod:`.spec`) says what runs (:mod:`.modes`) and what varies
(:mod:`.distributions`, :mod:`.paths`); each run is an independent task (:mod:`.task`) seeded
from the study's seed and its sample index (:mod:`.sample`), run by an engine
(:mod:`.engines`), stored as it finishes (:mod:`.store`), summarised (:mod:`.aggregate`) and
reported (:mod:`.report`).
"""

from .spec import FORMAT, Study, load, loads

__all__ = ["FORMAT", "Study", "load", "loads"]
