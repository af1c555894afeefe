"""The control cycle's bounded worst case: capped solver work on adversarial cycles, the
deadline's safe command, the solvers against an independent oracle, saturation and tracking
reports, and the up-front refusal of references the controller cannot follow."""

import itertools

import numpy as np
import pytest
import qpsolvers
from hypothesis import HealthCheck, given, settings, strategies as st

from sheris.control import ControllerConfig, Controller, TipTarget
from sheris.control.cases import jumping_cycles
from sheris.model.fields import ParameterError
from sheris.trajectories import Path, Trajectory, build_path, line
from .plant import KinematicPlant, aimed, tip_in_eye

SOLVED = ("ok", "relaxed")


def _assert_safe(robot, controller, q, qd):
    """qd within the robot's real limits at q (independent of the core's check) and within
    the box widened to include zero."""
    qd = np.asarray(qd)
    assert qd.shape == (7,) and np.all(np.isfinite(qd))
    assert np.all(np.abs(qd) <= robot.velocity_limit)
    lo, hi = controller.velocity_bounds(q)
    tol = 1e-9 * controller.speed
    assert np.all(qd >= np.minimum(lo, 0.0) - tol) and np.all(qd <= np.maximum(hi, 0.0) + tol)
    nxt = q + qd * controller.config.timestep
    inside = (q >= robot.lower) & (q <= robot.upper)
    assert np.all(~inside | ((nxt >= robot.lower) & (nxt <= robot.upper)))
    assert np.all(inside | ((q < robot.lower) & (qd >= 0)) | ((q > robot.upper) & (qd <= 0)))


@pytest.fixture(scope="module")
def jumps(robot):
    return jumping_cycles(robot, 120, seed=21)  # every cycle a jump


@pytest.mark.parametrize("solver", ["daqp", "proxqp"])
@pytest.mark.parametrize("cap", [3, 200])
def test_the_iteration_cap_holds_on_jumping_states(robot, jumps, solver, cap):
    # the largest budget: this test is about the cap, the deadline has its own
    controller = Controller(robot, ControllerConfig(solver=solver, solver_max_iterations=cap,
                                                    cycle_budget=1.0))
    data = controller.new_data()
    statuses = {}
    for q, t in jumps:
        out = controller.step(data, q, t)
        # one warm-started attempt and at most one cold retry, each within the cap: DAQP's
        # active-set changes; ProxQP's outer iterations, each with at most cap inner ones
        assert out.iterations <= (2 * cap if solver == "daqp" else 2 * cap * (cap + 1))
        assert out.status in SOLVED + ("safe_stop",)
        _assert_safe(robot, controller, q, out.qd)
        if out.status == "safe_stop":
            assert np.all(out.qd == 0.0) and "not solved" in out.message
        statuses[out.status] = statuses.get(out.status, 0) + 1
    if cap == 200 and solver == "daqp":
        assert set(statuses) <= set(SOLVED)  # the default solver solves every jump


def test_daqp_warm_start_after_jumps_needs_no_long_retries(robot, jumps):
    """Out of order, DAQP's warm start costs at most a few dozen active-set changes (ProxQP's
    cold retries took up to 2152 iterations on such states)."""
    controller = Controller(robot)
    data = controller.new_data()
    iterations = [controller.step(data, q, t).iterations for q, t in jumps]
    assert max(iterations) <= 60


def test_a_cold_start_begins_with_the_slacks_bounds_active(robot, jumps):
    """The cold working set (the slacks at 0, DaqpQP's cold_lower): fewer active-set changes
    than DAQP's empty set on every-cycle cold starts, the same solutions (a strictly convex QP
    has one), through the core and through daqp's own Python interface alike."""
    controller = Controller(robot)
    runs = {}
    for name, sense in (("slacks", 3), ("empty", 0)):
        data = controller.new_data()
        data.qp._direct = None  # daqp's Python interface reads the sense given here
        data.qp._cold[7:11] = sense
        runs[name] = [(data.qp.reset(), controller.step(data, q, t))[1] for q, t in jumps]
    core = controller.new_data()
    fast = [(core.qp.reset(), controller.step(core, q, t))[1] for q, t in jumps]
    slacks, empty = runs["slacks"], runs["empty"]
    assert [o.iterations for o in fast] == [o.iterations for o in slacks]
    assert sum(o.iterations for o in slacks) < 0.95 * sum(o.iterations for o in empty)
    for a, b in zip(slacks, empty):
        assert a.status == b.status
        np.testing.assert_allclose(a.qd, b.qd, rtol=0, atol=1e-9 * np.max(controller.speed))


