"""Lens and light-pipe clearances over the tool's rigid pieces, not its points (issue 9, 3).

The snake is a chain of straight rigid pieces between consecutive axis points (the last one
the last link with the tip, 0.65 mm). A piece can pass a keep-out between its ends, so the
controller's rows, its clearances and the evaluation's metrics take each piece's minimum.
Checked here against a brute-force oracle (dense sampling along every piece, numpy geometry),
with finite differences of the rows, and in closed loop (the controller on a kinematic plant
and on the simulation, driven into the light pipe and the lens) with no sample inside a
clearance by the dense oracle.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from sheris import _core
from sheris.control import Controller, ControllerConfig, TipTarget
from sheris.control import geometry as g
from sheris.control.bodies import SNAKE_BASE_FRAME, TOOL_FRAME
from sheris.evaluation import run_trajectory, summarise
from sheris.evaluation.metrics import TOLERANCE, keepout_series
from sheris.trajectories import Path, TimingLimits, Trajectory, line, time_parameterise

from .plant import KinematicPlant, aimed, tip_in_eye

LAST_PIECE = 0.65e-3  # m, the last link with the tip
PIPE_AT = 0.95  # where along the light pipe (trocar 0, tip 1) the tool crosses it
CONFIG = ControllerConfig()


# ---- the brute-force oracle --------------------------------------------------------------------
def _sample(a, b, n):
    """n points along each segment [a, b] (M, 3): (M, n, 3)."""
    s = np.linspace(0.0, 1.0, n)
    return a[:, None, :] + s[None, :, None] * (b - a)[:, None, :]


def _shaft(robot, frames):
    """The shaft inside the eye as the controller defines it: from the shaft line's point
    nearest the trocar to the snake base (one point before the snake base passes it)."""
    o, u = frames[TOOL_FRAME, :3, 3], frames[TOOL_FRAME, :3, 2]
    foot = o + float((robot.eye.instrument_trocar_in_base - o) @ u) * u
    b = frames[SNAKE_BASE_FRAME, :3, 3]
    return (foot if float((b - foot) @ u) > 0.0 else b), b


def dense_pieces(robot, q, n=2001):
    """``(lens (P,), pipe (P,))``: each snake piece's smallest lens distance (signed) and
    distance to the light pipe's axis (m), the minimum over n samples along it."""
    eye = robot.eye
    snake = robot.link_frames(q)[SNAKE_BASE_FRAME:, :3, 3]
    pts = _sample(snake[:-1], snake[1:], n)
    flat = pts.reshape(-1, 3)
    lens = g.lens_signed_distance(flat, eye)[0].reshape(len(pts), n).min(axis=1)
    pipe = g.point_segment(flat, eye.light_pipe_trocar_in_base,
                           eye.light_pipe_tip_in_base)[0].reshape(len(pts), n).min(axis=1)
    return lens, pipe


