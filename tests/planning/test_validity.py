"""Validity checks against an independent brute-force oracle and on the error paths.

The oracle samples the instrument's axis densely (the shaft inside the eye, found from the tool
frame and the trocar, and every link between successive frames of ``link_frames``), and measures
each point's distance to the lens (exact point-ellipsoid distance by bisection), to the light
pipe's axis and to the line of sight (dense samples, KD-tree).
"""

import numpy as np
import pytest
from scipy.spatial import cKDTree

from sheris.planning import CHECKS, ValidityChecker, ValidityOptions

from .conftest import LENS_BEHIND, LENS_FRONT, ellipsoid_distance, eye_samples

SPACING = 1e-5  # m between oracle samples on the instrument's axis
FINE = 2e-6     # m between samples of the light pipe's axis and of the line of sight


def _dense(a, b, spacing):
    n = max(int(np.ceil(np.linalg.norm(b - a) / spacing)), 1)
    t = np.linspace(0.0, 1.0, n + 1)[:, None]
    return a + t * (b - a)


_PIPE = {}


def _pipe_tree(eye):
    key = tuple(eye.light_pipe_trocar_in_base) + tuple(eye.light_pipe_tip_in_base)
    if key not in _PIPE:
        _PIPE[key] = cKDTree(_dense(eye.light_pipe_trocar_in_base, eye.light_pipe_tip_in_base,
                                    FINE))
    return _PIPE[key]


def oracle(robot, checker, q):
    """Brute-force margins (m) of one configuration: retina, lens, light pipe, line of sight."""
    o, eye, p = checker.options, robot.eye, robot.params
    frames = robot.link_frames(q)
    names = robot.frame_names
    tool, base = frames[names.index("tool")], frames[names.index("snake_base")]
    u = tool[:3, 2]
    s = eye.instrument_trocar_in_base
    foot = tool[:3, 3] + np.dot(s - tool[:3, 3], u) * u
    pts, radius = [], []
    if np.dot(base[:3, 3] - foot, u) > 0.0:  # the part of the shaft inside the eye
        shaft = _dense(foot, base[:3, 3], SPACING)
        pts.append(shaft)
        radius.append(np.full(len(shaft), p.tool.shaft_radius))
    chain = frames[names.index("snake_base"):, :3, 3]
    for a, b in zip(chain[:-1], chain[1:]):
        link = _dense(a, b, SPACING)
        pts.append(link)
        radius.append(np.full(len(link), p.snake.radius))
    pts, radius = np.vstack(pts), np.concatenate(radius)
    tip = chain[-1]
    retina = checker.inner_radius - np.linalg.norm(tip - eye.centre_in_base)
    d, inside = ellipsoid_distance(pts, eye.lens_centre_in_base, eye.lens_semi_axes)
    lens = -1.0 if inside.any() else np.min(d - radius) - o.lens_margin
    pipe = np.min(_pipe_tree(eye).query(pts)[0] - radius) - eye.light_pipe_radius - o.light_pipe_margin
    ray = tip - eye.light_pipe_tip_in_base
    keep = max(np.linalg.norm(ray) - o.sight_exclusion, 0.0) / np.linalg.norm(ray)
    sight_tree = cKDTree(_dense(eye.light_pipe_tip_in_base, eye.light_pipe_tip_in_base + keep * ray,
                                FINE))
    sight = np.min(sight_tree.query(pts)[0] - radius) - o.sight_margin
    return {"retina": retina, "lens": lens, "light_pipe": pipe, "line_of_sight": sight}


@pytest.fixture(scope="module")
def probe(robot, checker, motion):
    """Configurations near each obstacle and some at random, with the checker's reports."""
    x = eye_samples(robot, motion, 4000, seed=11)
    rep = checker.check_eye(x, exact=True)
    rng = np.random.default_rng(12)
    pick = []
    for name in ("lens", "light_pipe", "line_of_sight"):
        near = np.flatnonzero(np.abs(rep.checks[name].margin) < 1.5e-3)
        pick += list(rng.choice(near, size=min(25, len(near)), replace=False))
    pick += list(rng.choice(np.flatnonzero(rep.valid), size=15, replace=False))
    x = x[np.array(pick)]
    return x, checker.check_eye(x, exact=True), checker.check_eye(x)


