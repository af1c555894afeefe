"""The validity of configurations inside the eye (the seed's ValidQ), batched.

A configuration is valid when every check passes:

``joint_limits``  each joint within its limits (margin per joint, m or rad);
``rcm``           the shaft line passes within ``rcm_tolerance`` of the instrument trocar (m);
``insertion``     the trocar lies on the rigid shaft, ``0 <= dist <= tool.shaft_length`` (m): the
                  snake cannot bend inside the trocar, nor the tool mount enter the eye;
``retina``        the tip lies ``retina_margin`` inside the eye sphere (m);
``lens``          shaft and snake capsules clear the lens ellipsoid by ``lens_margin`` (m);
``light_pipe``    shaft and snake capsules clear the light pipe's capsule by ``light_pipe_margin``;
``line_of_sight`` the light pipe's line of sight to the tip, less its last ``sight_exclusion``,
                  clears the shaft and snake capsules by ``sight_margin`` (m).

The instrument is the part of the shaft inside the eye (from the trocar's foot on the shaft to the
snake base, radius ``tool.shaft_radius``) and the snake links, capsules between successive frames
of ``Robot.link_frames_batch`` from the snake base to the tip (radius ``snake.radius``). Each
check reports a signed margin (>= 0 passes): the clearance less its requirement, in m (joint
limits: per joint). Lens margins are lower bounds (exact within ``refine_band`` of failing).
See ``docs/planning.md`` for the geometry.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType

import numpy as np

from ..kinematics import checks as _checks
from ..geometry import distances as _g
from .options import ValidityOptions

CHECKS = ("joint_limits", "rcm", "insertion", "retina", "lens", "light_pipe", "line_of_sight")

_SNAKE_FIRST = 6  # index of "snake_base" in Robot.frame_names; the tip is the last frame
_CHUNK = 2048     # configurations per pass: keeps the frame arrays in cache


@dataclass(frozen=True)
class CheckResult:
    """One check over a batch of N configurations.

    Attributes:
        name: the check's name (see ``CHECKS``).
        ok: (N,) bool, whether it passes.
        margin: (N,) signed margin, m (``joint_limits``: (N, 7), m or rad per joint).
        worst: (N,) index into ``parts`` of the element with the smallest margin.
        parts: names of the elements (joints, or ``shaft`` and the snake links).
        units: the unit of each part's margin ("m", or "rad" for revolute joints).
    """

    name: str
    ok: np.ndarray
    margin: np.ndarray
    worst: np.ndarray
    parts: tuple[str, ...]
    units: tuple[str, ...]

    def worst_margin(self) -> np.ndarray:
        """(N,) the smallest margin of each configuration (joint limits: in that joint's unit)."""
        if self.margin.ndim == 1:
            return self.margin
        return np.take_along_axis(self.margin, self.worst[:, None], axis=1)[:, 0]


@dataclass(frozen=True)
class ValidityReport:
    """The checks of N configurations: ``valid`` (N,), ``checks`` by name, the robot joints q
    (N, 7) and eye coordinates ``q_eye`` (N, 5) they were evaluated at."""

    q: np.ndarray
    q_eye: np.ndarray
    checks: Mapping[str, CheckResult]
    valid: np.ndarray

    def __len__(self) -> int:
        return len(self.valid)

    def failed(self, i: int) -> tuple[str, ...]:
        """Names of the checks configuration i fails."""
        return tuple(name for name, c in self.checks.items() if not c.ok[i])

    def reasons(self, i: int) -> list[str]:
        """One readable line per failed check of configuration i, with the shortfall."""
        out = []
        for name in self.failed(i):
            c = self.checks[name]
            w = int(c.worst[i])
            m = float(c.worst_margin()[i])
            out.append(f"{name}: {c.parts[w]} short by {-m:.3g} {c.units[w]}")
        return out

    def first_invalid(self) -> int | None:
        """Index of the first invalid configuration, or None."""
        bad = np.flatnonzero(~self.valid)
        return int(bad[0]) if len(bad) else None

    def min_margins(self) -> dict[str, float]:
        """Per geometric check, the smallest margin over the batch (m)."""
        return {name: float(c.margin.min()) for name, c in self.checks.items()
                if name != "joint_limits"}


def part_in_words(part: str) -> str:
    """An instrument part of the checks (``shaft``, ``snake``, ``<frame>-><frame>``) in words:
    ``snake_yaw_09a->snake_pitch_10a`` is the snake's link between rolling joints 9 and 10."""
    if part in ("shaft", "snake", "tip"):
        return f"the {'snake' if part == 'snake' else part}"
    if "->" not in part:
        return part
    ends = []
    for frame in part.split("->"):
        ends.append("its base" if frame == "snake_base" else "the tip" if frame == "tip" else
                    int(frame.rsplit("_", 1)[1][:-1]))
    if all(isinstance(e, int) for e in ends):
        return f"the snake's link between rolling joints {ends[0]} and {ends[1]}"
    return "the snake's link between " + " and ".join(
        e if isinstance(e, str) else f"rolling joint {e}" for e in ends)


def _skipped_frame_bound(p) -> float:
    """Largest distance (m) from a rolling joint's middle virtual frame to the chord joining the
    frames either side of it, at the snake's largest bend per joint: the instrument is modelled
    with one capsule per rolling joint, its radius grown by this (a few micrometres)."""
    theta = max(abs(p.snake.yaw.lower), abs(p.snake.yaw.upper), abs(p.snake.pitch.lower),
                abs(p.snake.pitch.upper)) / (p.snake.joint_count / 2)
    two_r = 2.0 * p.snake.rolling_radius
    worst = 0.0
    for length in (p.snake.link_length, p.snake.link_length + p.snake.tip_length):
        chord = np.sqrt(two_r**2 + length**2 + 2.0 * two_r * length * np.cos(theta / 2))
        worst = max(worst, two_r * length * np.sin(theta / 2) / chord)
    return float(worst)


class ValidityChecker:
    """Checks configurations of a robot in its eye. Immutable; build once, call often.

    The instrument is modelled as capsules: the shaft inside the eye, then one capsule per
    rolling joint of the snake (from one joint's first virtual frame to the next one's, the last
    to the tip), their radius grown by the bend of the skipped middle frame
    (``snake_inflation``, a few micrometres) so that they contain the capsules between all
    successive frames of ``Robot.link_frames_batch``.
    """

    def __init__(self, robot, options: ValidityOptions | None = None):
        self.robot = robot
        self.options = options = ValidityOptions() if options is None else options
        if not isinstance(options, ValidityOptions):
            raise ValueError(f"options: expected ValidityOptions (got {options!r})")
        eye = robot.eye
        p = robot.params
        names = robot.frame_names
        joints = p.snake.joint_count
        if (names[_SNAKE_FIRST] != "snake_base" or names[-1] != "tip"
                or len(names) != _SNAKE_FIRST + 2 * joints + 2):
            raise ValueError("robot: unexpected frame layout for the planner")
        # snake_base (= joint 1's first frame), the first frame of joints 2..n, the tip.
        self._points = np.array([_SNAKE_FIRST] + [_SNAKE_FIRST + 1 + 2 * k for k in range(1, joints)]
                                + [len(names) - 1])
        point_names = [names[i] for i in self._points]
        self.parts = ("shaft",) + tuple(f"{a}->{b}" for a, b in zip(point_names, point_names[1:])) \
            + ("snake",)
        self.snake_inflation = _skipped_frame_bound(p)
        links = len(self._points) - 1
        self.radii = np.array([p.tool.shaft_radius] + [p.snake.radius + self.snake_inflation] * links)
        # A ball about the middle point holding every snake capsule (chords <= arc lengths).
        self._middle = len(self._points) // 2
        pitch = 2.0 * p.snake.rolling_radius + p.snake.link_length
        arc_to_base = self._middle * pitch
        arc_to_tip = (links - self._middle) * pitch + p.snake.tip_length
        self.snake_ball_radius = max(arc_to_base, arc_to_tip) + self.radii[1]
        self.centre = eye.centre_in_base
        self.centre_radius = eye.radius
        self.inner_radius = eye.radius - (eye.retina_margin if options.retina_margin is None
                                          else options.retina_margin)
        self.lens_centre = eye.lens_centre_in_base
        self.lens_axes = eye.lens_semi_axes
        self.pipe_a = eye.light_pipe_trocar_in_base
        self.pipe_b = eye.light_pipe_tip_in_base
        self.pipe_radius = eye.light_pipe_radius
        self.shaft_length = p.tool.shaft_length
        self.lower = robot.lower - options.joint_tolerance
        self.upper = robot.upper + options.joint_tolerance
        self._joint_units = tuple("m" if j.type == "prismatic" else "rad" for j in p.joints) \
            + ("rad", "rad")
        # Component-first copies (3, 1, 1) for the batched geometry.
        self._centre = _g.column(self.centre)[:, :, 0]
        self._lens_centre = _g.column(self.lens_centre)
        self._lens_axes = _g.column(self.lens_axes)
        self._pipe_a = _g.column(self.pipe_a)
        self._pipe_d = _g.column(self.pipe_b - self.pipe_a)
        self._pipe_e = float(np.dot(self.pipe_b - self.pipe_a, self.pipe_b - self.pipe_a))
        self._pipe_tip = _g.column(self.pipe_b)
        # An ellipsoid holding the lens grown by the clearance R of each capsule: semi-axes
        # b_i^2 = a_i^2 + 2 R l_i + R^2 give support h_E'(u)^2 = h_E(u)^2 + 2 R sum l_i u_i^2
        # + R^2 >= (h_E(u) + R)^2 when sum l_i u_i^2 >= h_E(u) = sqrt(sum a_i^2 u_i^2): true for
        # l_i = (a_max^2 + a_i^2) / (2 a_max), the tangent of that concave function at the
        # largest axis (docs/planning.md).
        need = self.radii + options.lens_margin
        a = self.lens_axes[:, None]
        lever = (a.max() ** 2 + a * a) / (2.0 * a.max())
        self._lens_grown = np.sqrt(a * a + 2.0 * need * lever + need * need)  # (3, parts-1)

    # ---- public API ----------------------------------------------------------------------
    def check_q(self, q, *, exact: bool = False) -> ValidityReport:
        """Validity of robot joint configurations q (N, 7) (m, rad). ``exact`` computes every
        lens margin exactly (else only those within ``refine_band`` of failing)."""
        q = _checks.batch("q", q, 7)
        q_eye, rcm = self._to_eye(q)
        return self._report(q, q_eye, rcm, exact)

    def check_eye(self, q_eye, *, exact: bool = False) -> ValidityReport:
        """Validity of eye-coordinate configurations (N, 5) (m, rad); the RCM holds by
        construction, and is checked all the same."""
        q_eye = _checks.batch("q_eye", q_eye, 5)
        q = self._from_eye(q_eye)
        _, rcm = self._to_eye(q)
        return self._report(q, q_eye, rcm, exact)

    def valid_eye(self, q_eye) -> np.ndarray:
        """(N,) bool, the verdict of :meth:`check_eye` alone, faster: the RCM is taken to hold
        (it does by construction), and the geometric checks run only on configurations within
        the joint limits and the insertion range."""
        q_eye = _checks.batch("q_eye", q_eye, 5)
        q = self._from_eye(q_eye)
        ok = np.all(q >= self.lower, axis=1) & np.all(q <= self.upper, axis=1) \
            & (q_eye[:, 0] >= 0.0) & (q_eye[:, 0] <= self.shaft_length)
        idx = np.flatnonzero(ok)
        for lo in range(0, len(idx), _CHUNK):
            part = idx[lo:lo + _CHUNK]
            m, _ = self._geometry(q[part], q_eye[part, 0], 0.0, verdict=True)
            ok[part] = np.all(m >= 0.0, axis=0)
        return ok

    def explain(self, report: ValidityReport, i: int) -> list[str]:
        """Why configuration i of ``report`` is not valid, one sentence per failed check, in
        words a user can act on: which part, by how much (mm), what the rule is, what to try."""
        o = self.options
        out = []
        for name in report.failed(i):
            c = report.checks[name]
            w = int(c.worst[i])
            short = -float(c.worst_margin()[i])
            part = part_in_words(c.parts[w])
            mm = f"{short * 1e3:.3g} mm"
            if name == "joint_limits":
                amount = mm if c.units[w] == "m" else f"{np.degrees(short):.3g}°"
                out.append(f"joint {c.parts[w]} would pass its limit by {amount}: the robot "
                           "cannot take this pose; try a target nearer the middle of the eye")
            elif name == "rcm":
                out.append(f"the shaft would miss the trocar by {mm} more than the "
                           f"{o.rcm_tolerance * 1e3:.3g} mm allowed")
            elif name == "insertion":
                out.append(f"the shaft's insertion is {mm} outside its range (0 to "
                           f"{self.shaft_length * 1e3:.3g} mm): the snake would bend inside the "
                           "trocar, or the tool mount enter the eye; try a deeper or shallower "
                           "target")
            elif name == "retina":
                out.append(f"the tip would come {mm} too close to the retina (it keeps "
                           f"{(self.centre_radius - self.inner_radius) * 1e3:.3g} mm inside the "
                           "eye sphere); try a target farther from the retina")
            elif name == "lens":
                out.append(f"{part} would come {mm} too close to the lens (the instrument keeps "
                           f"{o.lens_margin * 1e3:.3g} mm from it); try a target or a tip "
                           "direction that keeps the instrument off the lens")
            elif name == "light_pipe":
                out.append(f"{part} would come {mm} too close to the light pipe (the "
                           f"instrument keeps {o.light_pipe_margin * 1e3:.3g} mm from it); try "
                           "a target farther from the light pipe")
            elif name == "line_of_sight":
                gap = (o.sight_margin - short) * 1e3
                out.append(f"{part} would shade the tip from the light pipe: the straight line "
                           f"from the light pipe's end to the tool tip passes {gap:.3g} mm from "
                           f"the instrument's surface, {o.sight_margin * 1e3:.3g} mm required "
                           f"({mm} short; the line's last {o.sight_exclusion * 1e3:.3g} mm, next to "
                           "the tip, are not checked). The light comes from behind the tool: try a tip "
                           "direction turned toward the light pipe, or a target on its side; or "
                           "lower ValidityOptions.sight_margin if that shade is acceptable")
            else:
                out.append(report.reasons(i)[report.failed(i).index(name)])
        return out

    # ---- evaluation -----------------------------------------------------------------------
    def _from_eye(self, q_eye):
        return self.robot.from_eye_batch(q_eye) if len(q_eye) else np.zeros((0, 7))

    def _to_eye(self, q):
        if not len(q):
            return np.zeros((0, 5)), np.zeros(0)
        return self.robot.to_eye_batch(q)

    def _report(self, q, q_eye, rcm, exact: bool) -> ValidityReport:
        n = len(q)
        o = self.options
        joint_margin = np.minimum(q - self.lower, self.upper - q)
        span = self.upper - self.lower
        insertion = np.minimum(q_eye[:, 0], self.shaft_length - q_eye[:, 0])
        geo = np.empty((4, n))
        worst = np.zeros((4, n), dtype=np.int64)
        for lo in range(0, n, _CHUNK):
            hi = min(lo + _CHUNK, n)
            m, w = self._geometry(q[lo:hi], q_eye[lo:hi, 0],
                                  np.inf if exact else o.refine_band)
            geo[:, lo:hi] = m
            worst[:, lo:hi] = w
        zeros = np.zeros(n, dtype=np.int64)
        metres = ("m",) * len(self.parts)
        results = {
            "joint_limits": CheckResult("joint_limits", np.all(joint_margin >= 0.0, axis=1),
                                        joint_margin, np.argmin(joint_margin / span, axis=1),
                                        self.robot.joint_names, self._joint_units),
            "rcm": CheckResult("rcm", rcm <= o.rcm_tolerance, o.rcm_tolerance - rcm, zeros,
                               ("shaft line",), ("m",)),
            "insertion": CheckResult("insertion", insertion >= 0.0, insertion, zeros,
                                     ("shaft",), ("m",)),
            "retina": CheckResult("retina", geo[0] >= 0.0, geo[0], zeros, ("tip",), ("m",)),
        }
        for k, name in enumerate(("lens", "light_pipe", "line_of_sight"), start=1):
            results[name] = CheckResult(name, geo[k] >= 0.0, geo[k], worst[k], self.parts, metres)
        valid = np.ones(n, dtype=bool)
        for c in results.values():
            valid &= c.ok
        return ValidityReport(q, q_eye, MappingProxyType(results), valid)

    def _geometry(self, q, dist, band: float, verdict: bool = False):
        """Margins (4, n) of retina, lens, light pipe, line of sight, and the worst parts;
        lens and light-pipe margins below ``band`` are exact, larger ones lower bounds.
        ``verdict``: only the signs matter (band 0, no worst parts)."""
        o = self.options
        n = len(q)
        frames = self.robot.link_frames_batch(q)
        # Component-first points (3, n, P): snake base, the joints' first frames, the tip.
        pts = np.ascontiguousarray(frames[:, self._points, :3, 3].transpose(2, 1, 0))
        axis = frames[:, _SNAKE_FIRST - 1, :3, 2].T                    # shaft direction (3, n)
        base, tip = pts[:, :, 0], pts[:, :, -1]
        entry = base - np.maximum(dist, 0.0) * axis                    # the shaft at the trocar
        seg_a = np.concatenate((entry[:, :, None], pts[:, :, :-1]), axis=2)  # shaft, links
        seg_d = np.concatenate(((base - entry)[:, :, None], np.diff(pts, axis=2)), axis=2)
        seg_aa = _g.dot(seg_d, seg_d)
        middle = pts[:, :, self._middle]
        ball = len(self.parts) - 1  # the "snake" part: margins bounded through the ball
        retina = self.inner_radius - _g.norm(tip - self._centre)

        # Lens: the shaft always; the links where the snake's ball comes near the lens.
        need = self.radii + o.lens_margin
        lens = np.full((n, len(self.parts)), np.inf)
        lc, la = self._lens_centre, self._lens_axes
        lens[:, 0] = _g.ellipsoid_clearance_cheap(entry, base, lc[:, :, 0], la[:, :, 0]) - need[0]
        lens[:, ball] = _g.ellipsoid_clearance_cheap(middle, middle, lc[:, :, 0], la[:, :, 0]) \
            - (self.snake_ball_radius + o.lens_margin)
        close = np.flatnonzero(lens[:, ball] < band)
        if len(close):
            lens[close, ball] = np.inf
            lens[close, 1:ball] = _g.ellipsoid_clearance_cheap(
                pts[:, close, :-1], pts[:, close, 1:], lc, la) - need[1:]
        rows, cols = np.nonzero(lens[:, :ball] < band)
        if verdict and len(rows):
            # Verdict only: an ellipsoid holding the lens grown by the clearance, tight across
            # the lens' equator, clears most of what the cheap bound cannot.
            grown = self._lens_grown[:, cols]
            _, rho = _g.ellipsoid_level_on_segment(
                (seg_a[:, rows, cols] - lc[:, :, 0]) / grown,
                (seg_a[:, rows, cols] + seg_d[:, rows, cols] - lc[:, :, 0]) / grown)
            lens[rows[rho > 1.0], cols[rho > 1.0]] = 0.0
            rows, cols = rows[rho <= 1.0], cols[rho <= 1.0]
        if len(rows):
            lens[rows, cols] = _g.segment_ellipsoid_clearance(
                seg_a[:, rows, cols], seg_a[:, rows, cols] + seg_d[:, rows, cols],
                lc[:, :, 0], la[:, :, 0]) - need[cols]

        # Light pipe: likewise, capsule against capsule.
        need = self.radii + self.pipe_radius + o.light_pipe_margin
        pipe = np.full((n, len(self.parts)), np.inf)
        pa, pd, pe = self._pipe_a, self._pipe_d, self._pipe_e
        pipe[:, 0] = _g.segment_segment_from(entry, seg_d[:, :, 0], seg_aa[:, 0], pa[:, :, 0],
                                             pd[:, :, 0], pe) - need[0]
        pipe[:, ball] = _g.point_segment_distance(middle, pa[:, :, 0], pa[:, :, 0] + pd[:, :, 0]) \
            - (self.snake_ball_radius + self.pipe_radius + o.light_pipe_margin)
        close = np.flatnonzero(pipe[:, ball] < band)
        if len(close):
            pipe[close, ball] = np.inf
            pipe[close, 1:ball] = _g.segment_segment_from(
                seg_a[:, close, 1:], seg_d[:, close, 1:], seg_aa[close, 1:], pa, pd, pe) - need[1:]

        # Line of sight from the light pipe's tip to the tool tip, less the part next to it.
        ray = tip - self._pipe_tip[:, :, 0]
        ray_len = _g.norm(ray)
        keep = np.maximum(ray_len - o.sight_exclusion, 0.0) / np.maximum(ray_len, 1e-12)
        sight_d = (keep * ray)[:, :, None]
        sight = np.full((n, len(self.parts)), np.inf)
        sight[:, :ball] = _g.segment_segment_from(seg_a, seg_d, seg_aa, self._pipe_tip, sight_d,
                                                  _g.dot(sight_d, sight_d)) \
            - (self.radii + o.sight_margin)

        margins = np.empty((4, n))
        margins[0] = retina
        if verdict:  # the smallest margins, not which part
            for k, m in enumerate((lens, pipe, sight), start=1):
                margins[k] = m.min(axis=1)
            return margins, None
        worst = np.zeros((4, n), dtype=np.int64)
        for k, m in enumerate((lens, pipe, sight), start=1):
            w = np.argmin(m, axis=1)
            worst[k] = w
            margins[k] = np.take_along_axis(m, w[:, None], axis=1)[:, 0]
        return margins, worst
