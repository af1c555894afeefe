"""The standard trajectories, the seed's "several optimized trajectories", built for a robot.

All in the eye frame E (origin at the eye centre, +z toward the cornea; the posterior pole at
``(0, 0, -radius)``). Standoffs are depths inside the retina sphere, above its margin.

- ``circle``: a circle about the posterior pole, 1 mm off the retina, of radius 2 mm along the
  retina (an arc of the sphere; the tip's own circle, 1 mm inside, has a radius of
  ``(R - 1 mm) sin(2 mm / R)``, 1.82 mm in a 12 mm eye), the tip pointing at the retina.
- ``spiral``: an Archimedean spiral scan, 2.5 turns out to 2 mm along the retina about a point
  1 mm from the pole, 1 mm off the retina, the tip along the normal.
- ``point_to_point``: four retinal targets 3 mm around the pole, 0.6 mm off the retina, visited
  in straight lines from rest to rest, the direction turning from one normal to the next.
- ``anterior_three_directions``: one anterior target (10 deg in front of the equator, 1.5 mm
  off the retina), approached three times over 1.5 mm along directions 25 deg apart,
  retracting in between: a straight tool reaches a point along one direction only (the line
  through the trocar); the snake's bend gives the other two.
- ``cannulation``: a retinal vessel point approached along a direction at 30 deg to the retinal
  surface, to 0.4 mm off the retina (just above the 0.3 mm margin), held, then withdrawn.

Each path is timed with Ruckig (:mod:`.timing`), then checked along its length with the
inverse kinematics (``Robot.solve_ik_batch``): every sample must be reachable within the joint
limits and clear of the keep-outs, and the joints' speeds must stay within ``speed_budget`` of
their limits (the time law is slowed down until they do), leaving the rest to the controller's
feedback.
"""

from __future__ import annotations

import math

import numpy as np

from ..control.config import ControllerConfig
from ..control.constraints import ConstraintModel
from scipy.spatial.transform import Rotation

from .paths import Path, curve, line, unit
from .timing import TimingLimits, time_parameterise
from .names import STANDARD
from .trajectory import Trajectory

#: Fraction of each joint's speed limit the reference may use.
SPEED_BUDGET = 0.5
#: Period (s) of the inverse-kinematics check along a trajectory.
CHECK_PERIOD = 0.02


def on_sphere(radius: float, polar: float, azimuth: float) -> np.ndarray:
    """The point at ``radius`` (m), polar angle from +z and azimuth from +x (rad), in E."""
    s = math.sin(polar)
    return radius * np.array([s * math.cos(azimuth), s * math.sin(azimuth), math.cos(polar)])