def test_margins_match_the_brute_force_oracle(robot, checker, probe):
    x, exact, fast = probe
    for i in range(len(x)):
        truth = oracle(robot, checker, exact.q[i])
        for name, value in truth.items():
            got = exact.checks[name].margin[i]
            if name == "lens" and value == -1.0:  # the axis enters the lens
                assert got < -checker.radii[1], (i, name)
                continue
            # conservative, and tight: the oracle overestimates by up to 6 um (its sampling),
            # the checker's snake capsules are grown by a few um
            assert got <= value + 3e-6, (i, name, got, value)
            assert got >= value - 2e-5, (i, name, got, value)
            # without exact=True, margins are lower bounds, exact within the refine band
            low = fast.checks[name].margin[i]
            assert low <= got + 1e-12
            if got < checker.options.refine_band:
                assert low == pytest.approx(got, abs=1e-9)


def test_oracle_on_a_robot_with_offsets(offset_robot):
    """Random offsets between SHER's axes change the chain, not the checks."""
    checker = ValidityChecker(offset_robot)
    from sheris.planning import MotionChecker

    x = eye_samples(offset_robot, MotionChecker(checker), 3000, seed=14)
    rep = checker.check_eye(x, exact=True)
    near = np.zeros(len(x), dtype=bool)
    for name in ("lens", "light_pipe", "line_of_sight"):
        near |= np.abs(rep.checks[name].margin) < 1.5e-3
    idx = np.flatnonzero(near & rep.checks["joint_limits"].ok)[:20]
    assert len(idx) == 20
    for i in idx:
        truth = oracle(offset_robot, checker, rep.q[i])
        for name, value in truth.items():
            got = rep.checks[name].margin[i]
            if name == "lens" and value == -1.0:
                assert got < -checker.radii[1]
            else:
                assert value - 2e-5 <= got <= value + 3e-6, (i, name, got, value)


def test_probe_covers_passing_and_failing_cases(checker, probe):
    x, exact, fast = probe
    # near the obstacles, the verdict-only path (grown-ellipsoid shortcut, snake ball) agrees
    assert np.array_equal(checker.valid_eye(x), exact.valid)
    assert np.array_equal(fast.valid, exact.valid)
    for name in ("lens", "light_pipe", "line_of_sight"):
        ok = exact.checks[name].ok
        assert ok.any() and (~ok).any(), name


def test_verdicts_do_not_depend_on_the_path_taken(robot, checker, motion):
    x = eye_samples(robot, motion, 3000, seed=13)
    exact = checker.check_eye(x, exact=True).valid
    assert np.array_equal(checker.check_eye(x).valid, exact)
    assert np.array_equal(checker.valid_eye(x), exact)
    assert np.array_equal(checker.check_q(robot.from_eye_batch(x)).valid, exact)
    assert 0.05 < exact.mean() < 0.95


def test_joint_limits_and_rcm(robot, checker):
    q = robot.from_eye(LENS_BEHIND)
    assert checker.check_q(q[None]).valid[0]
    beyond = q.copy()
    beyond[5] = robot.upper[5] + 0.01  # snake yaw past its limit
    rep = checker.check_q(beyond[None])
    c = rep.checks["joint_limits"]
    assert not c.ok[0] and c.parts[c.worst[0]] == "snake_yaw"
    assert c.margin[0, 5] == pytest.approx(-0.01, abs=2e-9)
    assert rep.failed(0)[0] == "joint_limits"
    assert "joint_limits: snake_yaw short by 0.01 rad" in rep.reasons(0)
    assert c.units[:3] == ("m", "m", "m") and c.units[3:] == ("rad",) * 4
    # a shaft that misses the trocar: the RCM error from the tool frame's line
    off = q.copy()
    off[0] += 2e-4
    frame = robot.link_frames(off)[robot.frame_names.index("tool")]
    r = robot.eye.instrument_trocar_in_base - frame[:3, 3]
    err = np.linalg.norm(r - np.dot(r, frame[:3, 2]) * frame[:3, 2])
    rep = checker.check_q(off[None])
    assert not rep.checks["rcm"].ok[0]
    assert rep.checks["rcm"].margin[0] == pytest.approx(checker.options.rcm_tolerance - err,
                                                          abs=1e-12)
    assert any(line.startswith("rcm:") for line in rep.reasons(0))


