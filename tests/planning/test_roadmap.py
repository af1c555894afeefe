"""PRM roadmaps with OMPL: construction, paths around the lens, reuse, files, bad queries."""

import json

import numpy as np
import pytest

from sheris import Robot
from sheris.model.params import reference_path
from sheris.planning import MotionChecker, PlanningOptions, Roadmap
from sheris.planning.ompl_space import EyeSpace
from sheris.planning.roadmap import _graph_of, grow

from .conftest import LENS_BEHIND, LENS_FRONT, eye_samples


def valid_pairs(robot, motion, n, seed):
    x = eye_samples(robot, motion, 40 * n, seed)
    x = x[motion.checker.valid_eye(x)]
    return [(x[2 * i], x[2 * i + 1]) for i in range(n)] + [(LENS_FRONT, LENS_BEHIND)]


@pytest.mark.parametrize("planner", ["PRM", "PRMstar"])
def test_batched_edge_checks_equal_checks_inside_ompl(motion, planner):
    """PRM's choice of neighbours does not depend on its connections' outcomes: checking the
    edges in one batch afterwards gives the roadmap OMPL builds checking each as it goes."""
    nodes, seed = 100, 5
    built = Roadmap.build(motion, nodes, planner=planner, seed=seed)
    space = EyeSpace(motion)  # its motion validator checks each connection as PRM makes it
    space.use_pool_sampler(np.random.default_rng(seed))
    vertices, edges = _graph_of(space, grow(space, planner, nodes))
    assert space.validator.calls >= len(edges)  # OMPL asked sheris for every connection
    assert np.array_equal(vertices, built.vertices)
    assert np.array_equal(edges, built.edges)


def test_roadmap_milestones_and_edges_are_valid(motion, roadmap):
    assert roadmap.node_count == 250 and roadmap.components() == 1
    assert motion.checker.valid_eye(roadmap.vertices).all()
    e = roadmap.edges
    assert motion.check_edges(roadmap.vertices[e[:, 0]], roadmap.vertices[e[:, 1]]).all()
    assert roadmap.samples_drawn >= roadmap.node_count


def _assert_valid_path(motion, path, start, goal):
    assert np.allclose(path.waypoints[0], start) and np.allclose(path.waypoints[-1], goal)
    assert motion.check_path(path.waypoints).valid
    finer = MotionChecker(motion.checker, PlanningOptions(max_step=motion.options.max_step / 4))
    assert finer.check_path(path.waypoints).valid  # and between the nodes too


def test_prm_finds_a_path_around_the_lens(motion, roadmap):
    path = roadmap.query(LENS_FRONT, LENS_BEHIND)
    assert path.ok, path.message
    assert len(path.waypoints) >= 3  # not the straight line
    _assert_valid_path(motion, path, LENS_FRONT, LENS_BEHIND)
    assert len(path.raw_waypoints) >= len(path.waypoints)  # simplified
    assert motion.check_path(path.raw_waypoints).valid


def test_prm_star_finds_it_too(motion):
    star = Roadmap.build(motion, 150, planner="PRMstar", seed=2)
    assert star.planner == "PRMstar"
    path = star.query(LENS_FRONT, LENS_BEHIND)
    assert path.ok, path.message
    _assert_valid_path(motion, path, LENS_FRONT, LENS_BEHIND)


def test_every_returned_path_is_valid(robot, motion, roadmap):
    for a, b in valid_pairs(robot, motion, 8, seed=31):
        path = roadmap.query(a, b)
        assert path.ok, path.message
        _assert_valid_path(motion, path, a, b)


def test_reloaded_roadmap_gives_the_same_answers(robot, motion, roadmap, tmp_path):
    pairs = valid_pairs(robot, motion, 6, seed=32)
    before = [roadmap.query(a, b) for a, b in pairs]
    again = [roadmap.query(a, b) for a, b in pairs]
    roadmap.save(tmp_path / "rm")
    meta = json.loads((tmp_path / "rm" / "roadmap.json").read_text())
    assert meta["format"] == "sheris.roadmap/1" and meta["nodes"] == roadmap.node_count
    loaded = Roadmap.load(tmp_path / "rm", robot)
    assert np.array_equal(loaded.vertices, roadmap.vertices)  # bit for bit
    assert np.array_equal(loaded.edges, roadmap.edges)
    after = [loaded.query(a, b) for a, b in pairs]
    for x, y, z in zip(before, again, after):
        assert x.status == y.status == z.status
        assert np.array_equal(x.waypoints, y.waypoints) and np.array_equal(x.waypoints, z.waypoints)
        assert x.vertices == z.vertices


