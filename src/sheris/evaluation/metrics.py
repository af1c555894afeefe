"""Metrics of a trajectory run (an :class:`~sheris.evaluation.runfile.EvaluationRun`, just
simulated or loaded from its file): from its recording, reference and controller log.

Tracking errors compare the recorded tip with the run's reference at the same instant. Distances
are recomputed from the recorded joints with the controller's geometry: the retina, depth of the snake's axis inside the sphere; the lens, the exact
signed distance from the tool's surface to the ellipsoid; the light pipe, the gap between the
surfaces. Lens and light pipe are measured over rigid pieces, not points: the shaft inside the
eye, and each straight piece of the snake between consecutive axis points (the last one the
last link with the tip), so a piece crossing a keep-out between its ends is seen (the lens by
numpy's Newton iteration of ``sheris.control.geometry``, independent of the core's; or, for
reports of whole recordings, ~10^5 segments, by the core's segment distance, pinned to the
numpy one by the tests: ``keepout_series(..., lens="core")``; the light pipe by the planner's
segment distances, ``sheris.geometry.distances``). The fault campaign checks the controller
with the independent numpy measures only. Forces: the
simulation's true ones, and the estimates of ``sheris.force`` from the recorded FBG
wavelengths, averaged over the last 20 samples as an interrogator would.

A *violation* is a recorded sample beyond one of the controller's constraints (RCM tolerance,
retina margin, lens and light-pipe clearances, joint position limits) or a command beyond a
joint speed limit, each by more than :data:`TOLERANCE` (the solver's and the simulation's
numerical noise).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..control.bodies import SNAKE_BASE_FRAME, TOOL_FRAME
from ..control.geometry import lens_signed_distance, segment_lens_clearance_batch
from ..geometry.distances import segment_segment_distance
from .runfile import STATUSES

#: Slack (m, or m/s and rad/s for speeds) before a sample counts as a violation.
TOLERANCE = 1e-9
#: FBG samples averaged (causal moving mean) before the force estimate (20 ms at 1 kHz).
FBG_AVERAGE = 20


@dataclass(frozen=True)
class Series:
    """Per-sample series of a run (N samples at the sensor rate), SI units: t, position_error,
    direction_error (rad), rcm_error, retina (depth, m), lens (exact signed gap, m), light_pipe (gap,
    m), tip_force and sclera_force (true, N), tip_force_estimate and sclera_force_estimate (N,
    NaN where the estimator gives none), tip positions and reference positions (N, 3) in E."""

    t: np.ndarray
    position_error: np.ndarray
    direction_error: np.ndarray
    rcm_error: np.ndarray
    retina: np.ndarray
    lens: np.ndarray
    light_pipe: np.ndarray
    tip_force: np.ndarray
    sclera_force: np.ndarray
    tip_force_estimate: np.ndarray
    sclera_force_estimate: np.ndarray
    tip_in_eye: np.ndarray
    reference_in_eye: np.ndarray


@dataclass(frozen=True)
class Metrics:
    """The summary of a run (SI units): tip position RMS and max error (m), direction RMS and
    max error (rad), max RCM error (m), minimum retina depth, lens and light-pipe gaps (m), max
    tip and sclera forces true and estimated (N), violations (count of samples, per constraint
    and total), controller time per cycle median and p99 (s), cycles per status."""

    name: str
    duration: float
    position_rms: float
    position_max: float
    direction_rms: float
    direction_max: float
    rcm_max: float
    retina_min: float
    lens_min: float
    light_pipe_min: float
    tip_force_max: float
    tip_force_estimate_max: float
    sclera_force_max: float
    sclera_force_estimate_max: float
    violations: dict
    violations_total: int
    controller_median: float
    controller_p99: float
    statuses: dict

    def row(self) -> dict:
        """The summary table's row, in display units (um, mrad, mm, mN, us)."""
        return {
            "trajectory": self.name, "duration [s]": self.duration,
            "tip RMS [um]": self.position_rms * 1e6, "tip max [um]": self.position_max * 1e6,
            "dir RMS [mrad]": self.direction_rms * 1e3, "dir max [mrad]": self.direction_max * 1e3,
            "RCM max [um]": self.rcm_max * 1e6, "retina min [mm]": self.retina_min * 1e3,
            "lens min [mm]": self.lens_min * 1e3, "light pipe min [mm]": self.light_pipe_min * 1e3,
            "tip F max [mN]": self.tip_force_max * 1e3,
            "tip F est max [mN]": self.tip_force_estimate_max * 1e3,
            "sclera F max [mN]": self.sclera_force_max * 1e3,
            "sclera F est max [mN]": self.sclera_force_estimate_max * 1e3,
            "violations": self.violations_total,
            "ctrl median [us]": self.controller_median * 1e6,
            "ctrl p99 [us]": self.controller_p99 * 1e6,
        }


