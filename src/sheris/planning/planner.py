"""The planner's front door: plans between configurations or tip targets inside the eye.

``Planner(robot)`` holds the checks and, once built, a roadmap. ``plan_eye``, ``plan_q`` and
``plan_tip`` try the straight line first (in eye coordinates; for tip targets, in tip space
through IK) and fall back on the roadmap. Every returned path has been checked at the planner's
resolution; anything else comes back as a status with a reason, never as an exception from OMPL.
Input errors (NaN, wrong shapes, a target outside the eye) raise ``ValueError``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from ..kinematics import checks as _checks
from ..kinematics.target import TipTarget
from ..geometry import distances as _g
from .motion import MotionChecker, MotionResult, to_eye_checked
from .options import PlanningOptions
from .roadmap import PLANNERS, Roadmap
from .timing import TimedTrajectory, time_path
from .validity import ValidityChecker

METHODS = ("auto", "linear", "linear_tip") + PLANNERS


@dataclass(frozen=True)
class PlanResult:
    """A plan, or why there is none.

    Attributes:
        status: "ok", "invalid_start", "invalid_goal", "unreachable_start", "unreachable_goal",
            "no_path", "linear_blocked" (method "linear" / "linear_tip" only).
        message: one readable line.
        planner: what produced the path: "linear", "linear_tip", "PRM", "PRMstar", or "" .
        waypoints: (K, 5) eye coordinates of the path's corners (m, rad); empty unless ok.
        motion: the path checked at the resolution, margins exact (None unless ok).
        attempts: what was tried, in order, with its outcome.
        roadmap_nodes, roadmap_edges: of the roadmap used (0 when none).
        plan_time: wall time (s), roadmap building included.
        start_eye, goal_eye: the ends in eye coordinates, when known (IK solutions for tips).
    """

    status: str
    message: str
    planner: str
    waypoints: np.ndarray
    motion: MotionResult | None
    attempts: tuple[str, ...] = ()
    roadmap_nodes: int = 0
    roadmap_edges: int = 0
    plan_time: float = 0.0
    start_eye: np.ndarray | None = None
    goal_eye: np.ndarray | None = None

    @property
    def ok(self) -> bool:
        return self.status == "ok"

    def __repr__(self) -> str:
        """One line per fact, arrays summarised by their shape (a plan is thousands of rows)."""
        out = [f"PlanResult(status={self.status!r}, planner={self.planner!r}, "
               f"plan_time={self.plan_time:.3g} s", f"  message={self.message!r}",
               f"  waypoints: {len(self.waypoints)} (eye coordinates, m and rad)"]
        if self.motion is not None:
            out.append(f"  motion: {len(self.motion.q_eye)} configurations checked, max step "
                       f"{self.motion.max_step:.3g} m")
        if self.roadmap_nodes:
            out.append(f"  roadmap: {self.roadmap_nodes} nodes, {self.roadmap_edges} edges")
        for name in ("start_eye", "goal_eye"):
            a = getattr(self, name)
            if a is not None:
                out.append(f"  {name}=[{', '.join(f'{x:.4g}' for x in a)}]")
        out += [f"  tried {a}" for a in self.attempts]
        return "\n".join(out) + ")"


class Planner:
    """Plans for one robot with one set of options. A roadmap is built on first need (or by
    :meth:`build_roadmap`, or given with :meth:`use_roadmap`) and reused by later plans;
    ``seed`` and ``lazy`` are those of the roadmap built on first need (see
    :meth:`Roadmap.build`)."""

    def __init__(self, robot, options: PlanningOptions | None = None, *, seed: int = 0,
                 lazy: bool = False):
        self.robot = robot
        self.options = options = PlanningOptions() if options is None else options
        if not isinstance(options, PlanningOptions):
            raise ValueError(f"options: expected PlanningOptions (got {options!r})")
        self.checker = ValidityChecker(robot, options.validity)
        self.motion = MotionChecker(self.checker, options)
        self.seed, self.lazy = seed, lazy
        self.roadmap: Roadmap | None = None

    # ---- roadmaps ---------------------------------------------------------------------------
    def build_roadmap(self, nodes: int | None = None, *, planner: str = "PRM",
                      seed: int | None = None, lazy: bool | None = None) -> Roadmap:
        """Build the roadmap later plans use (``nodes`` default ``options.roadmap_nodes``;
        ``seed``, ``lazy`` default the planner's)."""
        self.roadmap = Roadmap.build(self.motion, nodes, planner=planner,
                                     seed=self.seed if seed is None else seed,
                                     lazy=self.lazy if lazy is None else lazy)
        return self.roadmap

    def use_roadmap(self, roadmap: Roadmap) -> None:
        if roadmap.motion.options != self.options:
            raise ValueError("roadmap: built with other planning options than this planner's")
        self.roadmap = roadmap

    # ---- planning ---------------------------------------------------------------------------
    def plan_q(self, start_q, goal_q, *, method: str = "auto") -> PlanResult:
        """Plan between robot joint configurations (7,) (m, rad) whose shafts pass the trocar."""
        a = to_eye_checked(self.checker, "start_q", start_q)
        b = to_eye_checked(self.checker, "goal_q", goal_q)
        return self.plan_eye(a, b, method=method)

    def plan_eye(self, start_eye, goal_eye, *, method: str = "auto") -> PlanResult:
        """Plan between eye-coordinate configurations (5,) (m, rad). ``method``: "auto" (the
        straight line, else the roadmap), "linear", "PRM" or "PRMstar" (the roadmap only; a
        roadmap already in use is reused whatever its planner)."""
        t0 = time.perf_counter()
        a = _checks.vector("start_eye", start_eye, 5)
        b = _checks.vector("goal_eye", goal_eye, 5)
        if method not in METHODS or method == "linear_tip":
            raise ValueError(f"method: expected one of auto, linear, {', '.join(PLANNERS)} "
                             f"(got {method!r})")
        return self._plan_eye(a, b, method, (), t0)

    def _plan_eye(self, a, b, method: str, _attempts: tuple[str, ...], t0: float) -> PlanResult:
        """plan_eye on checked ends, after the ``_attempts`` already made since ``t0``."""
        report = self.checker.check_eye(np.vstack((a, b)))
        for i, name in enumerate(("start", "goal")):
            if not report.valid[i]:
                return self._result(f"invalid_{name}", f"the {name} is not valid: "
                                    + "; ".join(self.checker.explain(report, i)), "", None,
                                    _attempts, t0, a, b)
        attempts = list(_attempts)
        if method in ("auto", "linear"):
            line = self.motion.check_path(np.vstack((a, b)), exact=True)
            if line.valid:
                return self._result("ok", "straight line in eye coordinates", "linear", line,
                                    attempts + ["linear: ok"], t0, a, b)
            attempts.append("linear: " + line.status)
            if method == "linear":
                return self._result("linear_blocked", line.status, "", None, attempts, t0, a, b)
        if self.roadmap is None:
            self.build_roadmap(planner=method if method in PLANNERS else "PRM")
        rm = self.roadmap
        found = rm.query(a, b)
        attempts.append(f"{rm.planner}: {found.status}")
        if not found.ok:
            status = found.status if found.status in ("invalid_start", "invalid_goal") else "no_path"
            return self._result(status, found.message, "", None, attempts, t0, a, b)
        checked = self.motion.check_path(found.waypoints, exact=True)
        if not checked.valid:  # cannot happen: every piece was checked; kept as a guard
            return self._result("no_path", "roadmap path failed its final check: "
                                + checked.status, "", None, attempts, t0, a, b)
        return self._result("ok", f"roadmap path, {len(found.waypoints)} waypoints", rm.planner,
                            checked, attempts, t0, a, b)

    def plan_tip(self, start: TipTarget, goal: TipTarget, *, method: str = "auto",
                 seed_q=None) -> PlanResult:
        """Plan between tip targets (eye frame). Both ends are solved by IK; "auto" tries the
        straight line in tip space, then plans between the two IK solutions (``plan_eye``)."""
        t0 = time.perf_counter()
        if method not in METHODS:
            raise ValueError(f"method: expected one of {', '.join(METHODS)} (got {method!r})")
        for name, target in (("start", start), ("goal", goal)):  # both, before any IK
            self._check_tip(name, target)
        ends = []
        for name, target in (("start", start), ("goal", goal)):
            q_eye, why = self.tip_to_eye(name, target, seed_q=seed_q)
            if q_eye is None:
                return self._result(f"unreachable_{name}", why, "", None, (), t0)
            ends.append(q_eye)
        attempts = []
        if method in ("auto", "linear_tip"):
            line = self.linear_tip(start, goal, seed_q=self.robot.from_eye(ends[0]))
            if line.valid:
                return self._result("ok", "straight line in tip space", "linear_tip", line,
                                    ["linear_tip: ok"], t0, line.q_eye[0], line.q_eye[-1])
            attempts.append("linear_tip: " + line.status)
            if method == "linear_tip":
                return self._result("linear_blocked", line.status, "", None, attempts, t0,
                                    ends[0], ends[1])
        return self._plan_eye(ends[0], ends[1], method, tuple(attempts), t0)

    def tip_to_eye(self, name: str, target: TipTarget, *, seed_q=None):
        """The eye coordinates (5,) (m, rad) of an IK solution for a tip target, and "";
        or None and why IK failed. ``ValueError`` (naming ``name``) for a target that is not
        a TipTarget or lies outside the eye sphere less the retina margin."""
        self._check_tip(name, target)
        sol = self.robot.solve_ik(target.position_in_eye, target.direction_in_eye, seed=seed_q)
        if not sol.converged:
            return None, (f"IK did not reach the {name} ({sol.status}: position error "
                          f"{sol.position_error:.3g} m, direction error "
                          f"{sol.direction_error:.3g} rad)")
        return to_eye_checked(self.checker, f"{name} IK solution", sol.q), ""

    def _check_tip(self, name: str, target) -> None:
        if not isinstance(target, TipTarget):
            raise ValueError(f"{name}: expected a TipTarget (got {target!r})")
        if target.direction_in_eye is None:
            raise ValueError(f"{name}.direction_in_eye: the planner needs a tip direction "
                             f"(got a position-only target {target!r})")
        depth = self.checker.inner_radius - float(np.linalg.norm(target.position_in_eye))
        if depth < 0.0:
            p = np.round(target.position_in_eye, 6).tolist()
            raise ValueError(f"{name}.position_in_eye: {p} m "
                             f"lies {-depth:.3g} m outside the eye's reachable sphere "
                             f"(radius less the retina margin)")

    def linear_tip(self, start: TipTarget, goal: TipTarget, *, seed_q=None) -> MotionResult:
        """The straight line in tip space: positions interpolated linearly, directions along the
        great circle, with nodes no farther apart than ``max_step`` (m) and ``max_step_angle``
        (rad); each node solved by IK from the previous one; the polyline through the solutions
        is then checked at the eye-coordinate resolution. Fails if IK fails at a node or if the
        tip leaves the line by more than ``max_step``."""
        o = self.options
        angle = float(np.arccos(np.clip(np.dot(start.direction_in_eye, goal.direction_in_eye), -1.0, 1.0)))
        dist = float(np.linalg.norm(goal.position_in_eye - start.position_in_eye))
        n = max(int(np.ceil(max(dist / o.max_step, angle / o.max_step_angle) - 1e-9)), 1)
        s = np.linspace(0.0, 1.0, n + 1)
        positions = start.position_in_eye + s[:, None] * (goal.position_in_eye - start.position_in_eye)
        directions = _slerp(start.direction_in_eye, goal.direction_in_eye, s)
        seed = None if seed_q is None else _checks.vector("seed_q", seed_q, 7)
        nodes = []
        for k in range(n + 1):
            sol = self.robot.solve_ik(positions[k], directions[k], seed=seed)
            if not sol.converged:
                return _blocked(self, nodes, f"IK failed at tip-space node {k} of {n} "
                                f"({sol.status})")
            q_eye, err = self.robot.to_eye(sol.q)
            if err > self.checker.options.rcm_tolerance:
                return _blocked(self, nodes, f"IK solution at node {k} misses the trocar by "
                                f"{err:.3g} m")
            nodes.append(q_eye)
            seed = sol.q
        result = self.motion.check_path(np.array(nodes), exact=True)
        tips = self.robot.forward_batch(result.q)[:, :3, 3] - self.robot.eye.centre_in_base
        off = _g.point_segment_distance(tips.T, start.position_in_eye[:, None], goal.position_in_eye[:, None])
        if result.valid and off.max() > o.max_step:
            return _blocked(self, nodes, f"the tip leaves the straight line by {off.max():.3g} m "
                            f"(an IK branch change)", result)
        return result

    # ---- timing -----------------------------------------------------------------------------
    def time(self, result: PlanResult, *, rate: float = 1000.0, ramp_time: float = 0.01,
             limit_fraction: float = 1.0) -> TimedTrajectory:
        """The timed joint trajectory of an ok plan (see :func:`time_path`)."""
        if not result.ok:
            raise ValueError(f"result: no path to time ({result.status})")
        return time_path(self.robot, result.waypoints, rate=rate, ramp_time=ramp_time,
                         limit_fraction=limit_fraction)

    def _result(self, status, message, planner, motion, attempts, t0, a=None, b=None):
        rm = self.roadmap
        used = rm is not None and any(a.startswith(rm.planner + ":") for a in attempts)
        return PlanResult(status, message, planner,
                          motion.waypoints if motion is not None else np.zeros((0, 5)), motion,
                          tuple(attempts), rm.node_count if used else 0,
                          rm.edge_count if used else 0, time.perf_counter() - t0, a, b)


def _slerp(d0, d1, s) -> np.ndarray:
    """Unit directions along the great circle from d0 to d1 (antipodes: through any normal)."""
    omega = float(np.arccos(np.clip(np.dot(d0, d1), -1.0, 1.0)))
    if omega < 1e-9:
        return np.repeat(d0[None], len(s), axis=0)
    if np.pi - omega < 1e-9:
        axis = np.cross(d0, [1.0, 0.0, 0.0] if abs(d0[0]) < 0.9 else [0.0, 1.0, 0.0])
        d1 = np.cross(axis / np.linalg.norm(axis), d0)
        d = np.cos(s * omega)[:, None] * d0 + np.sin(s * omega)[:, None] * d1
        return d / np.linalg.norm(d, axis=1)[:, None]
    w0 = np.sin((1.0 - s) * omega) / np.sin(omega)
    w1 = np.sin(s * omega) / np.sin(omega)
    d = w0[:, None] * d0 + w1[:, None] * d1
    return d / np.linalg.norm(d, axis=1)[:, None]


def _blocked(planner: Planner, nodes, status: str, checked: MotionResult | None = None):
    """A failed tip-space line as a MotionResult (the nodes solved so far)."""
    q_eye = np.array(nodes) if nodes else np.zeros((0, 5))
    if checked is not None:
        return MotionResult(False, checked.q_eye, checked.q, checked.waypoints, checked.report,
                            None, None, [status], checked.max_step, "blocked: " + status)
    report = planner.checker.check_eye(q_eye)
    return MotionResult(False, q_eye, report.q, q_eye, report, None, None, [status], 0.0,
                        "blocked: " + status)
