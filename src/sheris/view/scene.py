"""Where the live view draws things: the eye and the tool in the eye frame E, in millimetres.

Everything here is read from the robot's model (:class:`~sheris.model.eye.EyeGeometry`, the
tool and snake parameters, the kinematics core's link frames), the same numbers the MJCF scene
(:mod:`sheris.sim.mjcf`) and the controller use; nothing is drawn from a number of its own but
the light cone's opening (:data:`LIGHT_CONE_HALF_ANGLE`, a display choice: the model has no
beam) and the force arrows' scale (:data:`FORCE_SCALE`). Pure functions, no viser: the view
(:mod:`sheris.view.server`) places its scene nodes from them and the tests check them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

MM = 1e3  # m -> mm
#: Half-angle of the drawn light cone (rad): a wide-angle endoilluminator's beam, for display.
LIGHT_CONE_HALF_ANGLE = math.radians(40.0)
#: Length of a force arrow per newton (mm/N): 1 mm per mN.
FORCE_SCALE = 1e3
#: Distance of the microscope camera from the eye centre, in eye radii (the MJCF's camera's).
MICROSCOPE_DISTANCE = 5.0
#: The light pipe drawn from this far outside its trocar (m), as the MJCF scene draws it.
LIGHT_PIPE_OUTSIDE = 0.015
#: Index of the tool frame S0 and the snake base S in ``Robot.link_frames`` (the shaft).
TOOL_FRAME, SNAKE_BASE_FRAME = 5, 6


def quaternion_z_to(direction) -> np.ndarray:
    """A unit quaternion (w, x, y, z) turning +z onto ``direction`` (3,) (the shortest turn)."""
    d = np.asarray(direction, dtype=float)
    d = d / np.linalg.norm(d)
    w = 1.0 + d[2]
    if w < 1e-12:  # opposite: half a turn about x
        return np.array([0.0, 1.0, 0.0, 0.0])
    q = np.array([w, -d[1], d[0], 0.0])  # (1 + z.d, z x d)
    return q / np.linalg.norm(q)


def quaternion_of(R) -> np.ndarray:
    """The unit quaternion (w, x, y, z) of a rotation matrix (3x3)."""
    from scipy.spatial.transform import Rotation

    return Rotation.from_matrix(np.asarray(R, dtype=float)).as_quat(scalar_first=True)


@dataclass(frozen=True)
class EyeScene:
    """The eye's fixed parts in the eye frame E (mm): read from ``robot.eye`` by
    :meth:`of`."""

    radius: float
    retina_margin: float
    retina_polar_from: float  # rad from +z: the retina starts just behind the trocars
    lens_centre: np.ndarray
    lens_semi_axes: np.ndarray
    instrument_trocar: np.ndarray  # the RCM
    light_pipe_trocar: np.ndarray
    light_pipe_start: np.ndarray  # outside the eye
    light_pipe_tip: np.ndarray
    light_pipe_direction: np.ndarray  # unit
    light_pipe_radius: float
    microscope_position: np.ndarray  # on +z, the optical axis

    @classmethod
    def of(cls, robot) -> EyeScene:
        eye = robot.eye
        to_mm = lambda p: np.asarray(eye.to_eye(p), dtype=float) * MM  # noqa: E731
        trocar = to_mm(eye.instrument_trocar_in_base)
        pipe_trocar = to_mm(eye.light_pipe_trocar_in_base)
        direction = np.array(eye.light_pipe_direction, dtype=float)
        radius = eye.radius * MM
        # as the MJCF's retina: from 0.15 rad behind the instrument trocar's polar angle
        polar = math.acos(float(trocar[2]) / radius) + 0.15
        return cls(radius=radius, retina_margin=eye.retina_margin * MM,
                   retina_polar_from=polar, lens_centre=to_mm(eye.lens_centre_in_base),
                   lens_semi_axes=np.array(eye.lens_semi_axes, dtype=float) * MM,
                   instrument_trocar=trocar, light_pipe_trocar=pipe_trocar,
                   light_pipe_start=pipe_trocar - LIGHT_PIPE_OUTSIDE * MM * direction,
                   light_pipe_tip=to_mm(eye.light_pipe_tip_in_base),
                   light_pipe_direction=direction, light_pipe_radius=eye.light_pipe_radius * MM,
                   microscope_position=np.array([0.0, 0.0, MICROSCOPE_DISTANCE * radius]))

    def light_cone(self, segments: int = 32) -> tuple[np.ndarray, np.ndarray]:
        """The light pipe's beam as an open cone mesh (vertices (N, 3) mm, faces (M, 3)): apex
        at the pipe's tip, along its direction, :data:`LIGHT_CONE_HALF_ANGLE` wide, reaching the
        sphere along its axis."""
        apex, d = self.light_pipe_tip, self.light_pipe_direction
        # distance from the apex along d to the sphere: |apex + s d| = radius
        b = float(apex @ d)
        length = -b + math.sqrt(b * b - float(apex @ apex) + self.radius ** 2)
        u = np.cross(d, [1.0, 0.0, 0.0] if abs(d[0]) < 0.9 else [0.0, 1.0, 0.0])
        u /= np.linalg.norm(u)
        v = np.cross(d, u)
        r = length * math.tan(LIGHT_CONE_HALF_ANGLE)
        az = np.linspace(0.0, 2.0 * math.pi, segments, endpoint=False)
        rim = apex + length * d + r * (np.cos(az)[:, None] * u + np.sin(az)[:, None] * v)
        vertices = np.vstack([apex, rim])
        faces = np.array([(0, 1 + (j + 1) % segments, 1 + j) for j in range(segments)])
        return vertices, faces


@dataclass(frozen=True)
class ToolPose:
    """The tool at one instant in the eye frame E (mm): the shaft from the tool frame S0 to
    the snake base S, the snake's backbone through every virtual joint to the tip, the tip
    frame's rotation."""

    shaft_start: np.ndarray
    shaft_end: np.ndarray
    snake: np.ndarray  # (K, 3) from S to the tip
    tip: np.ndarray
    tip_rotation: np.ndarray  # 3x3, z along the tool

    @classmethod
    def of(cls, robot, q) -> ToolPose:
        frames = robot.link_frames(q)
        points = (frames[:, :3, 3] - robot.eye.centre_in_base) * MM
        return cls(shaft_start=points[TOOL_FRAME], shaft_end=points[SNAKE_BASE_FRAME],
                   snake=points[SNAKE_BASE_FRAME:], tip=points[-1],
                   tip_rotation=frames[-1, :3, :3])

    def segments(self) -> np.ndarray:
        """The tool's axis as line segments (K, 2, 3) mm: the shaft first, then the snake's
        backbone (shaft and snake have the same radius: one node draws both)."""
        points = np.vstack([self.shaft_start[None], self.snake])
        return np.stack([points[:-1], points[1:]], axis=1)


def cylinder_between(a, b) -> tuple[np.ndarray, np.ndarray, float]:
    """Position (its middle), quaternion (z along a -> b) and height of a cylinder from a to
    b (any unit)."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    return (a + b) / 2.0, quaternion_z_to(b - a), float(np.linalg.norm(b - a))


def force_arrow(origin_mm, force_n) -> np.ndarray:
    """A force arrow's start and end (2, 3) mm: from ``origin_mm``, :data:`FORCE_SCALE` mm per
    N of ``force_n`` (3,) (eye and base frames share their axes)."""
    o = np.asarray(origin_mm, dtype=float)
    return np.stack([o, o + FORCE_SCALE * np.asarray(force_n, dtype=float)])