def test_cold_lower_names_a_bad_index():
    from sheris.control.qp import DaqpQP

    with pytest.raises(ValueError, match=r"cold_lower: .* \(got 11\)"):
        DaqpQP(11, 18, 1e-9, 100, cold_lower=[11])


def _fake_clock(step_ns, start_ns=0):
    counter = itertools.count(start_ns, step_ns)
    return lambda: next(counter)


def test_a_tiny_budget_forces_the_deadline_path(robot):
    controller = Controller(robot, ControllerConfig(cycle_budget=1e-9))
    data = controller.new_data()
    q = aimed(robot, np.array([0.0015, 0.001, -0.007]))
    target = TipTarget.make(tip_in_eye(robot, q) + np.array([1e-3, 0.0, 0.0]))
    out = controller.step(data, q, target)
    assert out.status == "deadline" and "deadline" in out.message
    assert "cycle budget" in out.message and np.all(out.qd == 0.0)  # no command yet: hold
    assert out.iterations == 0  # the solver was never called


def test_the_deadline_scales_the_last_safe_command_into_the_box(robot):
    """A normal run, then cycles whose budget is spent (a clock that jumps): each returns
    at once with the last command scaled down, never outside the box or the limits; the run
    goes on without a violation and recovers when time is back."""
    config = ControllerConfig()
    controller = Controller(robot, config)
    plant = KinematicPlant(robot, aimed(robot, np.array([0.0015, 0.001, -0.007])))
    data = controller.new_data()
    goal = TipTarget.make(tip_in_eye(robot, plant.q) + np.array([0.5e-3, -0.3e-3, 0.0]))
    real_clock, real_wall = controller._clock, controller._wall
    previous = None
    for k in range(400):
        late = 40 <= k < 50
        controller._clock = _fake_clock(10 ** 9) if late else real_clock
        controller._wall = _fake_clock(10 ** 9) if late else real_wall  # it bounds the first
        out = controller.step(data, plant.q, goal)
        _assert_safe(robot, controller, plant.q, out.qd)
        if late:
            assert out.status == "deadline" and "before the solve" in out.message
            # deadline_scale times the previous command, or less
            assert np.linalg.norm(out.qd) <= config.deadline_scale * np.linalg.norm(previous) + 1e-15
            # no constraint row is pushed further past its bound
            ws = data.workspace
            assert np.all(ws.A @ out.qd <= np.maximum(ws.b, 0.0) + 1e-12)
        else:
            assert out.status in SOLVED, out.message
        if k == 40:
            assert np.linalg.norm(out.qd) > 0.0  # a scaled command, not a jerk to zero
        previous = out.qd
        plant.step(out.qd)
    assert np.linalg.norm(tip_in_eye(robot, plant.q) - goal.position_in_eye) < 1e-6


def test_a_slow_failing_solve_gives_the_deadline_not_a_long_retry(robot, monkeypatch):
    controller = Controller(robot)
    data = controller.new_data()
    q = aimed(robot, np.array([0.0015, 0.001, -0.007]))
    target = TipTarget.make(tip_in_eye(robot, q))
    assert controller.step(data, q, target).status == "ok"
    assert data.qp.warm
    calls = []

    def slow_failure(*problem):  # fault injected: the warm start fails after the budget
        calls.append(1)
        controller._clock = _fake_clock(10 ** 9, start_ns=2 ** 62)  # a second per reading
        controller._wall = _fake_clock(10 ** 9, start_ns=2 ** 62)  # (it bounds the first)
        return np.full(11, np.nan), False, 7

    monkeypatch.setattr(data.qp, "solve", slow_failure)
    out = controller.step(data, q, target)
    assert len(calls) == 1  # no cold retry once the budget is spent
    assert out.status == "deadline" and "after 7 warm-started iterations" in out.message
    assert out.iterations == 7
    _assert_safe(robot, controller, q, out.qd)