def _geometry(robot, q):
    """Per configuration (N,): link frames, the shaft's part inside the eye (a, b: (N, 3)) and
    the RCM error vectors, vectorised (the same rules as the controller's)."""
    frames = robot.link_frames_batch(q)
    trocar = robot.eye.instrument_trocar_in_base
    o = frames[:, TOOL_FRAME, :3, 3]
    u = frames[:, TOOL_FRAME, :3, 2]
    foot = o + np.einsum("ij,ij->i", trocar - o, u)[:, None] * u
    b = frames[:, SNAKE_BASE_FRAME, :3, 3]
    inserted = np.einsum("ij,ij->i", b - foot, u) > 0.0
    a = np.where(inserted[:, None], foot, b)
    return frames, a, b, foot - trocar


def _pipe_distances(snake, a, b, eye):
    """Axis distances (m) to the light pipe's axis segment of the snake's pieces (N, S - 1)
    and of the shaft segments [a, b] (N,), with the planner's component-first primitives."""
    pa = np.asarray(eye.light_pipe_trocar_in_base, dtype=float).reshape(3, 1, 1)
    pb = np.asarray(eye.light_pipe_tip_in_base, dtype=float).reshape(3, 1, 1)
    chain = np.moveaxis(snake, -1, 0)  # (3, N, S)
    pieces = segment_segment_distance(chain[:, :, :-1], chain[:, :, 1:], pa, pb)
    shaft = segment_segment_distance(a.T[:, :, None], b.T[:, :, None], pa, pb)[:, 0]
    return pieces, shaft


def _lens_bounds(a, b, eye):
    """Lower and upper bounds (..., ) of the smallest signed lens distance over segments [a, b]
    (..., 3), cheap and exact bounds of what ``segment_lens_distance_batch`` computes. With
    rho the ellipsoid's level (|y / axes|; 1 on the surface) and r the distance from the centre:
    ``(rho - 1) a_min <= d <= (rho - 1) a_max`` outside, the other way round inside (the level
    sets are homothetic), and ``r - a_max <= d <= r - a_min`` (the lens lies between its inner
    and outer spheres). The lower bounds take the segment's smallest rho and r, the upper ones
    its end a."""
    axes = np.asarray(eye.lens_semi_axes, dtype=float)
    lo_axis, hi_axis = float(axes.min()), float(axes.max())
    ya, yb = a - eye.lens_centre_in_base, b - eye.lens_centre_in_base

    def nearest(p, q):  # distance from the origin to the segments [p, q]
        d = q - p
        dd = np.einsum("...i,...i->...", d, d)
        t = np.clip(-np.einsum("...i,...i->...", p, d) / np.where(dd > 0.0, dd, 1.0), 0.0, 1.0)
        return np.linalg.norm(p + t[..., None] * d, axis=-1)

    def level(rho, outside_axis, inside_axis):
        return (rho - 1.0) * np.where(rho >= 1.0, outside_axis, inside_axis)

    lower = np.maximum(nearest(ya, yb) - hi_axis, level(nearest(ya / axes, yb / axes), lo_axis,
                                                        hi_axis))
    upper = np.minimum(np.linalg.norm(ya, axis=-1) - lo_axis,
                       level(np.linalg.norm(ya / axes, axis=-1), hi_axis, lo_axis))
    return lower, upper


def min_lens_clearance(a, b, radii, eye) -> np.ndarray:
    """Per sample (N,), the smallest ``segment signed lens distance - radius`` over P parts:
    segments [a, b] (N, P, 3) of radii (P,) (m). The same numbers as computing every part
    exactly and taking the minimum, faster: the exact distance (bisection) is computed only
    for the parts whose lower bound (:func:`_lens_bounds`) can reach the sample's smallest
    upper bound, usually one or two of the P."""
    n, parts = a.shape[:2]
    lower, upper = _lens_bounds(a, b, eye)
    lower, upper = lower - radii, upper - radii
    every = np.arange(n)
    # first the part most likely nearest (the smallest upper bound), exactly; then only the
    # parts whose lower bound comes within its value
    first = np.argmin(upper, axis=1)
    best = _segment_lens_min(a[every, first], b[every, first], eye) - radii[first]
    slack = 1e-9  # the bounds' rounding against the bisection's
    need = lower <= best[:, None] + slack
    need[every, first] = False
    rows, cols = np.nonzero(need)
    if len(rows):
        other = _segment_lens_min(a[rows, cols], b[rows, cols], eye) - radii[cols]
        np.minimum.at(best, rows, other)
    return best


