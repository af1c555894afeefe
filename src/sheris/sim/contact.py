"""The tissue models: pure functions of the tool's and the eye's geometry and velocities.

Units: m, m/s, N. Every vector is in the base frame B, given as any 3-sequence; results are
tuples of floats, in plain float arithmetic. They are the reference: the simulation's step runs
the same arithmetic in the C++ core (``_core.SimStepper``, cpp/src/sim_contact.cpp), tested
against these functions and the Python step built on them (tests/sim/python_stepper.py).

- Sclera: the tissue at the instrument trocar holds the shaft like a spring-damper on the
  offset from the trocar point to the shaft line (the RCM error vector ``e``):
  ``F = -k e - c v_lat``, with ``v_lat`` the shaft's velocity relative to the trocar,
  perpendicular to the shaft. F acts on the shaft at the point of the shaft line nearest the
  trocar (and ``-F`` on the eye).
- Retina: a one-sided spring (and optional damper) on the tip's penetration beyond the retina
  sphere, along its outward normal ``n``: ``F = -max(0, k d + c d_dot) n`` on the tip.

Where the contacts exist (the geometry decides, never the shaft axis alone):

- The sclera holds the shaft only while the shaft passes through the trocar's port
  (:func:`shaft_in_port`): the trocar's foot on the shaft axis lies on the rigid shaft, between
  the tool frame S0 and the snake base S, and the shaft line passes within the port radius of
  the trocar point. During the first millimetres of an insertion the snake alone crosses the
  trocar and is not held; a shaft beside the trocar or far from the eye is not held.
- The tool is in the eye (:func:`tool_in_eye`) while it enters the eye sphere through the port:
  the shaft is in the port, or the tool's centre line (S0, S, the snake's joints, the tip), walked
  from S0, first enters the sphere within the port radius of the trocar (:func:`sphere_entry`).
- The retina pushes the tip back in when the tool is in the eye and the tip beyond the sphere.
- The outer wall: a tip that enters the eye anywhere else (poking the sclera from outside,
  away from the port) is pushed back out by the same one-sided spring on its depth inside the
  sphere (:func:`outer_wall_force`). A tool wholly outside the sphere gets no force at all.
"""

from __future__ import annotations

import math

Vec = tuple[float, float, float]


def shaft_in_port(shaft_origin, shaft_axis, trocar, shaft_length: float,
                  port_radius: float) -> bool:
    """Whether the rigid shaft passes through the trocar's port: the trocar's foot on the shaft
    axis ``shaft_axis`` (unit) lies on the shaft (S0 to S, ``shaft_length`` m from
    ``shaft_origin``) and the shaft line passes within ``port_radius`` (m) of ``trocar``."""
    ox, oy, oz = shaft_origin
    ux, uy, uz = shaft_axis
    dx, dy, dz = trocar[0] - ox, trocar[1] - oy, trocar[2] - oz
    s = ux * dx + uy * dy + uz * dz
    if not 0.0 <= s <= shaft_length:
        return False
    ex, ey, ez = dx - s * ux, dy - s * uy, dz - s * uz
    return ex * ex + ey * ey + ez * ez <= port_radius * port_radius


def sphere_entry(points, centre, radius: float):
    """The first point (m) where the polyline ``points`` (walked from the first) enters the
    sphere of ``centre`` and ``radius`` from outside, or None: when it never does, or when it
    starts inside (a tool base inside the eye enters nowhere)."""
    cx, cy, cz = centre
    r2 = radius * radius
    ax, ay, az = points[0]
    fx, fy, fz = ax - cx, ay - cy, az - cz
    if fx * fx + fy * fy + fz * fz <= r2:
        return None
    for b in points[1:]:
        bx, by, bz = b
        dx, dy, dz = bx - ax, by - ay, bz - az
        dd = dx * dx + dy * dy + dz * dz
        fd = fx * dx + fy * dy + fz * dz
        disc = fd * fd - dd * (fx * fx + fy * fy + fz * fz - r2)
        if dd > 0.0 and disc >= 0.0 and fd < 0.0:
            t = (-fd - math.sqrt(disc)) / dd  # the nearer root: where the segment enters
            if t <= 1.0:
                return ax + t * dx, ay + t * dy, az + t * dz
        ax, ay, az = bx, by, bz
        fx, fy, fz = ax - cx, ay - cy, az - cz
    return None


def tool_in_eye(points, centre, radius: float, trocar, port_radius: float) -> bool:
    """Whether the tool's centre line ``points`` (S0 first, the tip last) first enters the eye
    sphere within ``port_radius`` (m) of ``trocar``: through the port."""
    p = sphere_entry(points, centre, radius)
    if p is None:
        return False
    dx, dy, dz = p[0] - trocar[0], p[1] - trocar[1], p[2] - trocar[2]
    return dx * dx + dy * dy + dz * dz <= port_radius * port_radius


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


def outer_wall_force(tip, tip_velocity, eye_centre, radius: float, stiffness: float,
                     damping: float) -> tuple[Vec, float]:
    """``(force, depth)``: the eye wall's force on a tip that entered the sphere from outside
    away from the port (N), and the tip's depth inside the sphere (m, >= 0). One-sided along
    the outward normal ``n``: ``F = max(0, k d + c d_dot) n``, it pushes out, never pulls."""
    rx, ry, rz = tip[0] - eye_centre[0], tip[1] - eye_centre[1], tip[2] - eye_centre[2]
    dist = math.sqrt(rx * rx + ry * ry + rz * rz)
    depth = radius - dist
    if depth <= 0.0 or dist == 0.0:
        return (0.0, 0.0, 0.0), max(depth, 0.0)
    nx, ny, nz = rx / dist, ry / dist, rz / dist
    rate = -(nx * tip_velocity[0] + ny * tip_velocity[1] + nz * tip_velocity[2])
    magnitude = max(0.0, stiffness * depth + damping * rate)
    return (magnitude * nx, magnitude * ny, magnitude * nz), depth