def _oracle(H, g, C, u, lower, upper):
    """The QP solved by qpsolvers from scratch (an independent path: its own problem set-up,
    no warm start, none of sheris.control.qp)."""
    x = qpsolvers.solve_qp(np.array(H), np.array(g), G=np.array(C), h=np.array(u),
                           lb=np.array(lower), ub=np.array(upper), solver="proxqp",
                           eps_abs=1e-9, eps_rel=0.0, max_iter=100000)
    assert x is not None
    return x


@pytest.mark.parametrize("solver", ["daqp", "proxqp", "quadprog"])
def test_every_solver_gives_the_oracle_s_solution(robot, solver):
    """Where a solver solves, it agrees with the oracle; DAQP solves every cycle (ProxQP stops
    at its cap on some jumps, quadprog's Goldfarb-Idnani reports some of these feasible
    problems inconsistent: both then a safe stop)."""
    controller = Controller(robot, ControllerConfig(solver=solver, cycle_budget=1.0))
    data, probe = controller.new_data(), controller.new_data()
    solved = 0
    for q, t in jumping_cycles(robot, 60, seed=33):
        out = controller.step(data, q, t)
        if out.status not in SOLVED:
            assert solver != "daqp" and out.status == "safe_stop" and np.all(out.qd == 0.0)
            continue
        solved += 1
        controller.build(probe, q, t)
        H, g, C, u, lower, upper = (np.array(a) for a in probe.problem)
        x = _oracle(H, g, C, u, lower, upper)
        ours = np.concatenate((out.qd / controller.speed, out.slack / 1e-3))
        cost = lambda z: 0.5 * z @ H @ z + g @ z  # noqa: E731
        # the same optimum: feasible, the same cost, the same point (strictly convex)
        assert np.all(C @ ours <= u + 1e-7) and np.all(ours >= lower - 1e-9)
        assert np.all(ours <= upper + 1e-9)
        assert cost(ours) <= cost(x) + 1e-6 * max(1.0, abs(cost(x)))
        assert np.max(np.abs(ours[:7] - x[:7])) < 1e-5
    assert solved >= (60 if solver == "daqp" else 40)


