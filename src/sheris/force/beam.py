"""The instrument's shaft as an Euler–Bernoulli beam: one physics for the FBG strains and the
shaft's bending.

The shaft is clamped at the tool holder (S0) and runs ``length`` m to the snake base S; the
snake beyond S is rigid here (its own yield to the tip load is the plant's snake stiffness,
:mod:`sheris.sim.plant_snake`). Two loads bend it: the tip force at the tool tip and the sclera
force at the contact point on the shaft. The bending moment of a section is
:func:`section_moment`, ``M = sum_i (p_i - p_section) x F_i`` over the loads distal to it: the
FBG sensor model (:mod:`sheris.force.sensor`) reads its gratings' shifts off this moment
(strain ``M r / EI`` at a fibre ``r`` off the neutral axis, the calibration matrices folding in
``r / EI`` and the gratings' strain sensitivity), and :meth:`ShaftBeam.deflection` integrates the
same moment's curvature ``kappa = (M x z) / EI`` (z the shaft axis toward the tip) twice from the
clamp: ``u(x) = int_0^x (x - s) kappa(s) ds``, ``u'(x) = int_0^x kappa(s) ds``. The moment is
affine in ``s`` between load points, so Simpson's rule on each piece is exact.

Small deflections (linear theory): the loads stay where the rigid geometry puts them. Units SI:
m, N, N m, Pa; vectors in the base frame.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .ops import cross3


def section_moment(section, tip, f_tip, contact, f_sclera, loaded):
    """The bending moment (3 numbers, N m, in the frame of the points) at the shaft point
    ``section`` of the tip force ``f_tip`` (N) at ``tip`` and, where ``loaded`` (the section is
    proximal of the contact: a bool, or a bool array over samples), the sclera force
    ``f_sclera`` at ``contact``. Numbers of :mod:`sheris.force.ops` (floats or arrays)."""
    m = cross3((tip[0] - section[0], tip[1] - section[1], tip[2] - section[2]), f_tip)
    ms = cross3((contact[0] - section[0], contact[1] - section[1], contact[2] - section[2]),
                f_sclera)
    if loaded is True or loaded is False:  # one configuration: a bool
        return (m[0] + ms[0], m[1] + ms[1], m[2] + ms[2]) if loaded else \
            (m[0] + 0.0, m[1] + 0.0, m[2] + 0.0)
    return (m[0] + np.where(loaded, ms[0], 0.0), m[1] + np.where(loaded, ms[1], 0.0),
            m[2] + np.where(loaded, ms[2], 0.0))


@dataclass(frozen=True)
class ShaftBeam:
    """A straight tube (``inner_diameter`` 0: a rod) of ``youngs_modulus`` (Pa) clamped at S0,
    ``length`` (m) to the snake base S."""

    length: float
    outer_diameter: float
    inner_diameter: float
    youngs_modulus: float

    def __post_init__(self):
        for name in ("length", "outer_diameter", "youngs_modulus"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0.0):
                raise ValueError(f"ShaftBeam.{name}: expected a finite number > 0 (got {v!r})")
        d = self.inner_diameter
        if not (isinstance(d, (int, float)) and math.isfinite(d) and 0.0 <= d < self.outer_diameter):
            raise ValueError(f"ShaftBeam.inner_diameter: expected 0 <= d < outer_diameter "
                             f"({self.outer_diameter!r}) (got {d!r})")

    @property
    def second_moment(self) -> float:
        """Area moment of inertia of the section (m^4): pi (D^4 - d^4) / 64."""
        return math.pi * (self.outer_diameter ** 4 - self.inner_diameter ** 4) / 64.0

    @property
    def flexural_rigidity(self) -> float:
        """E I (N m^2)."""
        return self.youngs_modulus * self.second_moment

    def fibre_strain(self, moment, axis, fibre) -> float:
        """Axial strain of a fibre at ``fibre`` (3,) (m, from the neutral axis, across the
        shaft) in a section bent by ``moment`` (3,) (N m) about the shaft ``axis`` (3,, unit):
        ``-(kappa . fibre)``: a fibre on the inside of the bend (toward the centre of
        curvature) shortens, one on the outside stretches."""
        kappa = np.cross(moment, axis) / self.flexural_rigidity
        return -float(np.dot(kappa, fibre))

    def deflection(self, x: float, origin, axis, tip, f_tip, contact_x: float, f_sclera):
        """``(u, slope)``: the lateral displacement (3,) (m) and the axis's tilt (3,) (rad,
        small) of the shaft at ``x`` m from the clamp ``origin`` (3,) along the unit ``axis``
        (3,), under the tip force ``f_tip`` (3,) (N) at ``tip`` (3,) and the sclera force
        ``f_sclera`` (3,) at ``contact_x`` m from the clamp (outside [0, length]: not on the
        shaft, no load)."""
        o, z = np.asarray(origin, dtype=float), np.asarray(axis, dtype=float)
        tip, f_tip = np.asarray(tip, dtype=float), np.asarray(f_tip, dtype=float)
        f_s = np.asarray(f_sclera, dtype=float)
        contact = o + contact_x * z
        EI = self.flexural_rigidity

        def kappa(s: float) -> np.ndarray:  # continuous at a point load (the shear jumps)
            m = section_moment(o + s * z, tip, f_tip, contact, f_s, s < contact_x)
            return np.cross(np.array(m, dtype=float), z) / EI

        u, slope = np.zeros(3), np.zeros(3)
        knots = [0.0] + ([contact_x] if 0.0 < contact_x < x else []) + [x]
        for a, b in zip(knots[:-1], knots[1:]):
            ka, kb = kappa(a), kappa(b)
            mid = 0.5 * (a + b)
            km = kappa(mid)
            h = b - a
            slope += h / 6.0 * (ka + 4.0 * km + kb)
            u += h / 6.0 * ((x - a) * ka + 4.0 * (x - mid) * km + (x - b) * kb)
        return u, slope

    def tip_displacement(self, origin, axis, tip, f_tip, contact_x: float, f_sclera):
        """``(dp, rotation)``: how far the tool tip moves (3,) (m) and the small rotation
        (3,) (rad, axis * angle) the bent shaft gives the snake at S: the deflection at S plus
        the snake turned with the shaft's end, ``rotation x (tip - S)``."""
        z = np.asarray(axis, dtype=float)
        u, slope = self.deflection(self.length, origin, axis, tip, f_tip, contact_x, f_sclera)
        rotation = np.cross(z, slope)
        s = np.asarray(origin, dtype=float) + self.length * z
        return u + np.cross(rotation, np.asarray(tip, dtype=float) - s), rotation
