"""Why a target is not valid, in words: the failing part, by how much, what to try; and the line
of sight check confirmed there by an independent brute-force geometry."""

import numpy as np
import pytest

from sheris.planning import TipTarget
from sheris.planning.validity import part_in_words

# The target: IK converges, the light pipe's line of sight grazes the snake
TARGET = TipTarget([0.0, 0.0, -0.010], [0.2, 0.0, -1.0])


def brute_force_sight_clearance(robot, checker, q):
    """Smallest distance (m) from the light pipe's line of sight to the tip (less its last
    ``sight_exclusion``) to the surface of the snake, modelled by capsules between every pair
    of successive frames (the checker skips the middle frame of each rolling joint), sampled."""
    frames = robot.link_frames_batch(q[None])[0]
    pts = frames[robot.frame_names.index("snake_base"):, :3, 3]
    start = robot.eye.light_pipe_tip_in_base
    ray = pts[-1] - start
    length = np.linalg.norm(ray)
    s = np.linspace(0.0, (length - checker.options.sight_exclusion) / length, 3001)
    line = start + s[:, None] * ray
    u = np.linspace(0.0, 1.0, 301)
    best = np.inf
    for a, b in zip(pts[:-1], pts[1:]):
        seg = a + u[:, None] * (b - a)
        best = min(best, float(np.min(np.linalg.norm(line[:, None] - seg[None], axis=2))))
    return best - robot.params.snake.radius


def test_line_of_sight_failure_in_words_and_confirmed(robot, planner):
    res = planner.plan_tip(TipTarget([0.0, 0.0, -0.009], [0, 0, -1]), TARGET)
    assert res.status == "invalid_goal"
    msg = res.message
    for words in ("snake's link between rolling joints 9 and 10", "shade the tip from the light "
                  "pipe", "0.1 mm required", "0.0957 mm short", "toward the light pipe"):
        assert words in msg, msg
    assert "->" not in msg and "e-05" not in msg  # no frame names, no raw metres
    q_eye, _ = planner.tip_to_eye("goal", TARGET)
    report = planner.checker.check_eye(q_eye[None])
    clearance = report.checks["line_of_sight"].margin[0] + planner.options.validity.sight_margin
    oracle = brute_force_sight_clearance(robot, planner.checker, robot.from_eye(q_eye))
    # the checker's capsules are grown by snake_inflation to hold the skipped frames: its
    # clearance is that much below the oracle's at most (plus the sampling's error)
    assert clearance - 1e-6 <= oracle <= clearance + planner.checker.snake_inflation + 2e-6
    assert 0.0 < oracle < planner.options.validity.sight_margin  # the failure is real


def test_the_hint_works(planner):
    """Turning the tip toward the light pipe (at -x) clears the line of sight."""
    for d in ([0.0, 0.0, -1.0], [0.1, 0.0, -1.0], [-0.2, 0.0, -1.0]):
        q_eye, why = planner.tip_to_eye("goal", TipTarget(TARGET.position_in_eye, d))
        assert why == "" and planner.checker.check_eye(q_eye[None]).valid[0]


@pytest.mark.parametrize("part, words", [
    ("shaft", "the shaft"), ("snake", "the snake"),
    ("snake_yaw_09a->snake_pitch_10a", "the snake's link between rolling joints 9 and 10"),
    ("snake_base->snake_pitch_02a", "the snake's link between its base and rolling joint 2"),
    ("snake_pitch_12a->tip", "the snake's link between rolling joint 12 and the tip"),
])
def test_parts_in_words(part, words):
    assert part_in_words(part) == words


def test_every_check_is_explained(robot, checker):
    """Random configurations: each failed check of each gets a sentence of its own, in mm."""
    from .conftest import eye_samples
    from sheris.planning import MotionChecker

    q_eye = eye_samples(robot, MotionChecker(checker), 300, seed=5)
    report = checker.check_eye(q_eye)
    seen = set()
    for i in np.flatnonzero(~report.valid):
        lines = checker.explain(report, int(i))
        assert len(lines) == len(report.failed(int(i)))
        assert all("->" not in line and (" mm" in line or "°" in line) for line in lines)
        seen.update(report.failed(int(i)))
    assert {"lens", "retina"} <= seen
