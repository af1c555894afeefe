"""Margins, tolerances and resolutions of the planner: frozen, validated, SI units.

``ValidityOptions`` says when a configuration is valid; ``PlanningOptions`` how finely motions are
checked and how roadmaps are built. A bad value raises ``ParameterError`` (a ``ValueError``)
naming the field, the same way a bad parameter file does.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, fields
from typing import Any

from ..model.fields import ParameterError, check_number


def _number(obj, name: str, *, positive: bool = False, nonnegative: bool = False,
            optional: bool = False) -> None:
    value = getattr(obj, name)
    if optional and value is None:
        return
    check_number(f"{type(obj).__name__}.{name}", value, positive=positive, nonnegative=nonnegative)


@dataclass(frozen=True)
class ValidityOptions:
    """When a configuration is valid. Lengths in m, angles in rad.

    Attributes:
        joint_tolerance: how far (m or rad) a joint may pass its limit (rounding only).
        rcm_tolerance: largest distance from the instrument trocar to the shaft line (m).
        retina_margin: the tip stays this far inside the eye sphere (m); ``None`` takes the
            robot file's ``eye.retina_margin``.
        lens_margin: clearance between the instrument's surface (shaft and snake capsules) and
            the lens keep-out ellipsoid (m).
        light_pipe_margin: clearance between the instrument's surface and the light pipe's (m).
        sight_margin: clearance between the light pipe's line of sight to the tip and the
            instrument's surface (m).
        sight_exclusion: length of the line of sight next to the tip that is not checked (m):
            the instrument necessarily surrounds its own tip there.
        refine_band: lens clearances with a cheap lower bound more than this above the required
            value are reported as that bound; nearer ones are computed exactly (m).
    """

    joint_tolerance: float = 1e-9
    rcm_tolerance: float = 5e-5
    retina_margin: float | None = None
    lens_margin: float = 2e-4
    light_pipe_margin: float = 2e-4
    sight_margin: float = 1e-4
    sight_exclusion: float = 1.5e-3
    refine_band: float = 5e-4

    def __post_init__(self):
        for name in ("joint_tolerance", "lens_margin", "light_pipe_margin", "sight_margin",
                     "sight_exclusion", "refine_band"):
            _number(self, name, nonnegative=True)
        _number(self, "rcm_tolerance", positive=True)
        _number(self, "retina_margin", nonnegative=True, optional=True)


@dataclass(frozen=True)
class PlanningOptions:
    """How motions are checked and roadmaps built. Lengths in m, angles in rad.

    Attributes:
        max_step: largest displacement of any point of the instrument between two checked
            configurations of a motion (m), from the bound in ``docs/planning.md``.
        max_step_angle: largest change of any angle (roll, tilt, snake) per checked step (rad).
        dist_min, dist_max: range of the eye coordinate dist, the shaft's insertion past the
            trocar (m); ``dist_max=None`` takes the eye's diameter.
        length_scale: dist is divided by this inside OMPL so that its metric mixes metres and
            radians sensibly (m per unit; 1 rad of rod rotation moves the tip about this far).
        roadmap_nodes: milestones of a roadmap that ``plan`` builds when none is given.
        neighbours: nearest neighbours PRM tries to connect to each new milestone.
        query_neighbours: roadmap milestones a query tries to connect its start and goal to.
        simplify: whether solution paths are shortened with OMPL's path simplifier.
        validity: the ``ValidityOptions``.
    """

    max_step: float = 2e-4
    max_step_angle: float = 0.05
    dist_min: float = 0.0
    dist_max: float | None = None
    length_scale: float = 0.01
    roadmap_nodes: int = 1000
    neighbours: int = 10
    query_neighbours: int = 10
    simplify: bool = True
    validity: ValidityOptions = field(default_factory=ValidityOptions)

    def __post_init__(self):
        for name in ("max_step", "max_step_angle", "length_scale"):
            _number(self, name, positive=True)
        _number(self, "dist_min")
        _number(self, "dist_max", optional=True)
        if self.dist_max is not None and self.dist_max <= self.dist_min:
            raise ParameterError("PlanningOptions.dist_max", "must be > dist_min", self.dist_max)
        for name, least in (("roadmap_nodes", 2), ("neighbours", 1), ("query_neighbours", 1)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < least:
                raise ParameterError(f"PlanningOptions.{name}", f"expected an integer >= {least}",
                                     value)
        if not isinstance(self.simplify, bool):
            raise ParameterError("PlanningOptions.simplify", "expected true or false",
                                 self.simplify)
        if not isinstance(self.validity, ValidityOptions):
            raise ParameterError("PlanningOptions.validity", "expected ValidityOptions",
                                 self.validity)

    def to_dict(self) -> dict[str, Any]:
        """Plain data (for roadmap files and ``--json``)."""
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> PlanningOptions:
        """Inverse of :meth:`to_dict`; unknown keys are errors."""
        data = dict(data)
        known = {f.name for f in fields(cls)}
        for key in data:
            if key not in known:
                raise ParameterError(f"PlanningOptions.{key}", "unknown option", data[key])
        validity = data.pop("validity", {})
        vknown = {f.name for f in fields(ValidityOptions)}
        for key in validity:
            if key not in vknown:
                raise ParameterError(f"ValidityOptions.{key}", "unknown option", validity[key])
        return cls(validity=ValidityOptions(**validity), **data)