def test_lazy_roadmap_finds_the_eager_paths_and_keeps_its_verdicts(robot, motion, roadmap,
                                                                    tmp_path):
    lazy = Roadmap.build(motion, 250, planner="PRM", seed=1, lazy=True)
    assert lazy.lazy and (lazy.edge_state == 0).all()
    assert len(lazy.edges) >= len(roadmap.edges)
    for a, b in valid_pairs(robot, motion, 4, seed=33):
        p, q = lazy.query(a, b), roadmap.query(a, b)
        assert p.ok and q.ok
        assert p.vertices == q.vertices  # the shortest valid path is the same
        assert np.array_equal(p.waypoints, q.waypoints)
    assert (lazy.edge_state != 0).any()
    lazy.save(tmp_path / "lazy")
    loaded = Roadmap.load(tmp_path / "lazy", robot)
    kept = lazy.edge_state[lazy.edge_state != -1]
    assert np.array_equal(loaded.edge_state, kept) and loaded.lazy


def test_bad_queries_get_statuses_not_exceptions(checker, motion, roadmap):
    outside = LENS_BEHIND + [0.03, 0, 0, 0, 0]  # pushed through the retina
    res = roadmap.query(outside, LENS_FRONT)
    assert res.status == "invalid_start" and "retina" in res.message and not res.ok
    in_lens = 0.5 * (LENS_FRONT + LENS_BEHIND)
    assert not checker.check_eye(in_lens[None]).valid[0]
    assert roadmap.query(LENS_FRONT, in_lens).status == "invalid_goal"
    # a roadmap of two milestones with no edge: each end reaches one, but not the other
    two = Roadmap(motion, "PRM", np.vstack((LENS_FRONT, LENS_BEHIND)), np.zeros((0, 2)),
                  np.zeros(0), lazy=False, seed=0)
    assert two.query(LENS_FRONT + [1e-4, 0, 0, 0, 0], LENS_BEHIND).status == "no_path"
    one = Roadmap(motion, "PRM", LENS_FRONT[None], np.zeros((0, 2)), np.zeros(0), lazy=False,
                  seed=0)
    res = one.query(LENS_FRONT + [1e-4, 0, 0, 0, 0], LENS_BEHIND)
    assert res.status == "goal_not_connected" and res.waypoints.shape == (0, 5)
    with pytest.raises(ValueError, match="goal_eye: must be finite"):
        roadmap.query(LENS_FRONT, [np.nan] * 5)
    with pytest.raises(ValueError, match="start_eye"):
        roadmap.query([1, 2, 3], LENS_FRONT)


def test_build_rejects_bad_arguments(motion):
    with pytest.raises(ValueError, match="nodes"):
        Roadmap.build(motion, 1)
    with pytest.raises(ValueError, match="planner"):
        Roadmap.build(motion, 10, planner="RRT")


def test_save_errors_name_the_directory(roadmap, tmp_path):
    (tmp_path / "a_file").write_text("")
    with pytest.raises(ValueError, match="roadmap: cannot create .*a_file"):
        roadmap.save(tmp_path / "a_file")
    with pytest.raises(ValueError, match="roadmap: cannot create .*a_file/rm"):
        roadmap.save(tmp_path / "a_file" / "rm")


def test_load_errors_name_the_problem(robot, roadmap, tmp_path):
    with pytest.raises(ValueError, match="cannot read"):
        Roadmap.load(tmp_path / "missing", robot)
    d = roadmap.save(tmp_path / "rm")
    data = (d / "graph.ompl").read_bytes()
    for damaged in (b"not a roadmap" * 8, data[: len(data) // 2],
                    data[:100] + b"\xff" * 40 + data[140:]):
        (d / "graph.ompl").write_bytes(damaged)
        with pytest.raises(ValueError, match="roadmap: .*graph.ompl is damaged"):
            Roadmap.load(d, robot)
    meta = json.loads((d / "roadmap.json").read_text())
    del meta["edge_checked"]
    (d / "roadmap.json").write_text(json.dumps(meta))
    with pytest.raises(ValueError, match="missing or bad field"):
        Roadmap.load(d, robot)
    d = roadmap.save(tmp_path / "rm2")
    other = Robot.from_file(_with_eye_radius(tmp_path, 0.0125))
    with pytest.raises(ValueError, match="other robot parameters"):
        Roadmap.load(d, other)
    (d / "roadmap.json").write_text("{")
    with pytest.raises(ValueError, match="not valid JSON"):
        Roadmap.load(d, robot)
    (d / "roadmap.json").write_text(json.dumps({"format": "something/2"}))
    with pytest.raises(ValueError, match="expected format"):
        Roadmap.load(d, robot)


def _with_eye_radius(tmp_path, radius):
    text = reference_path().read_text()
    assert "radius = 0.012\n" in text
    path = tmp_path / "bigger_eye.toml"
    path.write_text(text.replace("radius = 0.012\n", f"radius = {radius}\n"))
    return path