def dense_clearances(robot, states, n=101):
    """``(lens (N,), light_pipe (N,))`` surface gaps (m) of configurations (N, 7) by brute
    force: every rigid piece (the shaft inside the eye, each snake piece) sampled at n points,
    then the two intervals about its best sample sampled again at n points. A piece whose
    lower bound (the distance is 1-Lipschitz along it: its minimum is at least the ends' mean
    less half its length) is above the state's nearest end cannot hold the minimum and is
    skipped. The result is never below the true minimum, and above it
    by at most half the second sampling's spacing where the distance has a slope (65 nm on a
    0.65 mm piece), by its square over the curvature radius (< 1e-11 m) at a smooth minimum."""
    eye, p = robot.eye, robot.params
    states = np.atleast_2d(states)
    frames = robot.link_frames_batch(states)
    pa, pb = eye.light_pipe_trocar_in_base, eye.light_pipe_tip_in_base
    starts, ends = [], []
    for f in frames:
        a, b = _shaft(robot, f)
        snake = f[SNAKE_BASE_FRAME:, :3, 3]
        starts.append(np.vstack((a, snake[:-1])))
        ends.append(np.vstack((b, snake[1:])))
    starts, ends = np.array(starts), np.array(ends)  # (N, M, 3)
    N, M = starts.shape[:2]
    radius = np.r_[p.tool.shaft_radius, np.full(M - 1, p.snake.radius)]
    length = np.linalg.norm(ends - starts, axis=2)

    def measure(kind, pts):
        flat = pts.reshape(-1, 3)
        if kind == 0:
            return g.lens_signed_distance(flat, eye)[0].reshape(pts.shape[:-1])
        return g.point_segment(flat, pa, pb)[0].reshape(pts.shape[:-1])

    out = []
    for kind, extra in ((0, 0.0), (1, eye.light_pipe_radius)):
        d_a, d_b = measure(kind, starts), measure(kind, ends)  # (N, M)
        at_ends = np.minimum(d_a, d_b) - radius
        bound = 0.5 * (d_a + d_b - length) - radius
        keep = bound <= at_ends.min(axis=1, keepdims=True)
        a, b = starts[keep], ends[keep]  # (K, 3)
        d = measure(kind, _sample(a, b, n))
        j = np.argmin(d, axis=1)
        s0 = (np.maximum(j - 1, 0) / (n - 1))[:, None]
        s1 = (np.minimum(j + 1, n - 1) / (n - 1))[:, None]
        fine = measure(kind, _sample(a + s0 * (b - a), a + s1 * (b - a), n))
        gap = np.full((N, M), np.inf)
        gap[keep] = np.minimum(d.min(axis=1), fine.min(axis=1)) - radius[np.nonzero(keep)[1]]
        out.append(gap.min(axis=1) - extra)
    return tuple(out)


# ---- adversarial configurations ----------------------------------------------------------------
def last_piece_across_the_light_pipe(robot, gap=0.28e-3):
    """Joints with the straight tool aimed so that its last piece (last link with the tip)
    passes the light pipe with a surface gap ``gap`` (m) at its middle, the common
    perpendicular of the two axes; both of its ends farther."""
    eye = robot.eye
    pa, pb = eye.light_pipe_trocar_in_base, eye.light_pipe_tip_in_base
    x = pa + PIPE_AT * (pb - pa)
    offset = gap + robot.params.snake.radius + eye.light_pipe_radius
    u = x - eye.instrument_trocar_in_base
    n = np.cross(pb - pa, u)  # the side away from the lens
    n /= np.linalg.norm(n)
    return aimed(robot, eye.to_eye(x + offset * n), dist_extra=-0.5 * LAST_PIECE)


def last_piece_across_the_lens(robot, gap=0.29e-3):
    """Joints with the straight tool aimed so that its line grazes the lens, the grazing point
    (surface gap ``gap``, m) in the middle of the last piece."""
    eye = robot.eye
    trocar = eye.instrument_trocar_in_base
    below = eye.lens_centre_in_base - np.array([0.0, 0.0, eye.lens_semi_axes[2]])
    want = gap + robot.params.snake.radius

    core = _controller(robot).constraints.core

    def graze(depth):  # the line from the trocar toward a point `depth` below the lens
        far = trocar + 3.0 * (below - np.array([0.0, 0.0, depth]) - trocar)
        d, _, point, _ = _core.control_segment_lens_distance(core, trocar, far)
        return d, np.array(point)

    lo, hi = 0.0, 5e-3  # the grazing distance grows with the depth: bisect for `want`
    assert graze(lo)[0] < want < graze(hi)[0]
    for _ in range(40):  # to ~5 pm of depth
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if graze(mid)[0] < want else (lo, mid)
    return aimed(robot, eye.to_eye(graze(hi)[1]), dist_extra=-0.5 * LAST_PIECE)


def point_gaps(robot, q):
    """The old measure (snake axis points only, and the shaft): ``(lens, light_pipe)`` (m)."""
    eye, p = robot.eye, robot.params
    frames = robot.link_frames(q)
    snake = frames[SNAKE_BASE_FRAME:, :3, 3]
    a, b = _shaft(robot, frames)
    pa, pb = eye.light_pipe_trocar_in_base, eye.light_pipe_tip_in_base
    lens = min(float(g.lens_signed_distance(snake, eye)[0].min()) - p.snake.radius,
               float(g.segment_lens_clearance_batch(a[None], b[None], eye)[0])
               - p.tool.shaft_radius)
    pipe = min(float(g.point_segment(snake, pa, pb)[0].min()) - p.snake.radius,
               float(g.segment_segment_batch(a[None], b[None], pa, pb)[0])
               - p.tool.shaft_radius) - eye.light_pipe_radius
    return lens, pipe


