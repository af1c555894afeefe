"""Triangle meshes of simple shapes, shared by the MuJoCo scene and the live view."""

from __future__ import annotations

import math

import numpy as np


def sphere_cap(radius: float, polar_from: float, rings: int = 24, sectors: int = 64,
               inward: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """A spherical cap about -z (polar angle ``polar_from``..pi from +z, radius in m or any
    length unit) as vertices (N, 3) and triangles (M, 3) of vertex indices: ``rings`` rings of
    ``sectors`` vertices and the pole at -z. The triangles face outward, or ``inward`` (the
    retina seen from inside the eye)."""
    verts = [(0.0, 0.0, -radius)]
    for i in range(rings):
        polar = polar_from + (math.pi - polar_from) * i / rings
        for j in range(sectors):
            az = 2.0 * math.pi * j / sectors
            verts.append((radius * math.sin(polar) * math.cos(az),
                          radius * math.sin(polar) * math.sin(az), radius * math.cos(polar)))
    faces = []
    for i in range(rings - 1):
        for j in range(sectors):
            a = 1 + i * sectors + j
            b = 1 + i * sectors + (j + 1) % sectors
            c, d = a + sectors, b + sectors
            faces += [(a, b, c), (b, d, c)] if inward else [(a, c, b), (b, c, d)]
    last = 1 + (rings - 1) * sectors
    for j in range(sectors):
        ring = (last + j, last + (j + 1) % sectors)
        faces.append((ring[0], ring[1], 0) if inward else (ring[0], 0, ring[1]))
    return np.array(verts), np.array(faces)
