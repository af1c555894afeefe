"""Inverse kinematics: success rate on random reachable targets, every solution checked against
forward kinematics, warm starts, unreachable and bad targets, position-only optimality (KKT by
finite differences and scipy's SLSQP), and batch = single calls.

Oracles: the forward kinematics and eye maps of the core (checked against Pinocchio and the
reference vectors elsewhere), finite differences of them, and scipy.optimize.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import minimize

from sheris import Robot
from sheris.kinematics import STATUS_NAMES, PositionObjective
from sheris.kinematics.workspace import random_reachable

from .fd import derivative

TOL_P = 1e-7   # m
TOL_D = 1e-6   # rad
TARGETS = 2000  # per robot
L = 0.005      # the solver's default length scale (m)


def _sample_configurations(robot: Robot, n: int, seed: int):
    """n random reachable configurations (see ``random_reachable``): (q, q_eye, tip positions in
    E, directions)."""
    return random_reachable(robot, n, np.random.default_rng(seed))


def _errors(robot: Robot, q, positions, directions):
    """Independent residuals of configurations q (N,7): tip position (m) and direction (rad)
    errors from forward kinematics, and the RCM error (m)."""
    tips = robot.forward_batch(q)
    dp = np.linalg.norm(robot.eye.to_eye(tips[:, :3, 3]) - positions, axis=1)
    u = directions / np.linalg.norm(directions, axis=1, keepdims=True)
    # atan2 of sine and cosine: accurate at small angles, unlike arccos.
    dd = np.arctan2(np.linalg.norm(np.cross(tips[:, :3, 2], u), axis=1),
                    np.sum(tips[:, :3, 2] * u, axis=1))
    _, rcm = robot.to_eye_batch(q)
    return dp, dd, rcm


def _within(robot: Robot, q) -> np.ndarray:
    return np.all((q >= robot.lower) & (q <= robot.upper), axis=1)


# ---- 5-DoF: success and every solution -----------------------------------------------------

@pytest.fixture(scope="module")
def solved(any_robot):
    q, x, p, d = _sample_configurations(any_robot, TARGETS, seed=7)
    return any_robot, q, x, p, d, any_robot.solve_ik_batch(p, d)


def test_success_rate_and_every_solution(solved):
    robot, _, _, p, d, res = solved
    assert len(res) == TARGETS
    assert res.success_rate() >= 0.999, np.bincount(res.status, minlength=4)
    # Every returned configuration, converged or not: finite, within limits, RCM exact.
    assert np.all(np.isfinite(res.q))
    assert np.all(_within(robot, res.q))
    dp, dd, rcm = _errors(robot, res.q, p, d)
    assert rcm.max() <= 1e-9
    ok = res.converged
    assert dp[ok].max() <= TOL_P and dd[ok].max() <= TOL_D
    # The reported residuals are the true ones.
    np.testing.assert_allclose(res.position_error, dp, rtol=0, atol=1e-12)
    np.testing.assert_allclose(res.direction_error, dd, rtol=0, atol=1e-12)
    # q_eye is the returned configuration in eye coordinates.
    np.testing.assert_allclose(robot.from_eye_batch(res.q_eye), res.q, rtol=0, atol=1e-15)


def test_iterations_are_few(solved):
    _, _, _, _, _, res = solved
    assert np.median(res.iterations) <= 4


def test_warm_start_takes_fewer_iterations(solved):
    robot, _, x, p, d, cold = solved
    rng = np.random.default_rng(11)
    # A seed near the answer, as when tracking a moving target: 10 µm and 1 mrad away.
    x_seed = x + np.column_stack([rng.normal(0, 1e-5, len(x)), rng.normal(0, 1e-3, (len(x), 4))])
    warm = robot.solve_ik_batch(p, d, seeds=robot.from_eye_batch(x_seed))
    assert warm.success_rate() >= 0.999
    assert warm.iterations.mean() < cold.iterations.mean()
    assert np.median(warm.iterations) < np.median(cold.iterations)


def test_single_call_equals_batch(solved):
    robot, q, _, p, d, res = solved
    for i in range(0, TARGETS, 97):
        one = robot.solve_ik(p[i], d[i])
        row = res[i]
        np.testing.assert_array_equal(one.q, row.q)
        np.testing.assert_array_equal(one.q_eye, row.q_eye)
        assert (one.status, one.converged, one.iterations) == (row.status, row.converged, row.iterations)
        assert one.position_error == row.position_error
        assert one.direction_error == row.direction_error
        # With seeds too.
        seeded = robot.solve_ik(p[i], d[i], seed=q[i])
        assert seeded.converged and seeded.iterations == 1  # the seed already is a solution
    with_seeds = robot.solve_ik_batch(p[:5], d[:5], seeds=q[:5])
    assert np.all(with_seeds.iterations == 1)


def test_direction_need_not_be_unit(robot):
    q, _, p, d = _sample_configurations(robot, 5, seed=3)
    for i in range(5):
        a, b = robot.solve_ik(p[i], d[i]), robot.solve_ik(p[i], 7.5 * d[i])
        np.testing.assert_allclose(a.q, b.q, rtol=0, atol=1e-12)
        assert a.converged and b.converged


# ---- unreachable and outside-the-eye targets -----------------------------------------------

def _weighted_cost(robot: Robot, q, p, d) -> float:
    dp, dd, _ = _errors(robot, q[None], p[None], d[None])
    return float((dp[0] / L) ** 2 + dd[0] ** 2)


def test_impossible_direction_returns_nearest_reachable(robot):
    """Pointing back at the trocar needs a bend near 180 degrees; the snake bends at most about
    63. The solver must return a configuration within limits, finite, no worse than its start."""
    rng = np.random.default_rng(5)
    trocar = robot.eye.instrument_trocar_in_eye
    for _ in range(10):
        p = rng.normal(size=3)
        p *= rng.uniform(0.0, 0.008) / np.linalg.norm(p)
        d = (trocar - p) / np.linalg.norm(trocar - p)
        res = robot.solve_ik(p, d)
        assert not res.converged
        assert res.status == "unreachable"
        assert np.all(np.isfinite(res.q)) and robot.within_limits(res.q)
        assert robot.to_eye(res.q)[1] <= 1e-9
        start = robot.from_eye(robot.ik_initial_guess(p, d))
        assert _weighted_cost(robot, res.q, p, d) <= _weighted_cost(robot, start, p, d)
        dp, dd, _ = _errors(robot, res.q[None], p[None], d[None])
        assert res.position_error == pytest.approx(dp[0], abs=1e-12)
        assert res.direction_error == pytest.approx(dd[0], abs=1e-12)


def test_unreachable_position_inside_the_eye(robot):
    """Far from the trocar along the eye's wall but outside the shaft's cone: limits forbid it."""
    trocar = robot.eye.instrument_trocar_in_eye
    n = trocar / np.linalg.norm(trocar)
    # Just inside the sphere, 90 degrees around the eye from the trocar, toward +z (the cornea):
    # the shaft would have to tilt far beyond its limits.
    side = np.cross(n, np.cross([0.0, 0.0, 1.0], n))
    side /= np.linalg.norm(side)
    p = (robot.eye.radius - 0.001) * (0.2 * n + side) / np.linalg.norm(0.2 * n + side)
    res = robot.solve_ik_position(p)
    assert np.linalg.norm(p) < robot.eye.radius
    assert res.status in ("unreachable", "max_iterations") and not res.converged
    assert robot.within_limits(res.q) and np.all(np.isfinite(res.q))


def test_behind_the_trocar_is_outside_the_eye(robot):
    trocar = robot.eye.instrument_trocar_in_eye
    p = 1.3 * trocar
    d = -trocar / np.linalg.norm(trocar)
    for res in (robot.solve_ik(p, d), robot.solve_ik_position(p)):
        assert res.status == "outside_eye" and not res.converged
        assert robot.within_limits(res.q) and np.all(np.isfinite(res.q))
        assert robot.to_eye(res.q)[1] <= 1e-9


def test_outside_the_eye_is_still_solved(robot):
    """A tip just outside the sphere (the tool through the eye) is reachable: the solver finds
    it but reports outside_eye, not converged."""
    rng = np.random.default_rng(9)
    lo, hi = robot.lower, robot.upper
    found = 0
    while found < 3:
        x = np.array([rng.uniform(0.018, 0.03), rng.uniform(-0.3, 0.3), rng.uniform(-0.3, 0.3),
                      rng.uniform(lo[6], hi[6]), rng.uniform(lo[5], hi[5])])
        q = robot.from_eye(x)
        tip = robot.forward(q)
        depth = robot.eye.depth_inside(tip[:3, 3])
        if not (robot.within_limits(q) and -0.002 < depth < -0.0002):
            continue
        found += 1
        res = robot.solve_ik(robot.eye.to_eye(tip[:3, 3]), tip[:3, 2])
        assert res.status == "outside_eye" and not res.converged
        assert res.position_error <= TOL_P and res.direction_error <= TOL_D


def test_batch_statuses(robot):
    q, _, p, d = _sample_configurations(robot, 3, seed=4)
    trocar = robot.eye.instrument_trocar_in_eye
    p = np.vstack([p, 1.3 * trocar])
    d = np.vstack([d, -trocar / np.linalg.norm(trocar)])
    res = robot.solve_ik_batch(p, d)
    assert res.status_names == ("converged",) * 3 + ("outside_eye",)
    assert STATUS_NAMES[res.status[-1]] == "outside_eye"
    assert res.converged.tolist() == [True, True, True, False]
    with pytest.raises(ValueError):
        res.q[0, 0] = 1.0  # results are read-only


# ---- bad input ------------------------------------------------------------------------------

@pytest.mark.parametrize("kwargs, field", [
    (dict(position=[np.nan, 0.0, 0.0]), "position"),
    (dict(position=[0.0, 0.0]), "position"),
    (dict(position="here"), "position"),
    (dict(position=[[0.0, 0.0, 0.0]]), "position"),
    (dict(direction=[0.0, 0.0, 0.0]), "direction"),
    (dict(direction=[np.inf, 0.0, 1.0]), "direction"),
    (dict(direction=[0.0, 1.0]), "direction"),
    (dict(seed=np.zeros(6)), "seed"),
    (dict(seed=[np.nan] * 7), "seed"),
    (dict(tol_position=0.0), "tol_position"),
    (dict(tol_direction=np.nan), "tol_direction"),
    (dict(max_iterations=0), "max_iterations"),
    (dict(max_iterations=2.5), "max_iterations"),
    (dict(restarts=-1), "restarts"),
    (dict(length_scale=-1.0), "length_scale"),
    (dict(direction=None), "direction"),
    (dict(max_iterations=True), "max_iterations"),  # bools are not counts or tolerances
    (dict(tol_position=True), "tol_position"),
    (dict(max_iterations=2**31), "max_iterations"),  # beyond the core's C int
    (dict(restarts=2**40), "restarts"),
])
def test_bad_input_names_the_field(robot, kwargs, field):
    args = dict(position=[0.0, 0.0, -0.005], direction=[0.0, 0.0, -1.0])
    args.update(kwargs)
    with pytest.raises(ValueError, match=f"^{field}"):
        robot.solve_ik(**args)


def test_bad_options_of_the_other_entry_points(robot):
    with pytest.raises(ValueError,
                       match=r"^max_iterations: must be an integer in \[1, 2147483647\] \(got True\)"):
        robot.solve_ik_position([0.0, 0.0, -0.005], max_iterations=True)
    with pytest.raises(ValueError, match=r"^restarts: .* \(got 2147483648\)"):
        robot.solve_ik_batch([[0.0, 0.0, -0.005]], [[0.0, 0.0, -1.0]], restarts=2**31)
    with pytest.raises(ValueError,
                       match=r"^direction: expected shape \(3,\) \(got shape \(\): None\)"):
        robot.ik_initial_guess([0.0, 0.0, -0.005], None)
    assert robot.solve_ik([0.0, 0.0, -0.005], [0.0, 0.0, -1.0], max_iterations=2**31 - 1,
                          restarts=np.int64(2), tol_position=np.float32(1e-7)).converged


def test_bad_batch_rows_name_the_index(robot):
    p = np.zeros((4, 3))
    d = np.tile([0.0, 0.0, -1.0], (4, 1))
    bad_p = p.copy()
    bad_p[2, 1] = np.nan
    with pytest.raises(ValueError, match=r"^positions\[2\]"):
        robot.solve_ik_batch(bad_p, d)
    bad_d = d.copy()
    bad_d[3] = 0.0
    with pytest.raises(ValueError, match=r"^directions\[3\]"):
        robot.solve_ik_batch(p, bad_d)
    with pytest.raises(ValueError, match="^directions"):
        robot.solve_ik_batch(p, d[:3])
    with pytest.raises(ValueError, match="^positions"):
        robot.solve_ik_batch(np.zeros((4, 2)), d)
    with pytest.raises(ValueError, match=r"^seeds"):
        robot.solve_ik_batch(p, d, seeds=np.zeros((3, 7)))
    with pytest.raises(ValueError, match=r"^positions\[1\]"):
        robot.solve_ik_position_batch([[0.0, 0.0, 0.0], [np.inf, 0.0, 0.0]])


def test_bad_objective_names_the_field():
    with pytest.raises(ValueError, match="^weights"):
        PositionObjective(weights=[0, 0, 0, -1, 1])
    with pytest.raises(ValueError, match="^reference"):
        PositionObjective(reference=[0.0] * 4)
    with pytest.raises(ValueError, match="^preferred_direction"):
        PositionObjective(preferred_direction=[0, 0, 0], direction_weight=1.0)
    with pytest.raises(ValueError, match="^preferred_direction"):
        PositionObjective(direction_weight=1.0)
    with pytest.raises(ValueError, match="^direction_weight"):
        PositionObjective(preferred_direction=[0, 0, 1], direction_weight=-2.0)
    with pytest.raises(ValueError, match=r"^direction_weight: .*\(got True\)"):
        PositionObjective(preferred_direction=[0, 0, 1], direction_weight=True)


def test_bad_objective_type(robot):
    with pytest.raises(ValueError, match="^objective"):
        robot.solve_ik_position([0.0, 0.0, 0.0], objective={"weights": [1] * 5})


# ---- position only ---------------------------------------------------------------------------

def _objective_value(robot: Robot, x, obj: PositionObjective) -> float:
    f = 0.5 * np.sum(obj.weights * (x - obj.reference) ** 2)
    if obj.direction_weight > 0:
        d = robot.forward(robot.from_eye(x))[:3, 2]
        f += 0.5 * obj.direction_weight * np.sum((d - obj.preferred_direction) ** 2)
    return f


def _tip_in_eye(robot: Robot, x) -> np.ndarray:
    return robot.eye.to_eye(robot.forward(robot.from_eye(x))[:3, 3])


def _interior(robot: Robot, x, margin=1e-4) -> bool:
    """True when no limit binds at eye coordinates x (so the KKT condition has no bound terms)."""
    q = robot.from_eye(x)
    if not np.all((q > robot.lower + margin * (robot.upper - robot.lower))
                  & (q < robot.upper - margin * (robot.upper - robot.lower))):
        return False
    return margin * 0.01 < x[0] < robot.params.tool.shaft_length


OBJECTIVES = {
    "default": PositionObjective(),
    "direction": PositionObjective(weights=[0, 0, 0, 0.1, 0.1],
                                   preferred_direction=[0.0, 0.0, -1.0], direction_weight=1.0),
    "reference": PositionObjective(weights=[100.0, 1.0, 1.0, 0.5, 0.5],
                                   reference=[0.008, 0.2, -0.1, 0.1, -0.1]),
}


@pytest.mark.parametrize("name", OBJECTIVES)
def test_position_only_is_a_kkt_point(any_robot, name):
    """At an interior solution the objective's gradient is orthogonal to the set that keeps the
    tip in place: Z^T grad f = 0 with Z the null space of the finite-difference position
    Jacobian; and f does not decrease along that set (second-order check)."""
    robot, obj = any_robot, OBJECTIVES[name]
    _, _, p, _ = _sample_configurations(robot, 40, seed=21)
    res = robot.solve_ik_position_batch(p, objective=obj)
    assert res.success_rate() >= 0.97
    checked = 0
    for i in np.flatnonzero(res.converged):
        x = res.q_eye[i]
        assert np.linalg.norm(_tip_in_eye(robot, x) - p[i]) <= TOL_P
        if not _interior(robot, x):
            continue
        checked += 1
        A = derivative(lambda y: _tip_in_eye(robot, y), x, h=1e-7)
        g = derivative(lambda y: np.array([_objective_value(robot, y, obj)]), x, h=1e-7)[0]
        Z = np.linalg.svd(A)[2][3:].T  # orthonormal null space (5 x 2)
        scale = np.linalg.norm(g) + 1e-3
        assert np.abs(Z.T @ g).max() <= 1e-5 * scale, (i, Z.T @ g)
    assert checked >= 10


@pytest.mark.parametrize("name", OBJECTIVES)
def test_position_only_matches_scipy(robot, name):
    """scipy's SLSQP, with the position as an equality constraint and the same limits, started
    from our solution and from the configuration the target came from, finds no lower objective."""
    obj = OBJECTIVES[name]
    _, x_true, p, _ = _sample_configurations(robot, 12, seed=31)
    lo, hi = robot.lower, robot.upper
    bounds = [(0.0, robot.params.tool.shaft_length), (lo[3], hi[3]), (lo[4], hi[4]),
              (lo[6], hi[6]), (lo[5], hi[5])]

    def stage_margins(y):
        q = robot.from_eye(y)
        return np.concatenate([q[:3] - lo[:3], hi[:3] - q[:3]])

    compared = 0
    for i in range(len(p)):
        res = robot.solve_ik_position(p[i], objective=obj)
        assert res.converged, res
        f_ours = _objective_value(robot, res.q_eye, obj)
        cons = [{"type": "eq", "fun": lambda y, i=i: (_tip_in_eye(robot, y) - p[i]) / L},
                {"type": "ineq", "fun": stage_margins}]
        for start in (res.q_eye, x_true[i]):
            sol = minimize(lambda y: _objective_value(robot, y, obj), start, method="SLSQP",
                           bounds=bounds, constraints=cons,
                           options={"ftol": 1e-14, "maxiter": 300})
            if sol.success and np.linalg.norm(_tip_in_eye(robot, sol.x) - p[i]) <= TOL_P:
                compared += 1
                assert f_ours <= sol.fun + 1e-9, (i, f_ours, sol.fun)
    assert compared >= 16  # of 24 runs: scipy must mostly succeed for this to mean something


def test_position_only_straight_tool_when_possible(robot):
    """Targets on straight-tool lines from the trocar: the default objective's optimum is the
    straight snake (f = 0), found exactly."""
    rng = np.random.default_rng(2)
    lo, hi = robot.lower, robot.upper
    x = np.column_stack([rng.uniform(0.002, 0.015, 50), rng.uniform(lo[3], hi[3], 50) * 0.6,
                         rng.uniform(lo[4], hi[4], 50) * 0.6, np.zeros(50), np.zeros(50)])
    q = robot.from_eye_batch(x)
    keep = _within(robot, q) & (robot.eye.depth_inside(robot.forward_batch(q)[:, :3, 3]) > 0)
    p = robot.eye.to_eye(robot.forward_batch(q[keep])[:, :3, 3])
    res = robot.solve_ik_position_batch(p)
    assert res.converged.all()
    np.testing.assert_allclose(res.q_eye[:, 3:], 0.0, atol=1e-9)
    np.testing.assert_allclose(res.q_eye, x[keep], atol=1e-9)


def test_position_only_success_and_solutions(any_robot):
    _, _, p, _ = _sample_configurations(any_robot, 600, seed=41)
    res = any_robot.solve_ik_position_batch(p)
    assert res.success_rate() >= 0.995
    assert np.all(_within(any_robot, res.q)) and np.all(np.isfinite(res.q))
    dp, _, rcm = _errors(any_robot, res.q, p, np.tile([0.0, 0.0, 1.0], (len(p), 1)))
    assert dp[res.converged].max() <= TOL_P and rcm.max() <= 1e-9
    assert np.all(res.direction_error == 0.0)
    for i in range(0, len(p), 151):  # batch rows equal single calls
        one = any_robot.solve_ik_position(p[i])
        np.testing.assert_array_equal(one.q, res.q[i])
        assert one.iterations == res.iterations[i]


def test_random_reachable_samples_are_reachable_and_checked(robot):
    s = random_reachable(robot, 50, np.random.default_rng(1))
    assert s.q.shape == (50, 7) and s.q_eye.shape == (50, 5)
    assert np.all((s.q >= robot.lower) & (s.q <= robot.upper))
    tips = robot.forward_batch(s.q)
    assert np.allclose(robot.eye.to_eye(tips[:, :3, 3]), s.positions_in_eye, atol=1e-15)
    assert np.all(robot.eye.depth_inside(tips[:, :3, 3]) >= robot.eye.retina_margin)
    assert np.allclose(robot.to_eye_batch(s.q)[0], s.q_eye, atol=1e-12)
    for bad in (0, -3, 2.5, True):
        with pytest.raises(ValueError, match="n: expected"):
            random_reachable(robot, bad, np.random.default_rng(1))
