"""Motions in eye coordinates checked at a stated resolution, and the linear planners.

A motion between two eye-coordinate configurations is the straight line between them; the RCM
holds all along it by construction. It is checked at nodes spaced so that no point of the
instrument moves more than ``PlanningOptions.max_step`` (m) and no angle more than
``max_step_angle`` (rad) between two nodes. The displacement bound, for a step Δ of
``q_eye = (dist, roll, tilt, pitch_snake, yaw_snake)``, is

    |Δdist| + |ω| (max |dist| + L) + |Δyaw_snake| L_yaw + |Δpitch_snake| L_pitch

Every instrument point is ``trocar + R(roll, tilt) v`` with ``|v| <= |dist| + L`` (L the snake's
length); the shaft's rotation is at most ``|ω| = sqrt(Δroll² + Δtilt² + 2|Δroll Δtilt cos γ|)``,
γ the angle between the roll and tilt axes (90° nominally); a snake angle turns each of its
virtual joints by an equal share, moving a point beyond a joint by at most the share times the
arc length to it, so ``L_yaw``, ``L_pitch`` are the mean arc lengths from the yaw (pitch) virtual
joints to the tip. Checks with margin m at the nodes so leave at least ``m - max_step / 2``
between them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..geometry import origin_matrix
from ..kinematics import checks as _checks
from .options import PlanningOptions
from .validity import ValidityChecker, ValidityReport


@dataclass(frozen=True)
class MotionResult:
    """The check of a piecewise-linear motion in eye coordinates.

    Attributes:
        valid: whether every node passed.
        q_eye: (M, 5) the checked nodes (m, rad); q (M, 7) the same in robot joints.
        waypoints: (K, 5) the corners of the motion (its first and last node included).
        report: the ``ValidityReport`` of the nodes.
        failed_node: index of the first invalid node, or None.
        failed_at: fraction of the motion's steps done before that node (0..1), or None.
        reasons: readable lines for the first invalid node ([] when valid).
        max_step: the displacement bound of the largest step taken (m).
        status: "ok", or why the motion is not valid.
    """

    valid: bool
    q_eye: np.ndarray
    q: np.ndarray
    waypoints: np.ndarray
    report: ValidityReport
    failed_node: int | None
    failed_at: float | None
    reasons: list[str]
    max_step: float
    status: str

    @property
    def failed_checks(self) -> tuple[str, ...]:
        return () if self.failed_node is None else self.report.failed(self.failed_node)


def _snake_levers(p) -> tuple[float, float]:
    """Mean arc length (m) from the yaw and from the pitch virtual joints to the tip."""
    s = p.snake
    pitch = 2.0 * s.rolling_radius + s.link_length
    yaw, pit = [], []
    for k in range(1, s.joint_count + 1):
        start = (k - 1) * pitch
        (yaw if k % 2 else pit).extend((s.length - start, s.length - start - 2.0 * s.rolling_radius))
    return float(np.mean(yaw)), float(np.mean(pit))


def _cos_roll_tilt(p) -> float:
    """|cos| of the angle between the roll and tilt axes (constant: tilt rides on roll)."""
    roll, tilt = p.joints[3], p.joints[4]
    axis_tilt = origin_matrix(tilt.origin)[:3, :3] @ np.array(tilt.axis)
    return float(abs(np.dot(np.array(roll.axis), axis_tilt)))


class MotionChecker:
    """Discretises and checks motions in eye coordinates for one robot and its options."""

    def __init__(self, checker: ValidityChecker, options: PlanningOptions | None = None):
        self.checker = checker
        self.options = options = PlanningOptions(validity=checker.options) if options is None \
            else options
        if not isinstance(options, PlanningOptions):
            raise ValueError(f"options: expected PlanningOptions (got {options!r})")
        if options.validity != checker.options:
            # roadmap files record options.validity: it must be what the checker applies
            raise ValueError("options.validity: differs from the checker's ValidityOptions")
        p = checker.robot.params
        self.snake_length = p.snake.length
        self.lever_yaw, self.lever_pitch = _snake_levers(p)
        self.cos_roll_tilt = _cos_roll_tilt(p)

    def step_bound(self, a, b) -> np.ndarray:
        """Bound of the largest instrument-point displacement (m) along the lines a -> b
        (..., 5) in eye coordinates."""
        d = np.abs(b - a)
        reach = np.maximum(np.abs(a[..., 0]), np.abs(b[..., 0])) + self.snake_length
        omega = np.sqrt(d[..., 1] ** 2 + d[..., 2] ** 2
                        + 2.0 * self.cos_roll_tilt * d[..., 1] * d[..., 2])
        return d[..., 0] + omega * reach + d[..., 3] * self.lever_pitch + d[..., 4] * self.lever_yaw

    def steps(self, a, b) -> np.ndarray:
        """Number of steps (>= 1) each line a -> b (..., 5) is checked with."""
        o = self.options
        angle = np.max(np.abs(b[..., 1:] - a[..., 1:]), axis=-1)
        n = np.maximum(self.step_bound(a, b) / o.max_step, angle / o.max_step_angle)
        return np.maximum(np.ceil(n - 1e-9), 1).astype(np.int64)

    def discretise(self, waypoints) -> tuple[np.ndarray, np.ndarray]:
        """Nodes (M, 5) of the polyline through waypoints (K, 5), and each node's segment."""
        w = np.asarray(waypoints, dtype=float)
        if len(w) == 1:
            return w.copy(), np.zeros(1, dtype=np.int64)
        n = self.steps(w[:-1], w[1:])
        seg = np.repeat(np.arange(len(n)), n)
        start = np.concatenate(([0], np.cumsum(n)[:-1]))
        s = (np.arange(int(n.sum())) - np.repeat(start, n)) / np.repeat(n, n)
        nodes = w[seg] + s[:, None] * (w[seg + 1] - w[seg])
        return np.vstack((nodes, w[-1:])), np.append(seg, len(n) - 1)

    def check_path(self, waypoints, *, exact: bool = False) -> MotionResult:
        """Check the polyline through eye-coordinate waypoints (K, 5) at the resolution."""
        w = _checks.batch("waypoints", waypoints, 5)
        if len(w) == 0:
            raise ValueError("waypoints: expected at least one configuration")
        nodes, _ = self.discretise(w)
        report = self.checker.check_eye(nodes, exact=exact)
        bound = self.step_bound(nodes[:-1], nodes[1:]) if len(nodes) > 1 else np.zeros(1)
        bad = report.first_invalid()
        steps = max(len(nodes) - 1, 1)
        status = "ok"
        if bad is not None:
            status = (f"invalid from {100.0 * bad / steps:.0f}% along: "
                      + "; ".join(report.reasons(bad)) + "; " + _deepest(report, steps))
        return MotionResult(
            valid=bad is None, q_eye=nodes, q=report.q, waypoints=w, report=report,
            failed_node=bad, failed_at=None if bad is None else bad / steps,
            reasons=[] if bad is None else report.reasons(bad),
            max_step=float(bound.max()), status=status)

    def check_edges(self, a, b, *, ends: bool = True, coarse_first: bool = False) -> np.ndarray:
        """(E,) bool: whether each line a[i] -> b[i] (E, 5) is valid at every node, all edges
        in one batch; ``ends=False`` leaves out the end points (already known valid).
        ``coarse_first`` checks every 8th node of all edges first and the other nodes only of
        the edges that passed: cheaper when many edges are blocked, the same verdicts."""
        a = np.asarray(a, dtype=float)
        b = np.asarray(b, dtype=float)
        if len(a) == 0:
            return np.zeros(0, dtype=bool)
        n = self.steps(a, b)
        first = 0 if ends else 1
        count = n + 1 - 2 * first  # nodes checked per edge
        edge = np.repeat(np.arange(len(n)), count)
        start = np.concatenate(([0], np.cumsum(count)[:-1]))
        k = np.arange(int(count.sum())) - np.repeat(start, count)
        s = (k + first) / np.repeat(n, count)
        nodes = a[edge] + s[:, None] * (b[edge] - a[edge])
        ok = np.ones(len(nodes), dtype=bool)
        todo = np.ones(len(nodes), dtype=bool)
        if coarse_first:
            coarse = (k % 8) == 0
            ok[coarse] = self.checker.valid_eye(nodes[coarse])
            blocked = np.zeros(len(n), dtype=bool)
            np.logical_or.at(blocked, edge[coarse], ~ok[coarse])
            todo = ~coarse & ~blocked[edge]
        ok[todo] = self.checker.valid_eye(nodes[todo])
        verdict = np.ones(len(n), dtype=bool)
        np.logical_and.at(verdict, edge, ok)
        return verdict

    def check_motion(self, a, b) -> bool:
        """Whether the line a -> b (5,) is valid at every node, end points included: one edge
        of :meth:`check_edges`, coarse nodes first, so that a blocked motion is usually
        rejected at an eighth of the cost (the order OMPL's discrete motion validator follows,
        in two rounds)."""
        return bool(self.check_edges(a[None], b[None], coarse_first=True)[0])


