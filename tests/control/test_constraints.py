"""The core's constraint rows and QP data: equal to the numpy oracle (``reference_rows``) on
random states, and minus the rates of the clearances they guard (finite differences)."""

import numpy as np
import pytest

from sheris import _core
from sheris.control import Controller, ControllerConfig, TipTarget
from sheris.control import geometry as g
from sheris.control.constraints import ROWS, ConstraintModel, core_params

from . import reference_rows as ref
from .plant import aimed

QP_FIELDS = ("H", "g", "C", "u", "lower", "upper")


def _snake(robot, q):
    return robot.link_frames(q)[6:, :3, 3]


def _random_state(robot, rng):
    """Joints aimed at random points of the eye, perturbed: bent snakes, RCM errors, some
    states beyond the joint limits, some with the snake base not yet through the trocar."""
    q = aimed(robot, rng.uniform(-0.009, 0.009, 3), dist_extra=rng.choice([0.0, 0.0, 0.012]))
    q += rng.normal(size=7) * np.array([3e-5, 3e-5, 3e-5, 0.05, 0.05, 0.4, 0.4])
    return np.clip(q, robot.lower - 0.01, robot.upper + 0.01)


def _random_target(rng):
    return TipTarget.make(rng.uniform(-0.012, 0.012, 3),
                          rng.normal(size=3) if rng.random() < 0.7 else None,
                          rng.normal(size=3) * 2e-3 if rng.random() < 0.5 else None,
                          rng.normal(size=3) * 0.3 if rng.random() < 0.5 else None)


def _rows(robot, q, config=None):
    controller = Controller(robot, config or ControllerConfig())
    data = controller.new_data()
    status, clear, _, _ = controller.build(data, q, TipTarget.make(np.zeros(3)))
    assert status == 0
    return np.array(data.workspace.A), np.array(data.workspace.b), clear


def _close(actual, expected, rtol=1e-12):
    """Equal to ``rtol`` relative to the array's largest entry."""
    expected = np.asarray(expected, dtype=float)
    scale = max(float(np.max(np.abs(expected))), 1e-300)
    assert np.max(np.abs(np.asarray(actual) - expected)) <= rtol * scale


