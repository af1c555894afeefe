"""Bad input to the kinematics API: a ``ValueError`` naming the argument and the value, never
NaN or a crash."""

from __future__ import annotations

import numpy as np
import pytest

SINGLE = [("forward", "q", 7), ("link_frames", "q", 7), ("jacobian", "q", 7),
          ("to_eye", "q", 7), ("eye_jacobian", "q", 7), ("rcm_error_vector", "q", 7),
          ("within_limits", "q", 7), ("from_eye", "q_eye", 5),
          ("from_eye_jacobian", "q_eye", 5), ("tip_jacobian_eye", "q_eye", 5)]
BATCH = [("forward_batch", "q", 7), ("link_frames_batch", "q", 7), ("jacobian_batch", "q", 7),
         ("to_eye_batch", "q", 7), ("from_eye_batch", "q_eye", 5)]


@pytest.mark.parametrize("method, field, n", SINGLE, ids=[m for m, _, _ in SINGLE])
def test_single_inputs(robot, method, field, n):
    f = getattr(robot, method)
    bad_nan = np.zeros(n)
    bad_nan[2] = np.nan
    with pytest.raises(ValueError, match=rf"^{field}: must be finite \(got \[0\.0, 0\.0, nan"):
        f(bad_nan)
    with pytest.raises(ValueError, match=rf"^{field}: must be finite .*inf"):
        f(np.full(n, np.inf))
    with pytest.raises(ValueError, match=rf"^{field}: expected shape \({n},\) \(got shape \({n + 1},\)"):
        f(np.zeros(n + 1))
    with pytest.raises(ValueError, match=rf"^{field}: expected shape \({n},\) \(got shape \(1, {n}\)"):
        f(np.zeros((1, n)))
    with pytest.raises(ValueError, match=rf"^{field}: expected {n} numbers \(got 'abc'\)"):
        f("abc")
    with pytest.raises(ValueError, match=rf"^{field}: must be finite"):  # numpy reads None as nan
        f([0.0] * (n - 1) + [None])


@pytest.mark.parametrize("method, field, n", BATCH, ids=[m for m, _, _ in BATCH])
def test_batch_inputs(robot, method, field, n):
    f = getattr(robot, method)
    Q = np.zeros((4, n))
    Q[2, 1] = np.nan
    with pytest.raises(ValueError, match=rf"^{field}\[2\]: must be finite \(got \[0\.0, nan"):
        f(Q)
    with pytest.raises(ValueError, match=rf"^{field}: expected shape \(N, {n}\) \(got shape \({n},\)\)"):
        f(np.zeros(n))
    with pytest.raises(ValueError, match=rf"^{field}: expected shape \(N, {n}\) \(got shape \(3, {n + 2}\)\)"):
        f(np.zeros((3, n + 2)))
    with pytest.raises(ValueError, match=rf"^{field}: expected an \(N, {n}\) array of numbers"):
        f([["x"] * n])


def test_empty_batch(robot):
    assert robot.forward_batch(np.zeros((0, 7))).shape == (0, 4, 4)
    assert robot.jacobian_batch(np.zeros((0, 7))).shape == (0, 6, 7)


def test_lists_accepted(robot):
    q = [0.0, 0.0, 0.0, 0.1, 0.2, 0.3, 0.4]
    np.testing.assert_array_equal(robot.forward(q), robot.forward(np.array(q)))


def test_within_limits(robot):
    assert robot.within_limits(np.zeros(7))
    q = robot.upper.copy()
    assert robot.within_limits(q)
    q[4] += 1e-9
    assert not robot.within_limits(q)
    assert robot.within_limits(q, tol=1e-8)


def test_limit_arrays_read_only(robot):
    for a in (robot.lower, robot.upper, robot.velocity_limit, robot.acceleration_limit):
        with pytest.raises(ValueError):
            a[0] = 1.0


def test_checks_exact_at_the_edges():
    # The finiteness test sums the vector: a finite sum that overflows must still pass, and
    # +inf and -inf (whose sum is NaN) or a lone NaN must still fail, single and batched.
    from sheris.kinematics import checks
    huge = np.array([1.7e308, 1.7e308, -1e308, 1e308, 0.0, 1e-320, -0.0])
    np.testing.assert_array_equal(checks.vector("q", huge, 7), huge)
    np.testing.assert_array_equal(checks.batch("q", huge[None], 7), huge[None])
    for bad in ([np.inf, -np.inf], [np.nan, 0.0], [1.7e308, np.nan], [-np.inf, 1.0]):
        v = np.zeros(7)
        v[:2] = bad
        with pytest.raises(ValueError, match=r"^q: must be finite"):
            checks.vector("q", v, 7)
        rows = np.zeros((3, 7))
        rows[1] = v
        with pytest.raises(ValueError, match=r"^q\[1\]: must be finite"):
            checks.batch("q", rows, 7)


