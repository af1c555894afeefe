"""The controller's QP data in numpy: an independent oracle for the C++ core's ``control_qp``.

This is the Python implementation the controller ran before its QP data moved into the core
(``cpp/src/control_*.cpp``), kept for the tests: the same constraint groups, rows, gains, safe
distances, slack layout, joint box and objective, written with numpy from the link frames,
the tip Jacobian and the RCM error vector of the kinematics API. The lens distances are the
exact signed point- and segment-ellipsoid distances by bisection (``sheris.control.geometry``,
independent of the core's Newton and regula falsi). The one change: the velocity
Jacobians of the tool's points are the sums of the joints' twists (from the link frames and
the joint axes of the parameter file) instead of central differences, so the comparison with
the core can be tight (~1e-12); ``test_bodies`` checks them against finite differences.

Units: m, rad, s. Snake points are indexed along the snake's axis: 0 the snake base, then
each virtual joint's rotation point, the last one the tool tip. Snake piece k is the rigid
segment between snake points k and k + 1; the lens and light-pipe rows and clearances are
minima over pieces (the point that attains the minimum moves with the blend of its ends'
velocities).
"""

from __future__ import annotations

import math

import numpy as np

from sheris.control import Clearances
from sheris.control import geometry as g
from sheris.control.bodies import SNAKE_BASE_FRAME, TOOL_FRAME
from sheris.control.constraints import KEEPOUT_TIGHTENING

GROUP_ROWS = (8, 2, 4, 4)
ROW_GROUP = np.repeat(np.arange(4), GROUP_ROWS)
ROWS = 18
REFERENCE_SPEED = 1e-3

_ANGLES = np.arange(8) * (np.pi / 4.0)
_COS, _SIN = np.cos(_ANGLES)[:, None], np.sin(_ANGLES)[:, None]
_ONES3 = np.ones(3)


# ---- geometry of one configuration -------------------------------------------------------------
def _norms(v):
    return np.sqrt((v * v) @ _ONES3)


def retina_clearance(points_in_base, eye):
    """Depth of points (N, 3) inside the eye sphere (N,) (m)."""
    return eye.radius - _norms(np.asarray(points_in_base, dtype=float) - eye.centre_in_base)


def retina_gradient(points_in_base, eye):
    """Gradient (N, 3) of :func:`retina_clearance`: toward the eye's centre."""
    rel = np.asarray(points_in_base, dtype=float) - eye.centre_in_base
    return -rel / np.maximum(_norms(rel), 1e-12)[:, None]


def lens_gradient(points_in_base, eye):
    """Gradient (N, 3) of the signed lens distance: the outward normal at the closest point."""
    return g.lens_signed_distance(points_in_base, eye)[1]


def segment_lens_clearance(a_in_base, b_in_base, eye):
    """``(distance, point, gradient)``: the smallest signed lens distance over the segment
    [a, b] (bisection, :func:`sheris.control.geometry.segment_lens_distance_batch`), the
    segment's point that attains it and the distance's gradient there."""
    dist, _, point, normal = g.segment_lens_distance_batch(a_in_base[None], b_in_base[None], eye)
    return float(dist[0]), point[0], normal[0]