def _frame_about(n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors spanning the plane perpendicular to the unit vector n."""
    a = np.array([1.0, 0.0, 0.0]) if abs(n[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    e1 = unit(np.cross(n, a))
    return e1, np.cross(n, e1)


def _circle_path(eye) -> tuple[Path, str]:
    R, standoff, radius = eye.radius, 1.0e-3, 2.0e-3
    alpha = radius / R

    def normal(sigma):
        th = 2.0 * np.pi * sigma
        return np.stack((np.sin(alpha) * np.cos(th), np.sin(alpha) * np.sin(th),
                         -np.cos(alpha) * np.ones_like(th)), axis=1)

    seg = curve(lambda s: (R - standoff) * normal(s), normal, "circle")
    # 2 mm is the radius along the retina (an arc); the tip, 1 mm inside it, circles tighter
    return Path((seg,)), (f"circle about the posterior pole, 1 mm off the retina: radius 2 mm "
                          f"along the retina, {(R - standoff) * math.sin(alpha) * 1e3:.2f} mm "
                          f"for the tip")


def _spiral_path(eye) -> tuple[Path, str]:
    R, standoff, turns, r_max = eye.radius, 1.0e-3, 2.5, 2.0e-3
    centre = unit(on_sphere(1.0, math.pi - 1.0e-3 / R, math.pi))
    e1, e2 = _frame_about(centre)

    def normal(sigma):
        rho = r_max * np.sqrt(np.maximum(sigma, 0.0))  # about even spacing of the arc length
        th = 2.0 * np.pi * turns * np.sqrt(np.maximum(sigma, 0.0))
        ang = rho / R
        return unit(np.cos(ang)[:, None] * centre + np.sin(ang)[:, None]
                    * (np.cos(th)[:, None] * e1 + np.sin(th)[:, None] * e2))

    seg = curve(lambda s: (R - standoff) * normal(s), normal, "spiral")
    return Path((seg,)), (f"spiral scan, 1 mm off the retina, 2.5 turns out to 2 mm along the "
                          f"retina ({(R - standoff) * math.sin(r_max / R) * 1e3:.2f} mm for "
                          f"the tip)")


def _point_to_point_path(eye) -> tuple[Path, str]:
    R, standoff = eye.radius, 0.6e-3
    polar = math.pi - 3.0e-3 / R
    normals = [unit(on_sphere(1.0, polar, az)) for az in np.radians([200.0, 290.0, 20.0, 110.0])]
    points = [(R - standoff) * n for n in normals]
    segs = tuple(line(points[i], points[i + 1], normals[i], normals[i + 1], f"target {i + 1}->{i + 2}")
                 for i in range(len(points) - 1))
    return Path(segs), "four retinal targets 3 mm around the pole, 0.6 mm off the retina"


def _anterior_path(eye) -> tuple[Path, str]:
    R, depth, back, angle = eye.radius, 1.5e-3, 1.5e-3, math.radians(25.0)
    n = unit(on_sphere(1.0, math.radians(80.0), math.radians(90.0)))
    target = (R - depth) * n
    # A straight tool reaches the target along one direction only: the line from the trocar.
    straight = unit(target - eye.instrument_trocar_in_eye)
    # The snake's bend turns it by -25, 0 and +25 deg, about the axis across it and the normal.
    axis = unit(np.cross(straight, n))
    dirs = [Rotation.from_rotvec(axis * a).apply(straight) for a in (-angle, 0.0, angle)]
    segs = []
    for k, d in enumerate(dirs):
        start = target - back * d
        if segs:
            segs.append(line(segs[-1].positions[-1], start, dirs[k - 1], d,
                             f"reorient {k}->{k + 1}"))
        segs.append(line(start, target, d, d, f"approach {k + 1}"))
        segs.append(line(target, start, d, d, f"retract {k + 1}"))
    return Path(tuple(segs)), ("an anterior target (10 deg before the equator, 1.5 mm off the "
                               "retina) approached along three directions 25 deg apart")


def _cannulation_path(eye) -> tuple[Path, str]:
    R = eye.radius
    n = unit(on_sphere(1.0, math.pi - 2.0e-3 / R, math.radians(30.0)))
    target = R * n
    trocar = eye.instrument_trocar_in_eye
    # tangent toward which the tool naturally leans: the shaft direction's part along the surface
    u = unit(target - trocar)
    t = unit(u - (u @ n) * n)
    d = unit(math.cos(math.radians(30.0)) * t + math.sin(math.radians(30.0)) * n)
    end = target - (0.4e-3 / float(d @ n)) * d  # 0.4 mm deep along the normal
    start = end - 3.0e-3 * d
    segs = (line(start, end, d, d, "approach at 30 deg"),
            line(end, end + 1e-9 * d, d, d, "hold at the vessel"),
            line(end + 1e-9 * d, start, d, d, "withdraw"))
    return Path(segs), "vessel approach at 30 deg to the retinal surface, to 0.4 mm off it"


def standard_path(name: str, robot) -> tuple[Path, str]:
    """The named standard path and its description."""
    eye = robot.eye
    builders = {"circle": lambda: _circle_path(eye), "spiral": lambda: _spiral_path(eye),
                "point_to_point": lambda: _point_to_point_path(eye),
                "anterior_three_directions": lambda: _anterior_path(eye),
                "cannulation": lambda: _cannulation_path(eye)}
    if name not in builders:
        raise ValueError(f"trajectory: unknown name, expected one of {list(STANDARD)} "
                         f"(got {name!r})")
    return builders[name]()


def _seed(robot, p_in_eye) -> np.ndarray:
    """Joints with the shaft aimed from the trocar at the point and the snake straight."""
    trocar = robot.eye.instrument_trocar_in_base
    v = robot.eye.to_base(p_in_eye) - trocar
    u = v / np.linalg.norm(v)
    tilt = math.asin(float(np.clip(u[1], -1.0, 1.0)))
    roll = math.atan2(-u[0], -u[2])
    dist = float(np.linalg.norm(v)) - robot.params.snake.length
    return robot.from_eye(np.array([dist, roll, tilt, 0.0, 0.0]))


def build(robot, name: str, limits: TimingLimits | None = None, dt: float = 1e-3,
          config: ControllerConfig | None = None) -> Trajectory:
    """The named standard trajectory for ``robot``, timed and checked (see the module doc).
    ``ValueError`` if some sample cannot be reached within the limits and keep-outs."""
    path, description = standard_path(name, robot)
    return build_path(robot, name, description, path, limits, dt, config)


def build_path(robot, name, description, path: Path, limits: TimingLimits | None = None,
               dt: float = 1e-3, config: ControllerConfig | None = None) -> Trajectory:
    """Time ``path`` and check it with the inverse kinematics (see the module doc), and that
    the controller under ``config`` can follow it (:meth:`Trajectory.check_followable`):
    ``ValueError`` naming the field and the value otherwise, before anything runs."""
    limits = TimingLimits() if limits is None else limits
    config = ControllerConfig() if config is None else config
    for _ in range(4):
        samples = time_parameterise(path, limits, dt)
        step = max(1, int(round(CHECK_PERIOD / dt)))
        idx = np.unique(np.append(np.arange(0, len(samples.t), step), len(samples.t) - 1))
        q_ref = _ik_along(robot, name, samples.position[idx], samples.direction[idx],
                          samples.t[idx])
        qd = np.gradient(q_ref, samples.t[idx], axis=0)
        ratio = float(np.max(np.abs(qd) / robot.velocity_limit))
        if ratio <= SPEED_BUDGET:
            break
        limits = limits.scaled(0.95 * SPEED_BUDGET / ratio)
    else:
        raise ValueError(f"{name}: joint speeds stay above {SPEED_BUDGET:.0%} of their limits")
    check_clearances(robot, config, name, q_ref, samples.t[idx])
    labels = tuple(s.label for s in path.segments)
    trajectory = Trajectory(name, description, samples, q_ref[0].copy(), q_ref, samples.t[idx],
                            labels, dt)
    trajectory.check_followable(robot, config, qd)  # the tip's speeds against the controller's
    return trajectory


def _ik_along(robot, name, positions, directions, times) -> np.ndarray:
    first = robot.solve_ik(positions[0], directions[0], seed=_seed(robot, positions[0]))
    if not first.converged:
        raise ValueError(f"{name}: the start is not reachable ({first.status})")
    q = np.empty((len(positions), 7))
    q[0] = first.q
    # march along the path, each solve seeded by the previous solution (continuity)
    for i in range(1, len(positions)):
        r = robot.solve_ik(positions[i], directions[i], seed=q[i - 1])
        if not r.converged:
            raise ValueError(f"{name}: not reachable at t = {times[i]:.3f} s ({r.status})")
        q[i] = r.q
    return q


def check_clearances(robot, config, name, q_ref, times) -> None:
    """``ValueError`` naming ``name`` and the first time (s) at which the joints ``q_ref``
    (M, 7) leave the joint limits or come closer to the retina, the lens or the light pipe than
    ``config`` (a ``ControllerConfig``) allows."""
    model = ConstraintModel(robot, config)
    for qi, ti in zip(q_ref, times):
        e, _ = robot.rcm_error_vector(qi)
        c = model.clearances(robot.link_frames(qi), e)
        problems = []
        if c.retina < robot.eye.retina_margin:
            problems.append(f"retina depth {c.retina:.3g} m")
        if c.lens < config.lens_clearance:
            problems.append(f"lens clearance {c.lens:.3g} m")
        if c.light_pipe < config.light_pipe_clearance:
            problems.append(f"light pipe clearance {c.light_pipe:.3g} m")
        if not robot.within_limits(qi):
            problems.append("joint limits")
        if problems:
            raise ValueError(f"{name}: at t = {ti:.3f} s the reference breaks: "
                             + ", ".join(problems))


def standard_set(robot, names=None, limits: TimingLimits | None = None,
                 dt: float = 1e-3) -> list[Trajectory]:
    """The standard trajectories (all, or those named), built for ``robot``."""
    names = STANDARD if names is None else tuple(names)
    return [build(robot, n, limits, dt) for n in names]


__all__ = ["STANDARD", "build", "build_path", "standard_set", "standard_path", "on_sphere"]