def _segment_lens_min(a, b, eye, rounds: int = 10, tolerance: float = 1e-12) -> np.ndarray:
    """The smallest signed lens distance (M,) over segments [a, b] (M, 3), as
    ``segment_lens_clearance_batch`` (the root of the increasing slope ``n(p(t)) . (b - a)``),
    with regula falsi (Illinois) in place of its bisection: a dozen distance evaluations instead of
    some 56. The slope is monotone, so within the final bracket the distance is off its minimum
    by at most ``max |slope at the ends| * width``; segments where that exceeds ``tolerance``
    (m) go to the bisection."""
    ab = b - a

    def slope(rows, t):
        return np.einsum("ij,ij->i", lens_signed_distance(a[rows] + t[:, None] * ab[rows],
                                                          eye)[1], ab[rows])

    out = np.empty(len(a))
    point = np.einsum("ij,ij->i", ab, ab) <= 1e-30
    out[point] = lens_signed_distance(a[point], eye)[0]  # a point: its distance
    every = np.flatnonzero(~point)
    s0 = np.zeros(len(a))
    s0[every] = slope(every, np.zeros(len(every)))
    t = np.where(point | (s0 >= 0.0), 0.0, 1.0)
    rows = np.flatnonzero(t == 1.0)
    s1 = slope(rows, np.ones(len(rows)))
    inner = rows[s1 > 0.0]
    lo, hi = np.zeros(len(inner)), np.ones(len(inner))
    slo, shi = s0[inner], s1[s1 > 0.0]  # the slopes at the bracket's ends
    flo, fhi = slo.copy(), shi.copy()   # the same, halved when stale (Illinois)
    last = np.zeros(len(inner))
    for _ in range(rounds):
        m = np.clip(hi - fhi * (hi - lo) / (fhi - flo), lo, hi)
        fm = slope(inner, m)
        left = fm < 0.0
        fhi = np.where(left & (last > 0), 0.5 * fhi, fhi)
        flo = np.where(~left & (last < 0), 0.5 * flo, flo)
        lo, flo, slo = np.where(left, m, lo), np.where(left, fm, flo), np.where(left, fm, slo)
        hi, fhi, shi = np.where(left, hi, m), np.where(left, fhi, fm), np.where(left, shi, fm)
        last = np.where(left, 1.0, -1.0)
    t[inner] = 0.5 * (lo + hi)
    out[every] = lens_signed_distance(a[every] + t[every, None] * ab[every], eye)[0]
    loose = inner[np.maximum(-slo, shi) * (hi - lo) > tolerance]
    if len(loose):
        out[loose] = segment_lens_clearance_batch(a[loose], b[loose], eye)
    return out


def core_min_lens_clearance(robot, a, b, radii) -> np.ndarray:
    """:func:`min_lens_clearance` by the C++ core's segment distance (the controller's, safeguarded
    Newton and regula falsi): the same numbers to ~1e-12 m, some 30 times faster."""
    from .. import _core
    from ..control.config import ControllerConfig
    from ..control.constraints import core_params

    model = _core.ControlModel(robot.model, core_params(robot, ControllerConfig()))
    return _core.min_part_lens_clearance(model, np.ascontiguousarray(a, dtype=float),
                                         np.ascontiguousarray(b, dtype=float),
                                         np.ascontiguousarray(radii, dtype=float))