_CONTROLLERS = {}


def _controller(robot):
    """One controller per robot for the tests here (immutable; each test its own data)."""
    if id(robot) not in _CONTROLLERS:
        _CONTROLLERS[id(robot)] = Controller(robot, CONFIG)
    return _CONTROLLERS[id(robot)]


def _build(robot, q):
    controller = _controller(robot)
    data = controller.new_data()
    status, clear, _, _ = controller.build(data, q, TipTarget.make(np.zeros(3)))
    assert status == 0
    return clear, np.array(data.workspace.A), np.array(data.workspace.b)


@pytest.mark.parametrize("kind", ["light_pipe", "lens"])
def test_a_last_piece_crossing_a_keepout_between_its_ends_is_measured(robot, kind):
    make = last_piece_across_the_light_pipe if kind == "light_pipe" else \
        last_piece_across_the_lens
    q = make(robot)
    clearance = getattr(CONFIG, f"{kind}_clearance")
    col = 0 if kind == "lens" else 1
    truth = float(dense_clearances(robot, q[None])[col][0])
    lens_p, pipe_p = dense_pieces(robot, q)
    pieces = lens_p if kind == "lens" else pipe_p
    # the construction: the minimum lies inside the last piece, and the points alone miss it
    assert int(np.argmin(pieces)) == len(pieces) - 1
    assert truth < clearance - 5e-6
    assert point_gaps(robot, q)[col] > clearance
    # the controller's clearance, its rows and the evaluation all see the piece's minimum
    clear, A, b = _build(robot, q)
    assert getattr(clear, kind) == pytest.approx(truth, abs=1e-9)
    rows = slice(11, 14) if kind == "lens" else slice(15, 18)
    eta = getattr(CONFIG, f"{kind}_eta")
    safe = clearance + robot.params.snake.radius + \
        (robot.eye.light_pipe_radius if kind == "light_pipe" else 0.0)
    assert np.min(b[rows]) == pytest.approx(eta * (truth + robot.params.snake.radius
                                                    + (robot.eye.light_pipe_radius
                                                       if kind == "light_pipe" else 0.0)
                                                    - safe) - eta * 1e-6, abs=1e-8)
    assert np.min(b[rows]) < 0.0  # the row demands a recovery
    metric = keepout_series(robot, q[None])[1 if kind == "lens" else 2][0]
    assert metric == pytest.approx(truth, abs=1e-9)
    assert metric < clearance - TOLERANCE  # counted as a violation


# ---- segment distances against the brute force --------------------------------------------------
@st.composite
def configurations(draw):
    """Joints aimed at points of the eye's front half (near the lens and the light pipe), the
    tip short of or past the aim point, the snake bent at random."""
    point = np.array([draw(st.floats(-6e-3, 6e-3)), draw(st.floats(-6e-3, 6e-3)),
                      draw(st.floats(-2e-3, 6e-3))])
    extra = draw(st.floats(-1e-3, 2e-3))
    bend = np.array([draw(st.floats(-1.4, 1.4)), draw(st.floats(-1.4, 1.4))])
    return point, extra, bend


