"""The control cycle in the core (``Controller.step``: one ``_core.control_cycle`` call) against
the cycle called part by part from Python (``Controller.step_python``: the build, DAQP's solve
and the command check, the path before the core cycle): the same statuses, iterations,
messages, commands, slacks, clearances and errors on trajectories, jumping states, infeasible
targets and constraint switching (fixed seeds and hypothesis), under each configuration; and
the core's pruned lens search against the full search of every piece."""

import numpy as np
import pytest
from hypothesis import HealthCheck, given, seed, settings, strategies as st

from sheris.control import Controller, ControllerConfig, TipTarget
from sheris.control.cases import aimed, jumping_cycles

from .plant import KinematicPlant, tip_in_eye

CONFIGS = {"default": ControllerConfig(), "position": ControllerConfig(task="position"),
           "wall": ControllerConfig(cycle_clock="wall", cycle_budget=1.0)}


def _pair(robot, config):
    """(core controller and data, Python controller and data); the core one refuses to fall
    back to the Python path, so every cycle it gives is the core's."""
    core, python = Controller(robot, config), Controller(robot, config)

    def no_fallback(*args):
        raise AssertionError("the core cycle fell back to the Python path")

    core.step_python = no_fallback
    core_data, python_data = core.new_data(), python.new_data()
    assert core_data.qp.core_solver is not None
    return core, core_data, python, python_data


def _assert_same(a, b, where):
    assert (a.status, a.iterations, a.message, a.relaxed, a.saturated, a.tracking_lag) == (
        b.status, b.iterations, b.message, b.relaxed, b.saturated, b.tracking_lag), where
    np.testing.assert_allclose(a.qd, b.qd, rtol=0, atol=1e-12, err_msg=where)
    np.testing.assert_allclose(a.slack, b.slack, rtol=0, atol=1e-12, err_msg=where)
    assert tuple(a.clearances) == tuple(b.clearances), where
    assert (a.position_error, a.direction_error) == (b.position_error, b.direction_error), where
    assert type(a.position_error) is float and type(a.clearances.lens) is float


def _run(robot, config, cycles):
    """Both paths through the same (q, target) cycles; the number of each status."""
    core, core_data, python, python_data = _pair(robot, config)
    statuses = {}
    for k, (q, t) in enumerate(cycles):
        a, b = core.step(core_data, q, t), python.step_python(python_data, q, t)
        _assert_same(a, b, f"cycle {k}")
        assert core_data.qp.warm == python_data.qp.warm
        statuses[a.status] = statuses.get(a.status, 0) + 1
    return statuses


def _moving(robot, controller, n, velocity, start=(0.0015, 0.001, -0.007)):
    """(q, target) of a kinematic plant following a moving target, then pushed past it."""
    plant = KinematicPlant(robot, aimed(robot, np.array(start)))
    p0 = tip_in_eye(robot, plant.q)
    data, out = controller.new_data(), []
    for k in range(n):
        t = TipTarget.make(p0 + np.asarray(velocity) * 1e-3 * k, [0.0, 0.2, -1.0], velocity)
        out.append((plant.q.copy(), t))
        plant.step(controller.step_python(data, plant.q, t).qd)
    return out


def _infeasible(robot):
    eye = robot.eye
    q0 = aimed(robot, np.array([0.0015, 0.001, -0.007]))
    goals = [TipTarget.make(np.array([0.0, 0.0, -2.0 * eye.radius]), [0.0, 0.0, -1.0]),
             TipTarget.make(eye.lens_centre_in_base - eye.centre_in_base),
             TipTarget.make(eye.light_pipe_tip_in_base - eye.centre_in_base)]
    controller = Controller(robot)
    out = []
    for goal in goals:  # pressed against each boundary: slacks and rows active
        plant, data = KinematicPlant(robot, q0), controller.new_data()
        for _ in range(60):
            out.append((plant.q.copy(), goal))
            plant.step(controller.step_python(data, plant.q, goal).qd)
    return out


@pytest.mark.parametrize("name", list(CONFIGS))
def test_the_core_cycle_gives_the_python_cycle_s_outputs(robot, name):
    config = CONFIGS[name]
    controller = Controller(robot, config)
    cycles = (_moving(robot, controller, 120, np.array([2e-3, -1e-3, 0.5e-3]))
              + _moving(robot, controller, 60, np.array([6e-3, 0.0, 0.0]))  # saturates
              + jumping_cycles(robot, 120, seed=31) + _infeasible(robot))
    statuses = _run(robot, config, cycles)
    assert statuses.get("ok", 0) > 100 and statuses.get("relaxed", 0) > 10, statuses


def test_the_core_cycle_switching_constraints_and_rcm_errors(robot):
    """A target swept across the lens's clearance with RCM errors injected: rows enter and
    leave the active set, the warm start fails and is retried cold."""
    eye = robot.eye
    controller = Controller(robot)
    q0 = aimed(robot, np.array([0.0015, 0.001, -0.007]))
    centre = tip_in_eye(robot, q0)
    goal = eye.lens_centre_in_base - eye.centre_in_base
    rng = np.random.default_rng(7)
    plant, data, cycles = KinematicPlant(robot, q0), controller.new_data(), []
    for k in range(300):
        t = TipTarget.make(centre + (0.5 - 0.5 * np.cos(2 * np.pi * k / 150.0)) * (goal - centre))
        q = plant.q.copy()
        if k % 23 == 0:  # the shaft pushed off the trocar
            q[:3] += rng.normal(0.0, 3e-5, 3)
        cycles.append((q, t))
        plant.step(controller.step_python(data, plant.q, t).qd)
    statuses = _run(robot, ControllerConfig(), cycles)
    assert statuses.get("ok", 0) > 100


