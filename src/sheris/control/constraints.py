"""The controller's inequality constraints on the joint velocities, one cycle at a time.

Each constraint is linear in the joint velocities qd (7,): a row ``a . qd <= b``. Distance-like
constraints are vector-field inequalities: for a clearance h(q) that must stay >= h_safe,

    dh/dt = grad_h . J(q) qd >= -eta (h - h_safe)      i.e.  (-grad_h J) qd <= eta (h - h_safe),

so the approach speed toward a boundary shrinks in proportion to the distance left, and where
h < h_safe already the row demands a recovery at the rate eta (h_safe - h). Groups, in row order:

- ``rcm`` (8 rows): the RCM error vector e (trocar to the shaft line, perpendicular to the
  shaft) stays inside an octagon inscribed in the disc of radius ``rcm_tolerance``:
  ``n_k . de/dt <= rcm_eta (delta - n_k . e)`` for 8 unit vectors n_k across the shaft.
- ``retina`` (2 rows): the tip, and the deepest other point of the snake's axis, stay at least
  the eye's ``retina_margin`` inside the sphere.
- ``lens`` (4 rows): the shaft inside the eye (trocar to snake base) and the snake's three
  nearest axis points keep ``lens_clearance`` between their surface and the lens (a lower bound
  of the distance, see :mod:`.geometry`).
- ``light_pipe`` (4 rows): the same parts keep ``light_pipe_clearance`` between their surface
  and the light pipe's.

Taking the nearest snake point and its two neighbours keeps the constrained set local and of
fixed size (a fixed-size QP) while the nearest point slides along the snake.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from . import geometry
from .bodies import SNAKE_BASE_FRAME, TOOL_FRAME, ChainPoints

GROUPS = ("rcm", "retina", "lens", "light_pipe")
GROUP_ROWS = (8, 2, 4, 4)
ROW_GROUP = np.repeat(np.arange(len(GROUPS)), GROUP_ROWS)
ROWS = int(sum(GROUP_ROWS))

_ANGLES = np.arange(8) * (np.pi / 4.0)
_COS, _SIN = np.cos(_ANGLES)[:, None], np.sin(_ANGLES)[:, None]
_ONES3 = np.ones(3)


class Clearances(NamedTuple):
    """The state's distance to each boundary (m): ``rcm_error`` the trocar's distance to the
    shaft line; ``retina`` the smallest depth of the snake's axis inside the sphere; ``lens`` and
    ``light_pipe`` the smallest gap between the tool's surface and the keep-out (the lens value
    is the controller's lower bound)."""

    rcm_error: float
    retina: float
    lens: float
    light_pipe: float