@pytest.mark.parametrize("task", ["pose", "position"])
def test_core_qp_equals_the_numpy_oracle(any_robot, task):
    robot = any_robot
    config = ControllerConfig(task=task)
    controller = Controller(robot, config)
    data = controller.new_data()
    oracle = ref.ReferenceRows(robot, config)
    rng = np.random.default_rng(42 if task == "pose" else 43)
    shaft_outside = kinks = inside_lens = 0
    for _ in range(150):
        q, target = _random_state(robot, rng), _random_target(rng)
        status, clear, err_p, err_d = controller.build(data, q, target)
        expected = oracle.qp(q, target)
        assert status == 0
        frames = robot.link_frames(q)
        e, _ = robot.rcm_error_vector(q)
        # lens rows on the medial disc (a kink: either normal is a gradient)
        rows = np.arange(ref.ROWS)
        kink_rows = oracle.lens_kink_rows(frames, e)
        if kink_rows:
            kinks += 1
            rows = np.setdiff1d(rows, kink_rows)
        for name, actual in zip(QP_FIELDS, data.problem):
            _close(np.asarray(actual)[rows] if name == "C" else actual,
                   expected[name][rows] if name == "C" else expected[name])
        _close(np.asarray(data.workspace.A)[rows], expected["A"][rows])
        _close(data.workspace.b, expected["b"])
        assert np.allclose(clear, expected["clearances"], rtol=1e-12, atol=1e-15)
        assert err_p == pytest.approx(expected["position_error"], rel=1e-12, abs=1e-18)
        assert err_d == pytest.approx(expected["direction_error"], rel=1e-12, abs=1e-15)
        # the clearances from link frames (for recorded states) are the same numbers
        assert controller.constraints.clearances(frames, e) == clear
        a, b = oracle.shaft_segment(frames, e)
        shaft_outside += bool(np.all(a == b))
        inside_lens += clear.lens < -robot.params.tool.shaft_radius
    assert shaft_outside > 0  # the single-point shaft case was met
    assert inside_lens > 0  # penetration (a negative distance) was met


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_rows_are_clearance_rates(robot, seed):
    rng = np.random.default_rng(seed)
    eye = robot.eye
    # aimed near the lens / light pipe, with a bent snake and a small RCM error
    q = aimed(robot, rng.uniform(-0.004, 0.004, 3) + np.array([-0.002, 0.002, 0.0]))
    q[5:] = rng.uniform(-0.5, 0.5, 2)
    q[:3] += rng.uniform(-1e-5, 1e-5, 3)
    A, b, clear = _rows(robot, q)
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
    depth = lambda x: ref.retina_clearance(_snake(robot, x)[-1:], eye)[0]
    assert -A[8] @ qd == pytest.approx(rate(depth), rel=1e-5, abs=1e-12)
    # snake rows: each is minus the rate of some snake piece's (lens, light pipe) or snake
    # point's (retina) clearance
    def pieces(x):
        snake = _snake(robot, x)
        return snake[:-1], snake[1:]

    for rows, f in ((range(11, 14), lambda x: g.piece_lens_distance(_snake(robot, x)[None],
                                                                    eye)[0]),
                    (range(15, 18), lambda x: g.segment_segment_batch(
                        *pieces(x), eye.light_pipe_trocar_in_base,
                        eye.light_pipe_tip_in_base)),
                    (range(9, 10), lambda x: ref.retina_clearance(_snake(robot, x), eye))):
        rates = rate(f)
        for r in rows:
            assert np.min(np.abs(rates + A[r] @ qd)) < 1e-6 * (1 + abs(A[r] @ qd))

    # the shaft's rows: the rates of the segment's lens bound and light-pipe distance
    # (envelope theorem: the minimiser's motion along the segment does not count)
    oracle = ref.ReferenceRows(robot, ControllerConfig())

    def shaft(x):
        e, _ = robot.rcm_error_vector(x)
        return oracle.shaft_segment(robot.link_frames(x), e)

    lens = lambda x: ref.segment_lens_clearance(*shaft(x), eye)[0]
    pipe = lambda x: ref.segment_segment(*shaft(x), eye.light_pipe_trocar_in_base,
                                         eye.light_pipe_tip_in_base)[0]
    assert -A[10] @ qd == pytest.approx(rate(lens), rel=1e-4, abs=1e-10)
    assert -A[14] @ qd == pytest.approx(rate(pipe), rel=1e-4, abs=1e-10)


def test_right_hand_sides_are_eta_times_distance_left(robot):
    q = aimed(robot, np.array([0.001, 0.0, -0.008]))
    c = ControllerConfig()
    A, b, clear = _rows(robot, q)
    frames = robot.link_frames(q)
    tip_depth = robot.eye.radius - np.linalg.norm(frames[-1, :3, 3] - robot.eye.centre_in_base)
    assert b[8] == pytest.approx(c.retina_eta * (tip_depth - robot.eye.retina_margin))
    e, _ = robot.rcm_error_vector(q)
    assert np.all(b[:8] >= c.rcm_eta * (c.rcm_tolerance * np.cos(np.pi / 8) - np.linalg.norm(e)))
    assert clear.retina <= tip_depth
    assert clear.rcm_error == pytest.approx(np.linalg.norm(e))


def test_bad_inputs_to_the_core(robot):
    # ControllerConfig validates first; the core re-checks what its safety rests on
    params = core_params(robot, ControllerConfig())
    with pytest.raises(ValueError, match="missing"):
        _core.ControlModel(robot.model, {"timestep": 1e-3})
    with pytest.raises(ValueError, match="unknown"):
        _core.ControlModel(robot.model, params | {"extra": 1.0})
    for name, value, message in (("rcm_eta", 1000.0, "rcm_eta: expected times timestep < 1"),
                                 ("speed_fraction", 1.5, "speed_fraction: expected <= 1"),
                                 ("damping", float("nan"), "damping: expected > 0"),
                                 ("lens_semi_axes", np.array([1e-3, 0.0, 1e-3]),
                                  "lens_semi_axes")):
        with pytest.raises(ValueError, match=message):
            _core.ControlModel(robot.model, params | {name: value})
    model = ConstraintModel(robot, ControllerConfig())
    with pytest.raises(ValueError, match="frames"):
        model.clearances(robot.link_frames(np.zeros(7))[:-1], np.zeros(3))
    other = Controller(robot)
    data = Controller(robot).new_data()
    with pytest.raises(ValueError, match="another ControlModel"):
        other.build(data, np.zeros(7), TipTarget.make(np.zeros(3)))