@settings(max_examples=20, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(configurations())
def test_piece_distances_equal_the_dense_minimum(robot, case):
    point, extra, bend = case
    q = aimed(robot, point, dist_extra=extra)
    q[5:] = bend
    controller = _controller(robot)
    core = controller.constraints.core
    frames = robot.link_frames(q)
    dist, s, at, grad = _core.control_piece_distances(core, np.ascontiguousarray(frames))
    snake = frames[SNAKE_BASE_FRAME:, :3, 3]
    length = np.linalg.norm(np.diff(snake, axis=0), axis=1)
    n = 1001
    dense = np.stack(dense_pieces(robot, q, n))
    # a minimum: never above any sample, and below the samples by at most half their spacing
    assert np.all(dist <= dense + 1e-12)
    assert np.all(dist >= dense - 0.5 * length / (n - 1) - 1e-12)
    # the point is on the piece at s, and the distance is attained there with its gradient
    assert np.all((s >= 0.0) & (s <= 1.0))
    expected = snake[:-1] + s[..., None] * (snake[1:] - snake[:-1])
    assert np.allclose(at, expected, rtol=0, atol=1e-15)
    lens_at, normal_at = g.lens_signed_distance(at[0], robot.eye)
    assert np.allclose(dist[0], lens_at, rtol=0, atol=1e-12)
    assert np.allclose(grad[0], normal_at, rtol=0, atol=1e-6)
    pipe_at, rel = g.point_segment(at[1], robot.eye.light_pipe_trocar_in_base,
                                   robot.eye.light_pipe_tip_in_base)
    assert np.allclose(dist[1], pipe_at, rtol=0, atol=1e-12)
    away = pipe_at > 1e-9
    assert np.allclose(grad[1][away], rel[away] / pipe_at[away, None], rtol=0, atol=1e-9)
    # the controller's clearances are the smallest over pieces and shaft
    e, _ = robot.rcm_error_vector(q)
    clear = controller.constraints.clearances(frames, e)
    assert clear.lens <= dist[0].min() - robot.params.snake.radius + 1e-15
    assert clear.light_pipe <= dist[1].min() - robot.params.snake.radius \
        - robot.eye.light_pipe_radius + 1e-15
    # and the evaluation's independent numpy measure agrees to its bisection
    _, lens_m, pipe_m = keepout_series(robot, q[None])
    assert lens_m[0] == pytest.approx(clear.lens, abs=1e-12)
    assert pipe_m[0] == pytest.approx(clear.light_pipe, abs=1e-12)


# ---- the rows' gradients by finite differences -------------------------------------------------
def _neighbours_start(i, last):
    return min(max(i - 1, 0), last - 2)


@pytest.mark.parametrize("seed", range(6))
def test_piece_rows_are_minus_the_rates_of_their_pieces(robot, seed):
    rng = np.random.default_rng(seed)
    if seed % 2:
        q = last_piece_across_the_light_pipe(robot, gap=rng.uniform(0.1e-3, 0.4e-3))
    else:
        q = last_piece_across_the_lens(robot, gap=rng.uniform(0.1e-3, 0.4e-3))
    q[5:] += rng.uniform(-0.3, 0.3, 2)
    q[3:5] += rng.uniform(-0.01, 0.01, 2)
    _, A, _ = _build(robot, q)
    core = _controller(robot).constraints.core
    dist = _core.control_piece_distances(core, np.ascontiguousarray(robot.link_frames(q)))[0]
    eye = robot.eye
    last = dist.shape[1] - 1

    def piece(x, k, kind):  # the numpy oracle's distance of piece k
        snake = robot.link_frames(x)[SNAKE_BASE_FRAME:, :3, 3]
        a, b = snake[k][None], snake[k + 1][None]
        if kind == 0:
            return float(g.segment_lens_distance_batch(a, b, eye)[0][0])
        return float(g.segment_segment_batch(a, b, eye.light_pipe_trocar_in_base,
                                             eye.light_pipe_tip_in_base)[0])

    h = 1e-6
    for _ in range(3):
        qd = rng.normal(size=7) * robot.velocity_limit
        for kind, first_row in ((0, 11), (1, 15)):
            first = _neighbours_start(int(np.argmin(dist[kind])), last)
            for j in range(3):
                k = first + j
                rate = (piece(q + h * qd, k, kind) - piece(q - h * qd, k, kind)) / (2 * h)
                assert -A[first_row + j] @ qd == pytest.approx(rate, rel=1e-5, abs=1e-10)


# ---- closed loop ---------------------------------------------------------------------------------
def _drive(robot, q0, goal_in_eye, cycles):
    """The controller on the kinematic plant (q += qd dt) toward a tip goal: the states."""
    controller = Controller(robot, CONFIG)
    data = controller.new_data()
    plant = KinematicPlant(robot, q0)
    states = [plant.q.copy()]
    target = TipTarget.make(goal_in_eye)
    for _ in range(cycles):
        out = controller.step(data, plant.q, target)
        assert out.status in ("ok", "relaxed"), out.message
        plant.step(out.qd)
        states.append(plant.q.copy())
    return np.array(states)


def _worst(robot, states):
    """The dense oracle's smallest (lens, light-pipe) gap over states, and the evaluation's."""
    dense = np.stack(dense_clearances(robot, states), axis=1)
    _, lens, pipe = keepout_series(robot, states)
    return dense.min(axis=0), np.array([lens.min(), pipe.min()]), dense


@pytest.mark.parametrize("kind", ["light_pipe", "lens"])
def test_closed_loop_into_a_keepout_keeps_every_piece_clear(robot, kind):
    """The tip driven into the keep-out, its last piece across it: 0 samples inside the
    clearance by the dense oracle (and the evaluation agrees with it)."""
    eye = robot.eye
    if kind == "light_pipe":
        q0 = last_piece_across_the_light_pipe(robot, gap=0.8e-3)
        pa, pb = eye.light_pipe_trocar_in_base, eye.light_pipe_tip_in_base
        goal = eye.to_eye(pa + PIPE_AT * (pb - pa))  # on the pipe's axis
    else:
        q0 = last_piece_across_the_lens(robot, gap=0.8e-3)
        goal = eye.to_eye(eye.lens_centre_in_base)  # the lens's centre
    states = _drive(robot, q0, goal, 700)  # e^(-eta t): the last micrometres take a while
    (lens, pipe), (lens_m, pipe_m), dense = _worst(robot, states)
    worst = lens if kind == "lens" else pipe
    clearance = getattr(CONFIG, f"{kind}_clearance")
    # it reached the boundary (within a few micrometres) and held it
    assert worst < clearance + 5e-6
    assert np.sum(dense[:, 0] < CONFIG.lens_clearance - TOLERANCE) == 0
    assert np.sum(dense[:, 1] < CONFIG.light_pipe_clearance - TOLERANCE) == 0
    assert lens_m == pytest.approx(lens, abs=1e-9)
    assert pipe_m == pytest.approx(pipe, abs=1e-9)


def test_simulated_run_through_the_light_pipe_has_no_violation(robot):
    """On the simulation (MuJoCo): a reference straight through the light pipe, the last piece
    across it; the evaluation counts no light-pipe or lens violation, and the dense oracle
    agrees on every recorded sample."""
    eye = robot.eye
    q0 = last_piece_across_the_light_pipe(robot, gap=0.6e-3)
    p0, d0 = tip_in_eye(robot, q0), robot.forward(q0)[:3, 2]
    pa, pb = eye.light_pipe_trocar_in_base, eye.light_pipe_tip_in_base
    axis_point = eye.to_eye(pa + PIPE_AT * (pb - pa))
    # beyond the pipe's axis, seen from the tip
    p1 = p0 + 2.0 * (axis_point - p0) - 0.5 * LAST_PIECE * d0
    path = Path((line(p0, p1, d0, d0, "into the light pipe"),))
    s = time_parameterise(path, TimingLimits(speed=2e-3), dt=1e-3)
    traj = Trajectory("pipe", "into the light pipe", s, q0, q0[None], np.zeros(1), ("in",), 1e-3)
    run = run_trajectory(robot, traj, CONFIG, settle=0.1)
    m = summarise(robot, run)
    assert m.violations["light_pipe"] == 0 and m.violations["lens"] == 0
    assert m.light_pipe_min < CONFIG.light_pipe_clearance + 5e-6  # it was pressed there
    dense = np.stack(dense_clearances(robot, run.recording.q), axis=1)
    assert np.sum(dense[:, 1] < CONFIG.light_pipe_clearance - TOLERANCE) == 0
    assert dense[:, 1].min() == pytest.approx(m.light_pipe_min, abs=1e-9)