TEXT_AND_BOOLS = [["0", "0", "0", "0", "0", "0", "0"], np.array(["0"] * 7),
                  np.zeros(7, dtype=bool), [False] * 7, np.array([b"0"] * 7)]


@pytest.mark.parametrize("value", TEXT_AND_BOOLS, ids=["str list", "str array", "bool array",
                                                      "bool list", "bytes array"])
def test_text_and_bools_are_not_numbers(robot, value):
    """numpy would read "0" and False as 0.0: the API refuses them, naming the field, single
    (a TipTarget and the kinematics) and batched alike."""
    from sheris.control import TipTarget
    from sheris.kinematics import checks

    with pytest.raises(ValueError, match=r"^q: expected 7 numbers"):
        robot.forward(value)
    with pytest.raises(ValueError, match=r"^q: expected an \(N, 7\) array of numbers"):
        robot.forward_batch([value, value])
    with pytest.raises(ValueError, match=r"^velocity_in_eye: expected 3 numbers"):
        TipTarget(np.zeros(3), velocity_in_eye=value[:3])
    # numbers of every kind still convert: ints, numpy scalars, number objects
    from fractions import Fraction
    for ok in ([0] * 7, np.zeros(7, dtype=np.int32), [np.float32(0)] * 7, [Fraction(0)] * 7):
        np.testing.assert_array_equal(checks.vector("q", ok, 7), np.zeros(7))
        np.testing.assert_array_equal(checks.batch("q", [ok], 7), np.zeros((1, 7)))


def test_numbers_hidden_among_non_numbers_are_refused(robot):
    """What numpy would still convert: one bool among floats (numpy makes a float array of
    them), object arrays of text or bools, and ints beyond a float's range (OverflowError)."""
    from sheris.kinematics import checks

    q = [0.0] * 7
    for bad in ([True] + q[1:], [np.True_] + q[1:], np.array(["1"] * 7, dtype=object),
                np.array([True] * 7, dtype=object), [10 ** 400] + q[1:]):
        assert checks.floats(bad) is None
        with pytest.raises(ValueError, match=r"^q: expected 7 numbers"):
            robot.forward(bad)
        with pytest.raises(ValueError, match=r"^q: expected an \(N, 7\)"):
            robot.forward_batch([bad])
    with pytest.raises(ValueError, match=r"^tol: "):
        robot.within_limits(np.zeros(7), tol=10 ** 400)


def test_ik_refuses_text_and_bools_before_converting(robot):
    p, d = [0.0015, 0.001, -0.007], [0.0, 0.0, -1.0]
    cases = ((lambda: robot.solve_ik([str(v) for v in p], d), "position"),
             (lambda: robot.solve_ik(p, [False, False, True]), "direction"),
             (lambda: robot.solve_ik(p, d, np.array(["0"] * 7)), "seed"),
             (lambda: robot.solve_ik(p, d, tol_position=np.True_), "tol_position"),
             (lambda: robot.solve_ik_position([str(v) for v in p]), "position"),
             (lambda: robot.solve_ik(np.array(p, dtype=complex), d), "position"))
    for call, field in cases:
        with pytest.raises(ValueError, match=f"^{field}: "):
            call()
    assert robot.solve_ik(p, d).status == "converged"


def test_the_eye_s_point_maps_check_their_points(robot):
    """EyeGeometry.to_eye, to_base and depth_inside took anything numpy broadcasts: None gave
    NaN, text and bools became numbers, a wrong length numpy's broadcast error."""
    eye = robot.eye
    for bad in (None, "abc", [True] * 3, [1.0, 2.0], np.zeros((2, 4)), [np.nan, 0.0, 0.0], {}):
        for call, field in ((eye.to_eye, "p_in_base"), (eye.to_base, "p_in_eye"),
                            (eye.depth_inside, "p_in_base")):
            with pytest.raises(ValueError, match=f"^{field}: "):
                call(bad)
    points = np.array([[0.0, 0.0, 0.0], [0.001, -0.002, 0.003]])
    np.testing.assert_allclose(eye.to_base(eye.to_eye(points)), points, rtol=0, atol=1e-17)
    assert eye.depth_inside(eye.centre_in_base) == eye.radius


@pytest.mark.parametrize("tol", [-1e-9, np.nan, np.inf, "x", None, True])
def test_within_limits_bad_tolerance(robot, tol):
    with pytest.raises(ValueError, match=r"^tol: must be a finite number >= 0 \(got "):
        robot.within_limits(np.zeros(7), tol)
