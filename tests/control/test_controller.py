"""The constrained controller on a kinematic plant: tracking converges on feasible targets, and
under adversarial targets no constraint is ever violated, no command leaves the limits, and
nothing is NaN."""

import functools

import numpy as np
import pytest

from sheris.control import ControllerConfig, Controller, TipTarget
from sheris.evaluation.metrics import keepout_series

from .plant import KinematicPlant, aimed, tip_in_eye
from .reference_rows import ReferenceRows

TOL = 1e-9  # numerical slack of the discrete loop's linearisation


@functools.lru_cache(maxsize=8)
def _oracle(robot, config) -> ReferenceRows:
    return ReferenceRows(robot, config)


#: These tests are about the QP's geometry; the largest budget keeps a loaded machine's rare
#: deadline cycle out of them (the deadline has its own tests, test_cycle_bound.py).
GEOMETRY = ControllerConfig(cycle_budget=1.0)


@pytest.fixture(scope="module")
def controller(robot):
    return Controller(robot, GEOMETRY)


def _check_state(robot, controller, q):
    c = controller.config
    e, _ = robot.rcm_error_vector(q)
    cl = _oracle(robot, c).clearances(robot.link_frames(q), e)  # (rcm, retina, lens, pipe)
    assert cl.rcm_error <= c.rcm_tolerance + TOL
    assert cl.retina >= robot.eye.retina_margin - TOL
    assert cl.lens >= c.lens_clearance - TOL
    assert cl.light_pipe >= c.light_pipe_clearance - TOL
    assert robot.within_limits(q)
    return cl


def _check_states(robot, controller, Q):
    """Every state of a run (N, 7) against the constraints, measured by the evaluation's numpy
    geometry per rigid piece (batched: the per-state oracle costs ~0.4 s a call)."""
    c = controller.config
    retina, lens, pipe = keepout_series(robot, Q)
    rcm = np.array([np.linalg.norm(robot.rcm_error_vector(q)[0]) for q in Q])
    assert rcm.max() <= c.rcm_tolerance + TOL
    assert retina.min() >= robot.eye.retina_margin - TOL
    assert lens.min() >= c.lens_clearance - TOL
    assert pipe.min() >= c.light_pipe_clearance - TOL
    assert all(robot.within_limits(q) for q in Q)


def _run(robot, controller, q0, target_at, steps, check=True):
    plant = KinematicPlant(robot, q0)
    data = controller.new_data()
    outs, states = [], []
    for k in range(steps):
        out = controller.step(data, plant.q, target_at(k))
        assert np.all(np.isfinite(out.qd))
        assert np.all(np.abs(out.qd) <= robot.velocity_limit)
        assert out.status in ("ok", "relaxed"), out.message
        plant.step(out.qd)
        states.append(np.array(plant.q))
        outs.append(out)
    if check:
        _check_states(robot, controller, np.array(states))
    return plant, outs


def _start(robot):
    return aimed(robot, np.array([0.0015, 0.001, -0.007]))


def test_tracking_converges_to_a_feasible_pose(robot, controller):
    q0 = _start(robot)
    T = robot.forward(q0)
    p0 = T[:3, 3] - robot.eye.centre_in_base
    d_goal = T[:3, 2] + np.array([0.15, -0.1, 0.0])
    goal = TipTarget.make(p0 + np.array([0.8e-3, -0.5e-3, -0.4e-3]), d_goal)
    plant, outs = _run(robot, controller, q0, lambda k: goal, 1500)
    T = robot.forward(plant.q)
    assert np.linalg.norm(T[:3, 3] - robot.eye.centre_in_base - goal.position_in_eye) < 1e-7
    assert np.arccos(min(1.0, T[:3, 2] @ goal.direction_in_eye)) < 1e-6
    assert robot.rcm_error_vector(plant.q)[0] @ robot.rcm_error_vector(plant.q)[0] < 1e-18
    assert outs[-1].status == "ok"


def test_position_task_converges_and_straightens_the_snake(robot):
    c = Controller(robot, GEOMETRY.replace(task="position"))
    q0 = _start(robot)
    q0[5:] = [0.3, -0.2]
    p_goal = tip_in_eye(robot, q0) + np.array([-0.5e-3, 0.5e-3, 0.3e-3])
    plant, _ = _run(robot, c, q0, lambda k: TipTarget.make(p_goal), 3000)
    assert np.linalg.norm(tip_in_eye(robot, plant.q) - p_goal) < 1e-7
    assert np.all(np.abs(plant.q[5:]) < np.abs(q0[5:]) * 0.5)