@st.composite
def _cycles(draw):
    """A few cycles of random states (bent snakes, RCM errors, some beyond the joint limits,
    some before the snake base is through the trocar) and random targets."""
    out = []
    for _ in range(draw(st.integers(1, 4))):
        point = np.array(draw(st.lists(st.floats(-0.009, 0.009), min_size=3, max_size=3)))
        extra = draw(st.sampled_from([0.0, 0.0, 0.012]))
        offset = np.array(draw(st.lists(st.floats(-3.0, 3.0), min_size=7, max_size=7)))
        goal = np.array(draw(st.lists(st.floats(-0.02, 0.02), min_size=3, max_size=3)))
        direction = draw(st.sampled_from([None, (0.0, 0.0, -1.0), (1.0, 0.3, -0.2)]))
        out.append((point, extra, offset, goal, direction))
    return out


@seed(20261218)
@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(cycles=_cycles(), name=st.sampled_from(list(CONFIGS)))
def test_the_core_cycle_on_random_states(robot, cycles, name):
    spread = np.array([3e-5, 3e-5, 3e-5, 0.05, 0.05, 0.4, 0.4])
    states = []
    for point, extra, offset, goal, direction in cycles:
        q = aimed(robot, point, dist_extra=extra) + offset * spread
        states.append((np.clip(q, robot.lower - 0.01, robot.upper + 0.01),
                       TipTarget.make(goal, direction)))
    _run(robot, CONFIGS[name], states)


def test_the_core_cycle_deadline_fault_and_bad_input_as_the_python_cycle(robot):
    """A spent budget (before the solve, with a last command to scale), a latched fault and
    bad inputs: the same outputs and the same errors."""
    q = aimed(robot, np.array([0.0015, 0.001, -0.007]))
    target = TipTarget.make(tip_in_eye(robot, q) + np.array([1e-3, 0.0, 0.0]))
    for config in (ControllerConfig(cycle_budget=1e-9),
                   ControllerConfig(cycle_budget=1e-9, cycle_clock="wall")):
        core, core_data, python, python_data = _pair(robot, config)
        for data in (core_data, python_data):  # a last safe command to scale
            data.last_qd = np.full(7, 1e-4)
        a, b = core.step(core_data, q, target), python.step_python(python_data, q, target)
        assert a.status == "deadline" and "before the solve" in a.message
        _assert_same(a, b, "deadline")
    controller = Controller(robot)
    data = controller.new_data()
    data.fault = "internal error: injected"
    out = controller.step(data, q, target)  # a latched fault: no core cycle, no command
    assert out.status == "fault" and np.all(out.qd == 0.0)
    bad = [np.r_[q[:6], np.nan], q[:6], np.array([q, q]), list(q[:6])]
    for value in bad:
        messages = []
        for step, d in ((controller.step, controller.new_data()),
                        (controller.step_python, controller.new_data())):
            with pytest.raises(ValueError) as info:
                step(d, value, target)
            messages.append(str(info.value))
        assert messages[0] == messages[1] and messages[0].startswith("q: expected 7 finite")
    nan_target = TipTarget.make(np.zeros(3))
    object.__setattr__(nan_target, "position_in_eye", np.array([np.nan, 0.0, 0.0]))
    for step in (controller.step, controller.step_python):
        with pytest.raises(ValueError, match="target: not finite"):
            step(controller.new_data(), q, nan_target)
    # a list of 7 numbers is taken, as by the Python path
    a = controller.step(controller.new_data(), list(q), target)
    b = controller.step_python(controller.new_data(), list(q), target)
    _assert_same(a, b, "list")


def test_the_pruned_lens_search_gives_the_full_search_s_clearance(robot):
    """The cycle searches only the pieces that can be the nearest to the lens (convexity
    bound); the clearance is the full search's over every piece (ConstraintModel.clearances,
    every segment searched), bit for bit, on random states and states near or in the lens."""
    controller = Controller(robot)
    data = controller.new_data()
    rng = np.random.default_rng(5)
    eye = robot.eye
    lens = eye.lens_centre_in_base - eye.centre_in_base
    for k in range(400):
        aim = rng.uniform(-0.009, 0.009, 3) if k % 2 else lens + rng.normal(0.0, 1.5e-3, 3)
        q = aimed(robot, aim, dist_extra=rng.choice([0.0, -0.002, 0.004]))
        q += rng.normal(size=7) * np.array([2e-5, 2e-5, 2e-5, 0.05, 0.05, 0.5, 0.5])
        _, clear, _, _ = controller.build(data, q, TipTarget.make(np.zeros(3)))
        e, _ = robot.rcm_error_vector(q)
        full = controller.constraints.clearances(robot.link_frames(q), e)
        assert clear.lens == full.lens and clear == full, k
