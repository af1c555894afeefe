"""The eye placed in the robot's base frame: sphere, trocars, lens and light pipe.

Frame E has the orientation of the base frame B and its origin at the eye centre, so a point
moves between them by a translation: ``p_in_base = centre_in_base + p_in_eye``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..geometry.arrays import floats
from ..geometry.arrays import frozen_array as _frozen
from .params import EyeParams


@dataclass(frozen=True)
class EyeGeometry:
    """Eye geometry in the base frame B (m). Arrays are read-only.

    Attributes:
        centre_in_base: eye centre (origin of E).
        radius: sphere radius; the retina lies on it.
        retina_margin: the tip stays at least this far inside the sphere.
        limbus_radius: radius of the limbus, the circle about +z of E on the sphere where the
            cornea ends.
        instrument_trocar_in_base: the remote centre of motion (RCM).
        light_pipe_trocar_in_base: the 10 o'clock sclerotomy.
        lens_centre_in_base, lens_semi_axes: the lens keep-out ellipsoid (axes along B's).
        light_pipe_tip_in_base: the inserted end of the light pipe.
        light_pipe_direction: unit vector from its trocar toward the posterior pole.
        light_pipe_radius: the rod's radius.
    """

    centre_in_base: np.ndarray
    radius: float
    retina_margin: float
    limbus_radius: float
    instrument_trocar_in_base: np.ndarray
    light_pipe_trocar_in_base: np.ndarray
    lens_centre_in_base: np.ndarray
    lens_semi_axes: np.ndarray
    light_pipe_tip_in_base: np.ndarray
    light_pipe_direction: np.ndarray
    light_pipe_radius: float

    @classmethod
    def from_params(cls, eye: EyeParams) -> EyeGeometry:
        n_instrument = np.array(eye.instrument_trocar.unit())
        n_pipe = np.array(eye.light_pipe_trocar.unit())
        centre = np.array(eye.instrument_trocar_in_base) - eye.radius * n_instrument
        pipe_trocar = centre + eye.radius * n_pipe
        posterior_pole = centre - np.array([0.0, 0.0, eye.radius])
        direction = posterior_pole - pipe_trocar
        direction /= np.linalg.norm(direction)
        return cls(
            centre_in_base=_frozen(centre),
            radius=eye.radius,
            retina_margin=eye.retina_margin,
            limbus_radius=eye.limbus_radius,
            instrument_trocar_in_base=_frozen(eye.instrument_trocar_in_base),
            light_pipe_trocar_in_base=_frozen(pipe_trocar),
            lens_centre_in_base=_frozen(centre + np.array(eye.lens_centre)),
            lens_semi_axes=_frozen(eye.lens_semi_axes),
            light_pipe_tip_in_base=_frozen(pipe_trocar + eye.light_pipe_insertion * direction),
            light_pipe_direction=_frozen(direction),
            light_pipe_radius=eye.light_pipe_radius,
        )

    @property
    def instrument_trocar_in_eye(self) -> np.ndarray:
        """The instrument trocar (RCM) in the eye frame E (m)."""
        return self.instrument_trocar_in_base - self.centre_in_base

    def to_eye(self, p_in_base) -> np.ndarray:
        """Points (..., 3) from the base frame to the eye frame (m). ``ValueError`` names
        ``p_in_base`` unless it is finite numbers of shape (..., 3)."""
        return _points("p_in_base", p_in_base) - self.centre_in_base

    def to_base(self, p_in_eye) -> np.ndarray:
        """Points (..., 3) from the eye frame to the base frame (m). ``ValueError`` names
        ``p_in_eye`` unless it is finite numbers of shape (..., 3)."""
        return _points("p_in_eye", p_in_eye) + self.centre_in_base

    def depth_inside(self, p_in_base) -> np.ndarray:
        """How far points (..., 3) lie inside the sphere (m); negative outside."""
        return self.radius - np.linalg.norm(self.to_eye(p_in_base), axis=-1)

    def lens_level(self, p_in_base) -> np.ndarray:
        """Ellipsoid level of points (..., 3): < 1 inside the lens, 1 on it, > 1 outside."""
        d = (np.asarray(p_in_base, dtype=float) - self.lens_centre_in_base) / self.lens_semi_axes
        return np.sum(d * d, axis=-1)


def _points(name: str, value) -> np.ndarray:
    """Finite float points of shape (..., 3); ValueError naming ``name`` and the value."""
    a = floats(value)
    if a is None or a.ndim == 0 or a.shape[-1] != 3:
        raise ValueError(f"{name}: expected points of shape (..., 3) (got {value!r})")
    if not np.isfinite(a).all():
        raise ValueError(f"{name}: must be finite (got {value!r})")
    return a