@pytest.mark.parametrize("where", ["outside_eye", "through_lens", "into_light_pipe"])
def test_targets_beyond_a_boundary_are_never_reached(robot, controller, where):
    eye = robot.eye
    q0 = _start(robot)
    if where == "outside_eye":
        p = np.array([0.0, 0.0, -2.0 * eye.radius])
        d = np.array([0.0, 0.0, -1.0])
    elif where == "through_lens":
        p = eye.lens_centre_in_base - eye.centre_in_base
        d = None
    else:
        p = eye.light_pipe_tip_in_base - eye.centre_in_base
        d = None
    target = TipTarget.make(p, d)
    plant, outs = _run(robot, controller, q0, lambda k: target, 2500)
    # it went as far as the boundary allows: the guarding clearance ends near its limit
    cl = outs[-1].clearances
    c = controller.config
    gap = {"outside_eye": cl.retina - eye.retina_margin,
           "through_lens": cl.lens - c.lens_clearance,
           "into_light_pipe": cl.light_pipe - c.light_pipe_clearance}[where]
    assert 0.0 <= gap + TOL and gap < 0.5e-3


def test_jumping_targets_never_violate(robot, controller):
    rng = np.random.default_rng(7)
    q0 = _start(robot)
    targets = [TipTarget.make(rng.uniform(-0.016, 0.016, 3),
                              rng.normal(size=3) if rng.random() < 0.7 else None)
               for _ in range(20)]
    _run(robot, controller, q0, lambda k: targets[k // 100], 2000)


def test_rcm_error_is_driven_back(robot, controller):
    q0 = _start(robot)
    q0[:3] += np.array([1.5e-3, -1e-3, 0.0])  # the shaft ~1.5 mm off the trocar
    err0 = np.linalg.norm(robot.rcm_error_vector(q0)[0])
    assert err0 > 1e-3
    hold = TipTarget.make(tip_in_eye(robot, q0))
    plant, outs = _run(robot, controller, q0, lambda k: hold, 1500, check=False)
    errors = [o.clearances.rcm_error for o in outs]
    assert outs[0].status == "relaxed" and "rcm" in outs[0].relaxed
    tol = controller.config.rcm_tolerance
    inside = next(i for i, e in enumerate(errors) if e < tol)
    # monotone recovery down to the tolerance, then it stays inside
    assert all(b < a for a, b in zip(errors[:inside], errors[1:inside + 1]))
    assert max(errors[inside:]) < tol and outs[-1].status == "ok"
    _check_state(robot, controller, plant.q)


def test_joint_limits_hold_for_far_targets(robot, controller):
    q0 = _start(robot)
    q0[5] = robot.upper[5] - 0.02  # the snake's yaw near its limit
    target = TipTarget.make(tip_in_eye(robot, q0), robot.forward(q0)[:3, 2]
                            + 5.0 * robot.forward(q0)[:3, 0])
    plant, _ = _run(robot, controller, q0, lambda k: target, 1500)
    span = robot.upper - robot.lower
    assert np.all(plant.q <= robot.upper - controller.config.joint_margin * span + 1e-9)


def test_qp_solutions_respect_every_bound(robot, controller):
    rng = np.random.default_rng(11)
    data = controller.new_data()
    for _ in range(150):
        q = aimed(robot, rng.uniform(-0.008, 0.008, 3))
        q += rng.normal(size=7) * np.array([2e-5, 2e-5, 2e-5, 0.05, 0.05, 0.3, 0.3])
        q = np.clip(q, robot.lower - 0.01, robot.upper + 0.01)  # some beyond the limits
        target = TipTarget.make(rng.uniform(-0.02, 0.02, 3), rng.normal(size=3))
        out = controller.step(data, q, target)
        lo, hi = controller.velocity_bounds(q)
        assert out.status in ("ok", "relaxed")
        assert np.all(out.qd >= lo - 1e-9 * controller.speed)
        assert np.all(out.qd <= hi + 1e-9 * controller.speed)
        assert np.all(lo <= hi) and np.all(np.isfinite(out.qd))
        assert np.all(out.slack >= -1e-12)


def test_bad_inputs_raise(robot, controller):
    data = controller.new_data()
    q = _start(robot)
    target = TipTarget.make(tip_in_eye(robot, q))
    with pytest.raises(ValueError, match="q: expected 7 finite numbers"):
        controller.step(data, np.full(7, np.nan), target)
    with pytest.raises(ValueError, match="target: expected a TipTarget"):
        controller.step(data, q, (0.0, 0.0, 0.0))
    with pytest.raises(ValueError, match=r"position_in_eye: must be finite"):
        TipTarget.make([np.nan, 0.0, 0.0])
    with pytest.raises(ValueError, match="direction_in_eye: must not be zero"):
        TipTarget.make([0.0, 0.0, 0.0], [0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="config: expected a ControllerConfig"):
        Controller(robot, {"task": "pose"})


def test_the_fallback_and_the_cycle_check_q_and_data(robot, controller):
    """safe_fallback computed a nonzero command for a NaN q and raised nanobind's TypeError for
    a list; the cycle raised AttributeError for data that is not a ControllerData."""
    data = controller.new_data()
    q = _start(robot)
    target = TipTarget.make(tip_in_eye(robot, q))
    assert controller.step(data, q, target).status in ("ok", "relaxed")
    for bad in (np.full(7, np.nan), np.full(7, -np.inf), np.zeros(7, dtype=bool), None):
        with pytest.raises(ValueError, match="^q: "):
            controller.safe_fallback(data, bad)
    np.testing.assert_array_equal(controller.safe_fallback(data, q.tolist()),
                                  controller.safe_fallback(data, q))
    for bad in (None, 3, {}):
        for call in (controller.step, controller.step_python, controller.build):
            with pytest.raises(ValueError, match="^data: expected a ControllerData"):
                call(bad, q, target)


@pytest.mark.parametrize("bad", [["0"] * 7, ["a"] * 7, [True] * 7, "abcdefg", np.array(["0"] * 7),
                                 np.zeros(7, dtype=bool), None, [[0.0] * 7], [0.0] * 6],
                         ids=["digits", "letters", "bools", "str", "str array", "bool array",
                              "None", "2-D", "short"])
def test_joints_that_are_not_numbers_are_refused(robot, controller, bad):
    """q must be 7 numbers: text and bools (which numpy would read as numbers) and wrong shapes
    get a ValueError naming q, from the cycle, the build and the speed box alike; the data
    stays usable."""
    data = controller.new_data()
    q = _start(robot)
    target = TipTarget.make(tip_in_eye(robot, q))
    for call in (lambda: controller.step(data, bad, target),
                 lambda: controller.step_python(data, bad, target),
                 lambda: controller.build(data, bad, target),
                 lambda: controller.velocity_bounds(bad)):
        with pytest.raises(ValueError, match=r"^q: expected"):
            call()
    assert controller.step(data, q, target).status in ("ok", "relaxed")


def test_solver_failure_is_a_safe_stop_and_bad_solution_a_latched_fault(robot, controller,
                                                                         monkeypatch):
    q = _start(robot)
    target = TipTarget.make(tip_in_eye(robot, q) + 1e-3)
    data = controller.new_data()
    monkeypatch.setattr(data.qp, "solve", lambda *a: (np.full(11, np.nan), True, 3))
    out = controller.step(data, q, target)
    assert out.status == "safe_stop" and np.all(out.qd == 0.0)
    monkeypatch.setattr(data.qp, "solve", lambda *a: (np.zeros(11), False, 200))
    assert controller.step(data, q, target).status == "safe_stop"
    # a "solution" beyond the speed limits: never sent, the fault latches
    monkeypatch.setattr(data.qp, "solve", lambda *a: (np.full(11, 2.0), True, 3))
    out = controller.step(data, q, target)
    assert out.status == "fault" and np.all(out.qd == 0.0) and "speed" in out.message
    monkeypatch.undo()
    out = controller.step(data, q, target)
    assert out.status == "fault" and np.all(out.qd == 0.0)  # latched until reset
    data.reset()
    assert controller.step(data, q, target).status == "ok"