def _deepest(report: ValidityReport, steps: int) -> str:
    """The largest shortfall of each failing geometric check along a motion."""
    out = []
    for name, c in report.checks.items():
        if name == "joint_limits" or c.ok.all():
            continue
        worst = c.worst_margin()
        i = int(np.argmin(worst))
        out.append(f"{name} short by up to {-worst[i]:.3g} m ({c.parts[c.worst[i]]}, "
                   f"{100.0 * i / steps:.0f}% along)")
    return "deepest: " + (", ".join(out) if out else "joint limits")


def linear_eye(motion: MotionChecker, start_eye, goal_eye) -> MotionResult:
    """The straight line from start to goal in eye coordinates (5,) (m, rad), checked."""
    a = _checks.vector("start_eye", start_eye, 5)
    b = _checks.vector("goal_eye", goal_eye, 5)
    return motion.check_path(np.vstack((a, b)))


def to_eye_checked(checker: ValidityChecker, name: str, q) -> np.ndarray:
    """Robot joints q (7,) -> eye coordinates (5,); ValueError if q misses the RCM."""
    q = _checks.vector(name, q, 7)
    q_eye, err = checker.robot.to_eye(q)
    if err > checker.options.rcm_tolerance:
        raise ValueError(f"{name}: the shaft misses the trocar by {err:.3g} m "
                         f"(rcm_tolerance {checker.options.rcm_tolerance:.3g} m)")
    return q_eye