def segment_segment(p0, p1, q0, q1):
    """Closest points of the segments [p0, p1] and [q0, q1] (Ericson, *Real-Time Collision
    Detection*, 5.1.9): ``(distance, point_on_p, point_on_q)``."""
    p0x, p0y, p0z = p0.tolist()
    q0x, q0y, q0z = q0.tolist()
    d1x, d1y, d1z = (p1 - p0).tolist()
    d2x, d2y, d2z = (q1 - q0).tolist()
    rx, ry, rz = p0x - q0x, p0y - q0y, p0z - q0z
    a = d1x * d1x + d1y * d1y + d1z * d1z
    e = d2x * d2x + d2y * d2y + d2z * d2z
    f = d2x * rx + d2y * ry + d2z * rz
    eps = 1e-30
    if a <= eps and e <= eps:
        s = t = 0.0
    elif a <= eps:
        s, t = 0.0, min(1.0, max(0.0, f / e))
    else:
        c = d1x * rx + d1y * ry + d1z * rz
        if e <= eps:
            t, s = 0.0, min(1.0, max(0.0, -c / a))
        else:
            b = d1x * d2x + d1y * d2y + d1z * d2z
            denom = a * e - b * b
            s = min(1.0, max(0.0, (b * f - c * e) / denom)) if denom > eps else 0.0
            t = (b * s + f) / e
            if t < 0.0:
                t, s = 0.0, min(1.0, max(0.0, -c / a))
            elif t > 1.0:
                t, s = 1.0, min(1.0, max(0.0, (b - c) / a))
    cp = (p0x + s * d1x, p0y + s * d1y, p0z + s * d1z)
    cq = (q0x + t * d2x, q0y + t * d2y, q0z + t * d2z)
    dist = math.sqrt((cp[0] - cq[0]) ** 2 + (cp[1] - cq[1]) ** 2 + (cp[2] - cq[2]) ** 2)
    return dist, np.array(cp), np.array(cq)


# ---- point velocities ----------------------------------------------------------------------------
class ChainPoints:
    """Velocity Jacobians of the tool's points, summed from the joints' twists in numpy."""

    def __init__(self, robot):
        self.robot = robot
        tip_frame = len(robot.frame_names) - 1
        self.snake_slice = slice(SNAKE_BASE_FRAME, tip_frame + 1)
        self.snake_count = tip_frame + 1 - SNAKE_BASE_FRAME
        self.tip_index = self.snake_count - 1
        self._axes = [np.array(j.axis, dtype=float) for j in robot.params.joints]
        self._prismatic = [j.type == "prismatic" for j in robot.params.joints]
        # virtual joints: frame names snake_yaw_.. turn about their y axis, snake_pitch_.. x
        names = robot.frame_names[SNAKE_BASE_FRAME + 1:tip_frame]
        self._virtual_axis_col = np.array([1 if "yaw" in n else 0 for n in names])
        self._virtual_dof = np.array([0 if "yaw" in n else 1 for n in names])
        self._ratio = 1.0 / robot.params.snake.joint_count

    def frames_and_columns(self, q):
        """``(frames, columns)``: the link frames at q and ``columns[j, i] = d p_i / d q_j``
        (7, S + 1, 3) for the origin of the tool frame S0 (i = 0) and the snake points."""
        frames = self.robot.link_frames(q)
        pts = frames[TOOL_FRAME:, :3, 3]  # S0, then the snake points
        cols = np.zeros((7, len(pts), 3))
        for j in range(5):
            a = frames[j, :3, :3] @ self._axes[j]
            cols[j] = a if self._prismatic[j] else np.cross(a, pts - frames[j, :3, 3])
        vj = frames[SNAKE_BASE_FRAME + 1:-1]
        for k in range(len(vj)):
            w = vj[k, :3, self._virtual_axis_col[k]]
            # the virtual joint k moves the snake points after its rotation point (index k + 1)
            moved = slice(k + 3, None)
            cols[5 + self._virtual_dof[k], moved] += self._ratio * np.cross(
                w, pts[moved] - vj[k, :3, 3])
        return frames, cols


# ---- the rows and the QP -------------------------------------------------------------------------
def _neighbours(i, last):
    lo = min(max(i - 1, 0), last - 2)
    return lo, lo + 1, lo + 2


