"""Constraint rows against finite differences of the clearances they guard."""

import numpy as np
import pytest

from sheris.control import ControllerConfig
from sheris.control import geometry as g
from sheris.control.constraints import ConstraintModel, ROWS

from .plant import aimed


def _model_and_state(robot, q):
    model = ConstraintModel(robot, ControllerConfig())
    frames, cols = model.points.frames_and_columns(q)
    e, J_e = robot.rcm_error_vector(q)
    return model, model.rows(frames, cols, e, J_e)


def _snake(robot, q):
    return robot.link_frames(q)[6:, :3, 3]


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_rows_are_clearance_rates(robot, seed):
    rng = np.random.default_rng(seed)
    eye = robot.eye
    # aimed near the lens / light pipe, with a bent snake and a small RCM error
    q = aimed(robot, rng.uniform(-0.004, 0.004, 3) + np.array([-0.002, 0.002, 0.0]))
    q[5:] = rng.uniform(-0.5, 0.5, 2)
    q[:3] += rng.uniform(-1e-5, 1e-5, 3)
    model, (A, b, clear) = _model_and_state(robot, q)
    assert A.shape == (ROWS, 7) and b.shape == (ROWS,)
    qd = rng.normal(size=7) * robot.velocity_limit
    h = 1e-6

    def rate(f):
        return (f(q + h * qd) - f(q - h * qd)) / (2 * h)

    # RCM rows: n_k . de/dt, n_k across the shaft (fixed during the difference)
    frames = robot.link_frames(q)
    n1, n2 = frames[5, :3, 0], frames[5, :3, 1]
    for k in range(8):
        a = k * np.pi / 4
        n = np.cos(a) * n1 + np.sin(a) * n2
        assert A[k] @ qd == pytest.approx(rate(lambda x: n @ robot.rcm_error_vector(x)[0]),
                                          rel=1e-5, abs=1e-12)
    # retina: the tip
    depth = lambda x: g.retina_clearance(_snake(robot, x)[-1:], eye)[0]
    assert -A[8] @ qd == pytest.approx(rate(depth), rel=1e-5, abs=1e-12)
    # snake-point rows: each is minus the rate of some snake point's clearance
    for rows, f in ((range(11, 14), lambda x: g.lens_clearance(_snake(robot, x), eye)),
                    (range(15, 18), lambda x: g.point_segment(
                        _snake(robot, x), eye.light_pipe_trocar_in_base,
                        eye.light_pipe_tip_in_base)[0]),
                    (range(9, 10), lambda x: g.retina_clearance(_snake(robot, x), eye))):
        rates = rate(f)
        for r in rows:
            assert np.min(np.abs(rates + A[r] @ qd)) < 1e-6 * (1 + abs(A[r] @ qd))

    # the shaft's lens row: the rate of the segment's bound (envelope theorem)
    def shaft_lens(x):
        e, _ = robot.rcm_error_vector(x)
        a_, b_ = model.shaft_segment(robot.link_frames(x), e)
        return g.segment_lens_clearance(a_, b_, eye)[0]

    assert -A[10] @ qd == pytest.approx(rate(shaft_lens), rel=1e-4, abs=1e-10)


def test_right_hand_sides_are_eta_times_distance_left(robot):
    q = aimed(robot, np.array([0.001, 0.0, -0.008]))
    c = ControllerConfig()
    model, (A, b, clear) = _model_and_state(robot, q)
    frames = robot.link_frames(q)
    tip_depth = robot.eye.radius - np.linalg.norm(frames[-1, :3, 3] - robot.eye.centre_in_base)
    assert b[8] == pytest.approx(c.retina_eta * (tip_depth - robot.eye.retina_margin))
    e, _ = robot.rcm_error_vector(q)
    assert np.all(b[:8] >= c.rcm_eta * (c.rcm_tolerance * np.cos(np.pi / 8) - np.linalg.norm(e)))
    assert clear.retina <= tip_depth
    assert clear.rcm_error == pytest.approx(np.linalg.norm(e))