def keepout_series(robot, q, *, lens: str = "numpy") -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(retina, lens, light_pipe)`` (N,) of joint configurations q (N, 7), m: the smallest
    depth of the snake's axis inside the sphere, and the smallest surface gaps to the lens
    (signed) and to the light pipe over the shaft inside the eye and every rigid piece of the
    snake (see the module doc). ``lens="numpy"`` (the default) measures the lens independently
    of the core, as a test of the controller must; ``"core"`` with the core's segment distance
    (reports)."""
    if lens not in ("numpy", "core"):
        raise ValueError(f"lens: expected 'numpy' or 'core' (got {lens!r})")
    eye = robot.eye
    frames, a, b, _ = _geometry(robot, np.atleast_2d(np.asarray(q, dtype=float)))
    snake = frames[:, SNAKE_BASE_FRAME:, :3, 3]  # snake base ... tip
    retina = eye.radius - np.linalg.norm(snake - eye.centre_in_base, axis=-1)
    body = robot.params.snake.radius
    shaft_r = robot.params.tool.shaft_radius
    # the shaft inside the eye and every rigid piece of the snake, each a segment with its radius
    parts_a = np.concatenate((a[:, None], snake[:, :-1]), axis=1)
    parts_b = np.concatenate((b[:, None], snake[:, 1:]), axis=1)
    radii = np.array([shaft_r] + [body] * (snake.shape[1] - 1))
    lens = (min_lens_clearance(parts_a, parts_b, radii, eye) if lens == "numpy"
            else core_min_lens_clearance(robot, parts_a, parts_b, radii))
    pipe_snake, pipe_shaft = _pipe_distances(snake, a, b, eye)
    pipe = np.minimum(pipe_snake.min(axis=1) - body, pipe_shaft - shaft_r) \
        - eye.light_pipe_radius
    return retina.min(axis=1), lens, pipe


def series(robot, run) -> Series:
    """The per-sample series of an :class:`~sheris.evaluation.runfile.EvaluationRun`."""
    from ..force import ForceEstimator

    rec = run.recording
    eye = robot.eye
    tip_in_eye = rec.tip_pose[:, :3, 3] - eye.centre_in_base
    ref_p, ref_d = run.reference_position, run.reference_direction
    pos_err = np.linalg.norm(tip_in_eye - ref_p, axis=1)
    cos = np.clip(np.sum(rec.tip_pose[:, :3, 2] * ref_d, axis=1), -1.0, 1.0)
    dir_err = np.arccos(cos)

    retina, lens, pipe = keepout_series(robot, rec.q, lens="core")

    # an interrogator averages many samples: a moving mean over FBG_AVERAGE samples
    k = min(FBG_AVERAGE, len(rec.t))
    c = np.cumsum(np.vstack((np.zeros((1, 9)), rec.fbg)), axis=0)
    n = np.minimum(np.arange(1, len(rec.t) + 1), k)
    fbg = (c[1:] - c[np.arange(len(rec.t)) + 1 - n]) / n[:, None]
    est = ForceEstimator.from_robot(robot).estimate(fbg, rec.q, n_averaged=k)
    tip_est = np.linalg.norm(est.tip_force_in_tip, axis=1)
    sclera_est = np.linalg.norm(est.sclera_force_in_base, axis=1)
    return Series(rec.t, pos_err, dir_err, rec.rcm_error, retina, lens, pipe,
                  np.linalg.norm(rec.tip_force_in_base, axis=1),
                  np.linalg.norm(rec.sclera_force_in_base, axis=1), tip_est, sclera_est,
                  tip_in_eye, ref_p)


def violations(robot, run, s: Series) -> dict:
    """Samples beyond each constraint (see the module doc)."""
    c = run.config
    rec = run.recording
    eye = robot.eye
    tol = TOLERANCE
    joints = (rec.q < robot.lower - tol) | (rec.q > robot.upper + tol)
    speed = np.abs(run.control.qd) > robot.velocity_limit + tol
    return {
        "rcm": int(np.sum(s.rcm_error > c.rcm_tolerance + tol)),
        "retina": int(np.sum(s.retina < eye.retina_margin - tol)),
        "lens": int(np.sum(s.lens < c.lens_clearance - tol)),
        "light_pipe": int(np.sum(s.light_pipe < c.light_pipe_clearance - tol)),
        "joint_limits": int(np.sum(joints.any(axis=1))),
        "joint_speed": int(np.sum(speed.any(axis=1))),
    }


def _nanmax(a) -> float:
    a = np.asarray(a, dtype=float)
    return float(np.nanmax(a)) if np.any(np.isfinite(a)) else float("nan")


def summarise(robot, run, s: Series | None = None) -> Metrics:
    """The :class:`Metrics` of a run (its series computed if not given)."""
    s = series(robot, run) if s is None else s
    v = violations(robot, run, s)
    ctrl = run.control
    statuses = {k: int(np.sum(ctrl.status == k)) for k in STATUSES}
    return Metrics(
        name=run.trajectory.name, duration=float(s.t[-1] - s.t[0]),
        position_rms=float(np.sqrt(np.mean(s.position_error ** 2))),
        position_max=float(s.position_error.max()),
        direction_rms=float(np.sqrt(np.mean(s.direction_error ** 2))),
        direction_max=float(s.direction_error.max()),
        rcm_max=float(s.rcm_error.max()), retina_min=float(s.retina.min()),
        lens_min=float(s.lens.min()), light_pipe_min=float(s.light_pipe.min()),
        tip_force_max=float(s.tip_force.max()), tip_force_estimate_max=_nanmax(s.tip_force_estimate),
        sclera_force_max=float(s.sclera_force.max()),
        sclera_force_estimate_max=_nanmax(s.sclera_force_estimate),
        violations=v, violations_total=int(sum(v.values())),
        controller_median=float(np.median(ctrl.seconds)),
        controller_p99=float(np.percentile(ctrl.seconds, 99)), statuses=statuses)