@settings(max_examples=40, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(point=st.tuples(*[st.floats(-0.009, 0.009)] * 3),
       bend=st.tuples(*[st.floats(-1.2, 1.2)] * 2),
       offset=st.tuples(*[st.floats(-3e-4, 3e-4)] * 3),
       goal=st.tuples(*[st.floats(-0.03, 0.03)] * 3),
       solver=st.sampled_from(["daqp", "proxqp", "quadprog"]))
def test_any_state_and_target_give_a_safe_command(robot, point, bend, offset, goal, solver):
    controller = _controllers(robot)[solver]
    q = aimed(robot, np.array(point))
    q[5:] = bend
    q[:3] += offset  # RCM errors up to 0.3 mm
    data = controller.new_data()
    out = controller.step(data, q, TipTarget.make(np.array(goal), [0.0, 0.0, -1.0]))
    assert out.status in SOLVED + ("safe_stop",)
    _assert_safe(robot, controller, q, out.qd)


_CONTROLLERS = {}


def _controllers(robot):
    if not _CONTROLLERS:
        for s in ("daqp", "proxqp", "quadprog"):
            _CONTROLLERS[s] = Controller(robot, ControllerConfig(solver=s))
    return _CONTROLLERS


# ---- saturation and tracking ------------------------------------------------------------------
def _ramp(robot, controller, speed, cycles):
    """The tip asked to move along x at ``speed`` (m/s) with that feed-forward velocity."""
    plant = KinematicPlant(robot, aimed(robot, np.array([0.0015, 0.001, -0.007])))
    data = controller.new_data()
    p0 = tip_in_eye(robot, plant.q)
    d = robot.forward(plant.q)[:3, 2]
    v = np.array([speed, 0.0, 0.0])
    outs = []
    for k in range(cycles):
        target = TipTarget.make(p0 + v * k * controller.config.timestep, d, v)
        out = controller.step(data, plant.q, target)
        _assert_safe(robot, controller, plant.q, out.qd)
        plant.step(out.qd)
        outs.append(out)
    return outs


def test_a_reference_at_the_tip_speed_limit_reports_saturation_and_a_growing_error(robot):
    controller = Controller(robot)
    outs = _ramp(robot, controller, controller.config.max_tip_speed, 400)
    saturated = [o for o in outs if o.saturated]
    assert saturated and all(set(o.saturated) <= set(robot.joint_names) for o in saturated)
    assert "saturated" in saturated[0].message
    # the error grows while the joints are at their box, and that is reported
    assert outs[-1].position_error > 50e-6 and outs[-1].position_error > outs[200].position_error
    assert outs[-1].tracking_lag and "tracking error growing" in outs[-1].message
    assert all(o.status == "ok" for o in outs)  # no constraint is involved: still ok


def test_a_slow_reference_is_neither_saturated_nor_lagging(robot):
    controller = Controller(robot)
    outs = _ramp(robot, controller, 1e-3, 400)
    assert not any(o.saturated for o in outs[5:]) and not any(o.tracking_lag for o in outs)
    assert outs[-1].position_error < 1e-6 and outs[-1].message == ""


# ---- references refused up front -------------------------------------------------------------
def _short_path(robot):
    p0 = np.array([0.0015, 0.001, -0.008])
    d = np.array([0.0, 0.0, -1.0])
    return Path((line(p0, p0 + np.array([2e-3, 0.0, 0.0]), d, label="x"),))


def test_a_trajectory_at_the_tip_speed_limit_is_refused_when_built(robot):
    # the reference at 1 mm/s, the controller's own tip-speed limit set to 1 mm/s
    at_limit = ControllerConfig(max_tip_speed=1e-3)
    with pytest.raises(ValueError, match=r"fast: velocity: the reference's tip speed 0\.001 m/s "
                                         r"at t = .* exceeds reference_fraction \(0\.8\) of the "
                                         r"controller's max_tip_speed \(0\.001 m/s\)"):
        build_path(robot, "fast", "", _short_path(robot), config=at_limit)
    # the same path at 1 mm/s is followable
    traj = build_path(robot, "slow", "", _short_path(robot))
    assert np.max(np.linalg.norm(traj.samples.velocity, axis=1)) <= 1e-3 * (1 + 1e-6)


def test_a_joint_trajectory_faster_than_the_box_is_refused(robot):
    t = np.arange(50) * 1e-3
    q0 = aimed(robot, np.array([0.0015, 0.001, -0.007]))
    qd = np.zeros((50, 7))
    qd[:, 5] = 0.9 * robot.velocity_limit[5]  # the snake's yaw near its limit
    q = q0 + qd * t[:, None]
    config = ControllerConfig()
    name = robot.joint_names[5]
    with pytest.raises(ValueError, match=rf"q_reference: joint {name} speed .* exceeds "
                                         r"reference_fraction"):
        Trajectory.from_joints(robot, "planned", t, q, qd, config=config)
    # without a config it is built unchecked (a planned path's plain tip reference)
    assert Trajectory.from_joints(robot, "planned", t, q, qd).duration == pytest.approx(0.049)


@pytest.mark.parametrize("field, value, match", [
    ("solver", "osqp", r"solver: must be one of \['daqp', 'proxqp', 'quadprog'\]"),
    ("cycle_clock", "cpu", r"cycle_clock: must be one of"),
    ("cycle_budget", 0.0, r"cycle_budget: must be > 0"),
    ("cycle_budget", 2.0, r"cycle_budget: must be <= 1 s"),
    ("deadline_scale", 1.0, r"deadline_scale: must lie in \[0, 1\)"),
    ("tracking_window", 0, r"tracking_window: (expected an integer|must be) >= 1"),
    ("reference_fraction", 1.5, r"reference_fraction: must lie in \(0, 1\]"),
])
def test_bad_cycle_settings_are_refused(field, value, match):
    with pytest.raises(ParameterError, match=match):
        ControllerConfig(**{field: value})
    with pytest.raises(ParameterError, match="control." + match):
        ControllerConfig.from_dict({field: value})