class ConstraintModel:
    """Immutable per-robot constants of the constraints (radii, safe distances, gains)."""

    def __init__(self, robot, config):
        self.eye = robot.eye
        self.points = ChainPoints(robot)
        self.trocar = np.array(robot.eye.instrument_trocar_in_base)
        self.shaft_radius = robot.params.tool.shaft_radius
        self.snake_radius = robot.params.snake.radius
        self.pipe_a = np.array(robot.eye.light_pipe_trocar_in_base)
        self.pipe_b = np.array(robot.eye.light_pipe_tip_in_base)
        self.pipe_radius = robot.eye.light_pipe_radius
        # The octagon's inradius: inside it, |e| <= rcm_tolerance.
        self.rcm_delta = config.rcm_tolerance * math.cos(math.pi / 8.0)
        self.retina_safe = robot.eye.retina_margin
        self.lens_safe = config.lens_clearance
        self.pipe_safe = config.light_pipe_clearance
        self.eta = np.repeat([config.rcm_eta, config.retina_eta, config.lens_eta,
                              config.light_pipe_eta], GROUP_ROWS)
        self.tip = self.points.tip_index
        # Safe distance of each distance row (rows 8..17), radii included.
        body, shaft = self.snake_radius, self.shaft_radius
        pipe = self.pipe_radius + self.pipe_safe
        self._centre = np.array(robot.eye.centre_in_base)
        self._radius = robot.eye.radius
        self._lens_centre = np.array(robot.eye.lens_centre_in_base)
        self._pipe_d = self.pipe_b - self.pipe_a
        self._pipe_unit_over_length = self._pipe_d / float(self._pipe_d @ self._pipe_d)
        self._inv_axes = 1.0 / robot.eye.lens_semi_axes
        self._a_min = float(robot.eye.lens_semi_axes.min())
        self._lens_scale = self._a_min * self._inv_axes  # d/dp of a_min |(p - c) / a|, times r
        # distance kind of each snake-point row: 0 retina, 1 lens, 2 light pipe
        self._row_kind = np.array([0, 0, 1, 1, 1, 2, 2, 2])
        self._safe = np.array([self.retina_safe, self.retina_safe, shaft + self.lens_safe]
                              + [body + self.lens_safe] * 3 + [shaft + pipe] + [body + pipe] * 3)

    def shaft_segment(self, frames, e) -> tuple[np.ndarray, np.ndarray]:
        """The shaft's part inside the eye: from its point nearest the trocar to the snake base
        (a single point while the snake base has not passed the trocar)."""
        b = frames[SNAKE_BASE_FRAME, :3, 3]
        a = self.trocar + e
        if float(frames[TOOL_FRAME, :3, 2] @ (b - a)) <= 0.0:
            a = b
        return a, b

    def clearances(self, frames, e) -> Clearances:
        """The clearances of one configuration, from its link frames and RCM error vector."""
        return self._snake_and_shaft(frames, e)[0]

    def _snake_and_shaft(self, frames, e):
        """Clearances, and per snake point: distances (3, S) and gradients (3, S, 3) to the
        retina, lens and light pipe; the shaft's lens and light-pipe closest points."""
        eye = self.eye
        snake = frames[self.points.snake_slice, :3, 3]
        # All snake points at once, gradients included (few numpy calls: this runs each cycle).
        S = len(snake)
        dist = np.empty((3, S))
        grad = np.empty((3, S, 3))
        rel = np.subtract(snake, self._centre, out=grad[0])
        norm = np.sqrt((rel * rel) @ _ONES3)
        np.subtract(self._radius, norm, out=dist[0])
        rel *= (-1.0 / norm)[:, None]
        scaled = np.multiply(snake - self._lens_centre, self._inv_axes, out=grad[1])
        r = np.sqrt((scaled * scaled) @ _ONES3)
        np.multiply(self._a_min, r - 1.0, out=dist[1])
        scaled *= self._lens_scale
        scaled /= r[:, None]
        rel = snake - self.pipe_a
        t = np.minimum(np.maximum(rel @ self._pipe_unit_over_length, 0.0), 1.0)
        rel -= t[:, None] * self._pipe_d
        pipe = np.sqrt((rel * rel) @ _ONES3, out=dist[2])
        np.divide(rel, np.maximum(pipe, 1e-12)[:, None], out=grad[2])
        a, b = self.shaft_segment(frames, e)
        lens_shaft = geometry.segment_lens_clearance(a, b, eye)
        pipe_shaft = geometry.segment_segment(a, b, self.pipe_a, self.pipe_b)
        mins = dist.min(axis=1).tolist()
        body = self.snake_radius
        clear = Clearances(
            rcm_error=math.sqrt(float(e @ e)),
            retina=mins[0],
            lens=min(mins[1] - body, lens_shaft[0] - self.shaft_radius),
            light_pipe=min(mins[2] - body, pipe_shaft[0] - self.shaft_radius) - self.pipe_radius)
        return clear, snake, dist, grad, lens_shaft, pipe_shaft

    def rows(self, frames, columns, e, J_e) -> tuple[np.ndarray, np.ndarray, Clearances]:
        """``(A (18, 7), b (18,), clearances)``: the constraint rows ``A qd <= b`` at a state
        given by its link frames, the point-velocity columns of
        :meth:`~.bodies.ChainPoints.frames_and_columns`, and the RCM error vector e with its
        Jacobian J_e (3, 7)."""
        A = np.empty((ROWS, 7))
        h = np.empty(ROWS)  # distance left to each row's boundary
        # RCM: 8 directions across the shaft (the tool frame's x and y are across it).
        normals = _COS * frames[TOOL_FRAME, :3, 0] + _SIN * frames[TOOL_FRAME, :3, 1]
        A[:8] = normals @ J_e
        h[:8] = self.rcm_delta - normals @ e

        clear, snake, dist, grad, (lens_shaft, p_lens, g_lens), (pipe_shaft, p_pipe, p_on) = \
            self._snake_and_shaft(frames, e)
        tip = self.tip
        # Retina: the tip and the deepest other point of the snake's axis. Lens and light pipe:
        # the nearest snake point and its two neighbours, and the shaft's nearest point.
        i_lens = _neighbours(int(dist[1].argmin()), tip)
        i_pipe = _neighbours(int(dist[2].argmin()), tip)
        index = [tip, int(dist[0, :tip].argmin()), *i_lens, *i_pipe]
        kind = self._row_kind
        rows = np.einsum("jkc,kc->kj", columns[:, np.add(index, 1)], grad[kind, index])
        d = dist[kind, index]
        # The shaft's two points, by the affine blend of S0's and S's velocities.
        g_pipe = (p_pipe - p_on) / max(pipe_shaft, 1e-12)
        o = frames[TOOL_FRAME, :3, 3]
        axis = frames[SNAKE_BASE_FRAME, :3, 3] - o
        lam = (np.stack((p_lens, p_pipe)) - o) @ (axis / float(axis @ axis))
        g2 = np.stack((g_lens, g_pipe))
        shaft = (1.0 - lam)[:, None] * (g2 @ columns[:, 0].T) + lam[:, None] * (g2 @ columns[:, 1].T)
        A[8:10] = rows[:2]
        A[10] = shaft[0]
        A[11:14] = rows[2:5]
        A[14] = shaft[1]
        A[15:18] = rows[5:]
        A[8:] *= -1.0
        h[8:10] = d[:2]
        h[10] = lens_shaft
        h[11:14] = d[2:5]
        h[14] = pipe_shaft
        h[15:18] = d[5:]
        h[8:] -= self._safe
        return A, self.eta * h, clear


def _neighbours(i: int, last: int) -> tuple[int, int, int]:
    """The snake point i and its two neighbours along the snake (kept within 0..last)."""
    lo = min(max(i - 1, 0), last - 2)
    return lo, lo + 1, lo + 2