def test_insertion_keeps_the_trocar_on_the_rigid_shaft(robot, checker):
    shallow = LENS_FRONT.copy()
    shallow[0] = -3e-4  # the snake would bend inside the trocar
    rep = checker.check_eye(np.vstack((LENS_FRONT, shallow)))
    assert rep.checks["insertion"].margin == pytest.approx([LENS_FRONT[0], -3e-4])
    assert list(rep.valid) == [True, False] and rep.failed(1) == ("insertion",)
    assert not checker.valid_eye(shallow[None])[0]
    deep = LENS_BEHIND.copy()
    deep[0] = robot.params.tool.shaft_length + 1e-3
    assert checker.check_eye(deep[None]).checks["insertion"].margin[0] == pytest.approx(-1e-3)


def test_reasons_say_which_check_and_how_much(robot, checker):
    inside_lens = 0.5 * (LENS_FRONT + LENS_BEHIND) + np.array([0, 0, 0.05, 0, 0])
    rep = checker.check_eye(np.vstack((LENS_FRONT, inside_lens)))
    assert rep.valid[0] and rep.reasons(0) == [] and rep.first_invalid() == 1
    assert "lens" in rep.failed(1)
    line = [r for r in rep.reasons(1) if r.startswith("lens:")][0]
    assert "short by" in line and line.endswith(" m")
    assert set(rep.checks) == set(CHECKS)
    margins = rep.min_margins()
    assert margins["lens"] < 0.0 and set(margins) == set(CHECKS) - {"joint_limits"}


def test_retina_margin_tracks_the_tip(robot, checker):
    deep = LENS_BEHIND.copy()
    rep = checker.check_eye(np.vstack([deep + [k * 1e-3, 0, 0, 0, 0] for k in range(0, 30, 3)]))
    tips = robot.forward_batch(rep.q)[:, :3, 3]
    expected = checker.inner_radius - np.linalg.norm(tips - robot.eye.centre_in_base, axis=1)
    assert np.allclose(rep.checks["retina"].margin, expected)
    assert (~rep.checks["retina"].ok).any()  # pushed far enough, the tip meets the retina


def test_options_change_the_verdict(robot, checker, probe):
    strict = ValidityChecker(robot, ValidityOptions(lens_margin=5e-3))
    assert not strict.check_eye(LENS_FRONT[None]).checks["lens"].ok[0]
    # no refine band: the same verdicts, every margin a lower bound of the exact one
    x, exact, _ = probe
    loose = ValidityChecker(robot, ValidityOptions(refine_band=0.0)).check_eye(x)
    assert np.array_equal(loose.valid, exact.valid)
    for name in ("lens", "light_pipe", "line_of_sight"):
        assert np.all(loose.checks[name].margin <= exact.checks[name].margin + 1e-12)


def test_empty_batches_and_bad_input(checker):
    assert len(checker.check_eye(np.zeros((0, 5)))) == 0
    assert checker.valid_eye(np.zeros((0, 5))).shape == (0,)
    with pytest.raises(ValueError, match=r"q_eye\[1\]: must be finite"):
        checker.check_eye(np.vstack((LENS_FRONT, [np.nan] * 5)))
    with pytest.raises(ValueError, match=r"q: expected shape \(N, 7\)"):
        checker.check_q(np.zeros((3, 5)))
    with pytest.raises(ValueError, match="q_eye"):
        checker.valid_eye("not numbers")
