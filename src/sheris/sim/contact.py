"""The tissue models: pure functions of the tool's and the eye's geometry and velocities.

Units: m, m/s, N. Every vector is in the base frame B, given as any 3-sequence; results are
tuples of floats. They run in the simulation's step loop, in plain float arithmetic (numpy
calls on 3-vectors cost ~1 µs each, more than the whole computation).

- Sclera: the tissue at the instrument trocar holds the shaft like a spring-damper on the
  offset from the trocar point to the shaft line (the RCM error vector ``e``):
  ``F = -k e - c v_lat``, with ``v_lat`` the shaft's velocity relative to the trocar,
  perpendicular to the shaft. F acts on the shaft at the point of the shaft line nearest the
  trocar (and ``-F`` on the eye).
- Retina: a one-sided spring (and optional damper) on the tip's penetration beyond the retina
  sphere, along its outward normal ``n``: ``F = -max(0, k d + c d_dot) n`` on the tip.

The sclera holds the rigid shaft: it acts while the trocar's foot on the shaft axis lies on the
shaft, between the tool frame S0 and the snake base S (:func:`shaft_at_trocar`; during the
first millimetres of an insertion the snake alone crosses the trocar and is not held). The
retina acts while the tool is in the eye: S0 before the trocar, the tip beyond it
(:func:`tool_inserted`).
"""

from __future__ import annotations

import math

Vec = tuple[float, float, float]


def shaft_at_trocar(shaft_origin, shaft_axis, trocar, shaft_length: float) -> bool:
    """Whether the trocar's foot on the shaft axis lies on the rigid shaft (S0 to S)."""
    ux, uy, uz = shaft_axis
    s = (ux * (trocar[0] - shaft_origin[0]) + uy * (trocar[1] - shaft_origin[1])
         + uz * (trocar[2] - shaft_origin[2]))
    return 0.0 <= s <= shaft_length


def tool_inserted(shaft_origin, shaft_axis, tip, trocar) -> bool:
    """Whether the tool passes through the trocar: S0 before it and the tip beyond it, along
    the shaft axis ``shaft_axis`` (unit)."""
    ox, oy, oz = shaft_origin
    ux, uy, uz = shaft_axis
    tx, ty, tz = trocar
    px, py, pz = tip
    return (ux * (tx - ox) + uy * (ty - oy) + uz * (tz - oz) >= 0.0
            and ux * (px - tx) + uy * (py - ty) + uz * (pz - tz) > 0.0)


def point_velocity(cvel, reference_point, point) -> Vec:
    """Velocity (m/s) of a rigid body's material point ``point``, the body moving with
    ``cvel`` = (angular velocity (rad/s), linear velocity (m/s) at ``reference_point``), as
    MuJoCo's ``cvel`` gives them: ``v + w x (point - reference_point)``."""
    wx, wy, wz, vx, vy, vz = cvel
    rx, ry, rz = (point[0] - reference_point[0], point[1] - reference_point[1],
                  point[2] - reference_point[2])
    return vx + wy * rz - wz * ry, vy + wz * rx - wx * rz, vz + wx * ry - wy * rx


def sclera_force(trocar, trocar_velocity, shaft_origin, shaft_axis, shaft_cvel,
                 reference_point, stiffness: float, damping: float) -> tuple[Vec, Vec, Vec]:
    """``(force, point, e)``: the sclera's force on the shaft (N), the point of the shaft line
    nearest the trocar where it acts (m), and the RCM error vector e = point - trocar (m).

    The shaft moves as a rigid body with ``shaft_cvel`` (see :func:`point_velocity`) about
    ``reference_point``. ``trocar_velocity`` is the tissue's velocity at the trocar (zero for
    a fixed eye)."""
    tx, ty, tz = trocar
    ox, oy, oz = shaft_origin
    ux, uy, uz = shaft_axis
    s = ux * (tx - ox) + uy * (ty - oy) + uz * (tz - oz)
    px, py, pz = ox + s * ux, oy + s * uy, oz + s * uz
    ex, ey, ez = px - tx, py - ty, pz - tz
    # Velocity of the shaft's material point at the contact, relative to the tissue.
    ax, ay, az = point_velocity(shaft_cvel, reference_point, (px, py, pz))
    cx, cy, cz = trocar_velocity
    ax, ay, az = ax - cx, ay - cy, az - cz
    along = ux * ax + uy * ay + uz * az
    lx, ly, lz = ax - along * ux, ay - along * uy, az - along * uz
    force = (-stiffness * ex - damping * lx, -stiffness * ey - damping * ly,
             -stiffness * ez - damping * lz)
    return force, (px, py, pz), (ex, ey, ez)


def retina_force(tip, tip_velocity, eye_centre, radius: float, stiffness: float,
                 damping: float) -> tuple[Vec, float]:
    """``(force, depth)``: the retina's force on the tip (N) and the penetration depth beyond
    the sphere (m, >= 0). One-sided along the outward normal: it pushes, never pulls."""
    rx, ry, rz = tip[0] - eye_centre[0], tip[1] - eye_centre[1], tip[2] - eye_centre[2]
    dist = math.sqrt(rx * rx + ry * ry + rz * rz)
    depth = dist - radius
    if depth <= 0.0:
        return (0.0, 0.0, 0.0), 0.0
    nx, ny, nz = rx / dist, ry / dist, rz / dist
    rate = nx * tip_velocity[0] + ny * tip_velocity[1] + nz * tip_velocity[2]
    magnitude = max(0.0, stiffness * depth + damping * rate)
    return (-magnitude * nx, -magnitude * ny, -magnitude * nz), depth