class ReferenceRows:
    """The constraint rows and the QP data of one cycle, as the Python controller built them."""

    def __init__(self, robot, config):
        self.robot = robot
        self.config = config
        self.eye = robot.eye
        self.points = ChainPoints(robot)
        self.trocar = np.array(robot.eye.instrument_trocar_in_base)
        self.shaft_radius = robot.params.tool.shaft_radius
        self.snake_radius = robot.params.snake.radius
        self.pipe_a = np.array(robot.eye.light_pipe_trocar_in_base)
        self.pipe_b = np.array(robot.eye.light_pipe_tip_in_base)
        self.pipe_radius = robot.eye.light_pipe_radius
        self.rcm_delta = config.rcm_tolerance * math.cos(math.pi / 8.0)
        self.eta = np.repeat([config.rcm_eta, config.retina_eta, config.lens_eta,
                              config.light_pipe_eta], GROUP_ROWS)
        self.tip = self.points.tip_index
        body, shaft = self.snake_radius, self.shaft_radius
        pipe = self.pipe_radius + config.light_pipe_clearance + KEEPOUT_TIGHTENING
        lens = config.lens_clearance + KEEPOUT_TIGHTENING
        self._centre = np.array(robot.eye.centre_in_base)
        self._radius = robot.eye.radius
        self._lens_centre = np.array(robot.eye.lens_centre_in_base)
        self._pipe_d = self.pipe_b - self.pipe_a
        self._pipe_unit_over_length = self._pipe_d / float(self._pipe_d @ self._pipe_d)
        self._safe = np.array([robot.eye.retina_margin] * 2 + [shaft + lens] + [body + lens] * 3
                              + [shaft + pipe] + [body + pipe] * 3)
        self.speed = config.speed_fraction * robot.velocity_limit
        span = robot.upper - robot.lower
        self.lower_soft = robot.lower + config.joint_margin * span
        self.upper_soft = robot.upper - config.joint_margin * span

    def shaft_segment(self, frames, e):
        """The shaft's part inside the eye: from its point nearest the trocar to the snake base
        (a single point while the snake base has not passed the trocar)."""
        b = frames[SNAKE_BASE_FRAME, :3, 3]
        a = self.trocar + e
        if float(frames[TOOL_FRAME, :3, 2] @ (b - a)) <= 0.0:
            a = b
        return a, b

    def shaft_on_lens_kink(self, frames, e, tol=1e-9):
        """Whether the shaft's nearest point to the lens lies inside it within ``tol`` (m) of
        the plane of the larger semi-axes: on the medial disc, where the signed distance has a
        kink and two closest points (its gradient is then either normal)."""
        dist, point, _ = segment_lens_clearance(*self.shaft_segment(frames, e), self.eye)
        k = int(np.argmin(self.eye.lens_semi_axes))
        return dist < 0.0 and abs(point[k] - self._lens_centre[k]) < tol

    def lens_kink_rows(self, frames, e, tol=1e-9):
        """The lens rows (10: the shaft, 11-13: the snake pieces) whose minimising point lies
        inside the lens within ``tol`` (m) of the plane of its larger semi-axes: on the medial
        disc, where the signed distance has a kink (either closest point's normal is a
        gradient, so the row is not unique)."""
        rows = [10] if self.shaft_on_lens_kink(frames, e, tol) else []
        snake = frames[self.points.snake_slice, :3, 3]
        dist, s, _ = self.pieces(snake)
        k_axis = int(np.argmin(self.eye.lens_semi_axes))
        for j, k in enumerate(_neighbours(int(dist[0].argmin()), self.tip - 1)):
            point = snake[k] + s[0, k] * (snake[k + 1] - snake[k])
            if dist[0, k] < 0.0 and abs(point[k_axis] - self._lens_centre[k_axis]) < tol:
                rows.append(11 + j)
        return rows

    def clearances(self, frames, e):
        """The :class:`~sheris.control.Clearances` (m) of a configuration."""
        return self._snake_and_shaft(frames, e)[0]

    def _snake_and_shaft(self, frames, e):
        snake = frames[self.points.snake_slice, :3, 3]
        S = len(snake)
        dist = np.empty((3, S))
        grad = np.empty((3, S, 3))
        rel = snake - self._centre
        norm = _norms(rel)
        dist[0] = self._radius - norm
        grad[0] = rel * (-1.0 / np.maximum(norm, 1e-12))[:, None]
        dist[1], grad[1] = g.lens_signed_distance(snake, self.eye)
        rel = snake - self.pipe_a
        t = np.clip(rel @ self._pipe_unit_over_length, 0.0, 1.0)
        rel = rel - t[:, None] * self._pipe_d
        dist[2] = _norms(rel)
        grad[2] = rel / np.maximum(dist[2], 1e-12)[:, None]
        pieces = self.pieces(snake)
        a, b = self.shaft_segment(frames, e)
        lens_shaft = segment_lens_clearance(a, b, self.eye)
        pipe_shaft = segment_segment(a, b, self.pipe_a, self.pipe_b)
        body = self.snake_radius
        clear = Clearances(
            math.sqrt(float(e @ e)), float(dist[0].min()),
            min(float(pieces[0][0].min()) - body, lens_shaft[0] - self.shaft_radius),
            min(float(pieces[0][1].min()) - body, pipe_shaft[0] - self.shaft_radius)
            - self.pipe_radius)
        return clear, dist, grad, pieces, lens_shaft, pipe_shaft

    def pieces(self, snake):
        """``(distance (2, P), s (2, P), gradient (2, P, 3))`` of the snake's P pieces (snake
        points k, k + 1): row 0 the smallest signed lens distance (bisection), row 1 the
        distance to the light pipe's axis segment; s where along the piece, and the distance's
        gradient at that point."""
        P = len(snake) - 1
        dist, s, grad = np.empty((2, P)), np.empty((2, P)), np.empty((2, P, 3))
        # lens: convex along a piece, so at an end unless the ends' slopes straddle zero
        d_pt, n_pt = g.lens_signed_distance(snake, self.eye)
        ab = snake[1:] - snake[:-1]
        g0, g1 = np.sum(n_pt[:-1] * ab, axis=1), np.sum(n_pt[1:] * ab, axis=1)
        at_a = (np.sum(ab * ab, axis=1) <= 1e-30) | (g0 >= 0.0)
        end = np.where(at_a, 0, 1)
        dist[0], s[0] = d_pt[np.arange(P) + end], end.astype(float)
        grad[0] = n_pt[np.arange(P) + end]
        inner = np.flatnonzero(~at_a & (g1 > 0.0))
        if len(inner):
            dist[0, inner], s[0, inner], _, grad[0, inner] = g.segment_lens_distance_batch(
                snake[inner], snake[inner + 1], self.eye)
        for k in range(P):
            d, cp, cq = segment_segment(snake[k], snake[k + 1], self.pipe_a, self.pipe_b)
            ab = snake[k + 1] - snake[k]
            length2 = float(ab @ ab)
            dist[1, k] = d
            s[1, k] = float((cp - snake[k]) @ ab) / length2 if length2 > 1e-30 else 0.0
            grad[1, k] = (cp - cq) / max(d, 1e-12)
        return dist, s, grad

    def rows(self, frames, columns, e, J_e):
        """``(A (18, 7), b (18,), clearances)``: the rows ``A qd <= b``."""
        A = np.empty((ROWS, 7))
        h = np.empty(ROWS)
        normals = _COS * frames[TOOL_FRAME, :3, 0] + _SIN * frames[TOOL_FRAME, :3, 1]
        A[:8] = normals @ J_e
        h[:8] = self.rcm_delta - normals @ e
        clear, dist, grad, (p_dist, p_s, p_grad), (lens_shaft, p_lens, g_lens), \
            (pipe_shaft, p_pipe, p_on) = self._snake_and_shaft(frames, e)
        tip = self.tip
        index = [tip, int(dist[0, :tip].argmin())]
        rows = np.einsum("jkc,kc->kj", columns[:, np.add(index, 1)], grad[0, index])
        d = list(dist[0, index])
        piece_rows = []
        for kind in range(2):  # lens, light pipe: the nearest piece and its neighbours
            for k in _neighbours(int(p_dist[kind].argmin()), tip - 1):
                sk = p_s[kind, k]
                blend = (1.0 - sk) * columns[:, k + 1] + sk * columns[:, k + 2]  # (7, 3)
                piece_rows.append(blend @ p_grad[kind, k])
                d.append(p_dist[kind, k])
        rows = np.vstack((rows, piece_rows))
        g_pipe = (p_pipe - p_on) / max(pipe_shaft, 1e-12)
        o = frames[TOOL_FRAME, :3, 3]
        axis = frames[SNAKE_BASE_FRAME, :3, 3] - o
        lam = (np.stack((p_lens, p_pipe)) - o) @ (axis / float(axis @ axis))
        g2 = np.stack((g_lens, g_pipe))
        shaft = (1.0 - lam)[:, None] * (g2 @ columns[:, 0].T) \
            + lam[:, None] * (g2 @ columns[:, 1].T)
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

    def velocity_bounds(self, q):
        c = self.config
        lo = np.maximum(-self.speed, c.joint_eta * (self.lower_soft - q))
        hi = np.minimum(self.speed, c.joint_eta * (self.upper_soft - q))
        return np.minimum(lo, self.speed), np.maximum(hi, -self.speed)

    def qp(self, q, target):
        """The cycle's QP: a dict with H, g, C, u, lower, upper (x = (qd / speed, slacks)), the
        rows A, b, the clearances, position_error and direction_error."""
        c = self.config
        robot = self.robot
        frames, columns = self.points.frames_and_columns(q)
        J = robot.jacobian(q)
        e, J_e = robot.rcm_error_vector(q)
        A, b, clear = self.rows(frames, columns, e, J_e)
        rs = 1.0 / REFERENCE_SPEED
        column_scale = self.speed * rs
        tip = frames[-1]
        R = tip[:3, :3]
        err_p = target.position_in_eye + self._centre - tip[:3, 3]
        M = np.zeros((8, 7))
        t = np.zeros(8)
        M[:3] = J[:3]
        t[:3] = _saturate(target.velocity_in_eye + c.position_gain * err_p, c.max_tip_speed)
        d_star = target.direction_in_eye
        dir_err = 0.0
        if d_star is not None:
            d = R[:, 2]
            axis = np.cross(d, d_star)
            dir_err = math.atan2(float(np.linalg.norm(axis)), float(d @ d_star))
            if c.task == "pose":
                w_star = _saturate(target.angular_velocity_in_eye + c.direction_gain * axis,
                                   c.max_tip_angular_speed)
                across = R[:, :2].T
                M[3:5] = (across @ J[3:]) * c.direction_length
                t[3:5] = (across @ w_star) * c.direction_length
        root = math.sqrt(c.rcm_weight)
        M[5:] = J_e * root
        t[5:] = e * (-c.rcm_gain * root)
        M *= column_scale
        n = 7 + 4
        H = np.zeros((n, n))
        H[:7, :7] = M.T @ M + c.damping * np.eye(7)
        H[7:, 7:] = np.eye(4)
        g = np.full(n, c.slack_weight)
        g[:7] = -(M.T @ (t * rs))
        if c.task == "position" and c.posture_weight > 0.0:
            s = self.speed[5:7]
            H[5:7, 5:7] += c.posture_weight * np.diag(s * s)
            g[5:7] += c.posture_weight * s * c.posture_gain * q[5:7]
        C = np.zeros((ROWS, n))
        C[:, :7] = A * column_scale
        C[np.arange(ROWS), 7 + ROW_GROUP] = -1.0
        lo, hi = self.velocity_bounds(q)
        lower = np.zeros(n)
        upper = np.full(n, 1e6)
        lower[:7] = lo / self.speed
        upper[:7] = hi / self.speed
        return {"H": H, "g": g, "C": C, "u": b * rs, "lower": lower, "upper": upper, "A": A,
                "b": b, "clearances": clear, "position_error": float(np.linalg.norm(err_p)),
                "direction_error": dir_err}


def _saturate(v, limit):
    n = math.sqrt(float(v @ v))
    return v if n <= limit else v * (limit / n)
