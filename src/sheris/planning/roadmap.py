"""Probabilistic roadmaps in eye coordinates: built by OMPL's PRM / PRM*, queried, saved, loaded.

Build: OMPL's ``PRM`` (or ``PRMstar``) grows the roadmap, drawing valid milestones from batches of
uniform samples checked at once, and picks the neighbours to connect (k nearest; k* for PRM*).
PRM's choice of neighbours does not depend on whether a connection succeeds, so the candidate
edges are collected while it grows and checked afterwards in one batch at the planner's
resolution; the edges that fail are removed. ``lazy=True`` skips that batch: edges are checked
when a query first uses them (as OMPL's LazyPRM does; LazyPRM is not in OMPL's Python bindings)
and the verdicts are kept.

Query: start and goal are connected to their nearest milestones with checked motions, then the
shortest path is searched on the roadmap (Dijkstra, OMPL's path-length metric); for a lazy
roadmap, unchecked edges on it are checked and the search repeated until the path holds. The
path is then shortened by OMPL's ``PathSimplifier`` (a deterministic pass) with sheris' motion
validator. OMPL's own ``PRM.solve`` is not used for queries: it grows the roadmap in a thread
while it searches and keeps the query's states as milestones, so its answers depend on timing and
change the roadmap; and the Python bindings cannot rebuild a ``PRM`` from loaded ``PlannerData``.

Files: a roadmap is a directory with ``roadmap.json`` (format ``sheris.roadmap/1``: planner,
options, robot fingerprint, counts, edge verdicts, the graph file's SHA-256) and ``graph.ompl`` (OMPL's
``PlannerDataStorage`` of the milestones and edges). See docs/planning.md.
"""

from __future__ import annotations

import hashlib
import json
import time
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import ompl.base as ob
import ompl.geometric as og
import ompl.util as ou
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import connected_components, dijkstra
from scipy.spatial import cKDTree

from ..kinematics import checks as _checks
from .motion import MotionChecker
from .ompl_space import EyeSpace, quiet_ompl
from .options import PlanningOptions
from .validity import ValidityChecker

FORMAT = "sheris.roadmap/1"
PLANNERS = ("PRM", "PRMstar")
_UNKNOWN, _VALID, _INVALID = 0, 1, -1


def robot_fingerprint(robot) -> str:
    """SHA-256 of the robot's parameters (not of where they were read from)."""
    return hashlib.sha256(repr(replace(robot.params, source="")).encode()).hexdigest()


@dataclass(frozen=True)
class RoadmapPath:
    """The answer to a roadmap query.

    Attributes:
        status: "ok", "invalid_start", "invalid_goal", "start_not_connected",
            "goal_not_connected" or "no_path".
        message: one readable line.
        waypoints: (K, 5) eye coordinates of the path's corners (m, rad), simplified if asked;
            empty unless ok.
        raw_waypoints: the same before simplification.
        vertices: roadmap milestones the raw path runs through.
        search_time, simplify_time: wall time of the search and of the simplification (s).
        rounds: searches run (more than one when a lazy roadmap found invalid edges).
    """

    status: str
    message: str
    waypoints: np.ndarray
    raw_waypoints: np.ndarray
    vertices: tuple[int, ...]
    search_time: float
    simplify_time: float
    rounds: int

    @property
    def ok(self) -> bool:
        return self.status == "ok"


class Roadmap:
    """A roadmap over eye coordinates: milestones ``vertices`` (n, 5) (m, rad), ``edges``
    (m, 2) (i < j) and each edge's verdict. Build with :meth:`build`, or :meth:`load`."""

    def __init__(self, motion: MotionChecker, planner: str, vertices, edges, edge_state, *,
                 lazy: bool, seed: int, build_time: float = 0.0, samples_drawn: int = 0):
        self.motion = motion
        self.planner = planner
        self.lazy = lazy
        self.seed = seed
        self.build_time = build_time
        self.samples_drawn = samples_drawn
        self.space = EyeSpace(motion)
        self.vertices = np.asarray(vertices, dtype=float)
        self.edges = np.asarray(edges, dtype=np.int64).reshape(-1, 2)
        self.edge_state = np.asarray(edge_state, dtype=np.int8).copy()
        units = self.space.to_units(self.vertices)
        self._units = units
        self._tree = cKDTree(units) if len(units) else None
        self._weights = np.linalg.norm(units[self.edges[:, 0]] - units[self.edges[:, 1]], axis=1)
        self._edge_index = {(int(i), int(j)): k for k, (i, j) in enumerate(self.edges)}
        self._csr = None

    # ---- building -------------------------------------------------------------------------
    @classmethod
    def build(cls, motion: MotionChecker, nodes: int | None = None, *, planner: str = "PRM",
              seed: int = 0, lazy: bool = False) -> Roadmap:
        """Grow a roadmap of ``nodes`` milestones (default ``options.roadmap_nodes``) with OMPL's
        ``planner`` ("PRM" or "PRMstar"); samples are drawn from ``seed``."""
        nodes = motion.options.roadmap_nodes if nodes is None else nodes
        if isinstance(nodes, bool) or not isinstance(nodes, int) or nodes < 2:
            raise ValueError(f"nodes: expected an integer >= 2 (got {nodes!r})")
        if planner not in PLANNERS:
            raise ValueError(f"planner: expected one of {', '.join(PLANNERS)} (got {planner!r})")
        t0 = time.perf_counter()
        space = EyeSpace(motion)
        space.use_pool_sampler(np.random.default_rng(seed))
        space.si.setMotionValidator(_Collector(space.si))  # accept now, check in one batch after
        vertices, edges = _graph_of(space, grow(space, planner, nodes))
        if lazy:
            state = np.full(len(edges), _UNKNOWN, dtype=np.int8)
        else:
            ok = motion.check_edges(vertices[edges[:, 0]], vertices[edges[:, 1]], ends=False)
            edges = edges[ok]
            state = np.full(len(edges), _VALID, dtype=np.int8)
        drawn = sum(s.drawn for s in space.samplers)
        return cls(motion, planner, vertices, edges, state, lazy=lazy, seed=seed,
                   build_time=time.perf_counter() - t0, samples_drawn=drawn)

    # ---- facts ----------------------------------------------------------------------------
    @property
    def node_count(self) -> int:
        return len(self.vertices)

    @property
    def edge_count(self) -> int:
        """Edges not known to be invalid."""
        return int(np.count_nonzero(self.edge_state != _INVALID))

    def components(self) -> int:
        """Connected components of the roadmap (edges not known to be invalid)."""
        if not self.node_count:
            return 0
        return connected_components(self._graph(), directed=False)[0] - 2  # the spare rows

    # ---- queries --------------------------------------------------------------------------
    def query(self, start_eye, goal_eye, *, simplify: bool | None = None) -> RoadmapPath:
        """Shortest path on the roadmap from start to goal (eye coordinates (5,), m, rad)."""
        start = _checks.vector("start_eye", start_eye, 5)
        goal = _checks.vector("goal_eye", goal_eye, 5)
        simplify = self.motion.options.simplify if simplify is None else simplify
        t0 = time.perf_counter()
        ends = np.vstack((start, goal))
        if not self.motion.checker.valid_eye(ends).all():
            report = self.motion.checker.check_eye(ends)
            for i, name in enumerate(("start", "goal")):
                if not report.valid[i]:
                    return self._fail(f"invalid_{name}", f"{name} is not valid: "
                                      + "; ".join(report.reasons(i)), t0)
        # The straight line and the links to the nearest milestones, checked in one batch.
        k = min(self.motion.options.query_neighbours, self.node_count)
        near = [self._nearest(x, k) for x in (start, goal)]
        a = np.vstack([start[None]] + [np.repeat(start[None], k, axis=0), self.vertices[near[1][0]]])
        b = np.vstack([goal[None]] + [self.vertices[near[0][0]], np.repeat(goal[None], k, axis=0)])
        ok = self.motion.check_edges(a, b, ends=False, coarse_first=True)
        if ok[0]:
            return self._done([start, goal], (), t0, 1, simplify=False)
        links = []
        for side, name in enumerate(("start", "goal")):
            good = ok[1 + side * k:1 + (side + 1) * k]
            if not good.any():
                return self._fail(f"{name}_not_connected",
                                  f"no valid motion from the {name} to any of its {k} nearest "
                                  "milestones", t0)
            links.append((near[side][0][good], near[side][1][good]))
        rounds = 0
        while True:
            rounds += 1
            path = self._search(links)
            if path is None:
                return self._fail("no_path", "start and goal lie in different components of the "
                                  "roadmap", t0, rounds)
            if self._confirm(path):
                break
        waypoints = [start] + [self.vertices[v] for v in path] + [goal]
        return self._done(waypoints, tuple(path), t0, rounds, simplify=simplify)

    def _nearest(self, x, k) -> tuple[np.ndarray, np.ndarray]:
        """The k milestones nearest x (OMPL's metric) and their distances."""
        if k == 0:
            return np.zeros(0, dtype=np.int64), np.zeros(0)
        dist, idx = self._tree.query(self.space.to_units(x), k=k)
        return np.atleast_1d(idx), np.atleast_1d(dist)

    def _graph(self) -> csr_matrix:
        """The roadmap's edges not known invalid, both ways, with two spare rows (start, goal)
        for the queries; cached until an edge's verdict changes."""
        if self._csr is None:
            n = self.node_count
            keep = self.edge_state != _INVALID
            e, w = self.edges[keep], self._weights[keep]
            self._csr = csr_matrix((np.concatenate((w, w)),
                                    (np.concatenate((e[:, 0], e[:, 1])),
                                     np.concatenate((e[:, 1], e[:, 0])))), shape=(n + 2, n + 2))
        return self._csr

    def _search(self, links) -> list[int] | None:
        n = self.node_count
        (s_near, s_cost), (g_near, g_cost) = links
        rows = np.concatenate((np.full(len(s_near), n), g_near))
        cols = np.concatenate((s_near, np.full(len(g_near), n + 1)))
        data = np.maximum(np.concatenate((s_cost, g_cost)), 1e-12)  # 0 would read as no edge
        graph = self._graph() + csr_matrix((data, (rows, cols)), shape=(n + 2, n + 2))
        dist, pred = dijkstra(graph, directed=True, indices=n, return_predecessors=True)
        if not np.isfinite(dist[n + 1]):
            return None
        path = []
        v = pred[n + 1]
        while v != n:
            path.append(int(v))
            v = pred[v]
        return path[::-1]

    def _confirm(self, path) -> bool:
        """Check the path's unchecked edges (lazy roadmaps); whether all are valid."""
        ids = [self._edge_index[(min(a, b), max(a, b))] for a, b in zip(path, path[1:])]
        todo = [k for k in ids if self.edge_state[k] == _UNKNOWN]
        if todo:
            e = self.edges[todo]
            ok = self.motion.check_edges(self.vertices[e[:, 0]], self.vertices[e[:, 1]],
                                         ends=False)
            self.edge_state[todo] = np.where(ok, _VALID, _INVALID)
            if not ok.all():
                self._csr = None
        return bool(np.all(self.edge_state[ids] == _VALID))

    def _fail(self, status, message, t0, rounds=0) -> RoadmapPath:
        empty = np.zeros((0, 5))
        return RoadmapPath(status, message, empty, empty, (), time.perf_counter() - t0, 0.0, rounds)

    def _done(self, waypoints, vertices, t0, rounds, *, simplify: bool) -> RoadmapPath:
        raw = np.array(waypoints)
        t1 = time.perf_counter()
        final = self.simplify(raw) if simplify and len(raw) > 2 else raw
        t2 = time.perf_counter()
        return RoadmapPath("ok", f"path with {len(final)} waypoints", final, raw, vertices,
                           t1 - t0, t2 - t1, rounds)

    def simplify(self, waypoints) -> np.ndarray:
        """Shorten a valid path (K, 5) with OMPL's PathSimplifier: ``collapseCloseVertices``
        (deterministic: it joins the closest pairs of path vertices it can) checks every shortcut
        with sheris' motion validator at the planner's resolution. (Adding
        ``ropeShortcutPath`` shortens paths by about 2% more for about twice the time.)"""
        states = [self.space.to_state(w) for w in waypoints]
        path = og.PathGeometric(self.space.si, states)
        with quiet_ompl():
            og.PathSimplifier(self.space.si).collapseCloseVertices(path)
        return np.array([self.space.from_state(s) for s in path.getStates()])

    # ---- files ----------------------------------------------------------------------------
    def save(self, directory) -> Path:
        """Write the roadmap to ``directory`` (created): roadmap.json + graph.ompl."""
        directory = Path(directory)
        try:
            directory.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise ValueError(f"roadmap: cannot create {directory}: {exc.strerror}") from None
        keep = self.edge_state != _INVALID
        data = ob.PlannerData(self.space.si)
        states = [self.space.to_state(v) for v in self.vertices]  # one State per vertex
        for s in states:
            data.addVertex(ob.PlannerDataVertex(s))
        for (i, j), w in zip(self.edges[keep], self._weights[keep]):
            data.addEdge(int(i), int(j), ob.PlannerDataEdge(), ob.Cost(float(w)))
            data.addEdge(int(j), int(i), ob.PlannerDataEdge(), ob.Cost(float(w)))
        graph = directory / "graph.ompl"
        if not ob.PlannerDataStorage().store(data, str(graph)):
            raise ValueError(f"roadmap: cannot write {graph}")
        meta = {
            "format": FORMAT,
            "planner": self.planner,
            "lazy": self.lazy,
            "seed": self.seed,
            "robot": robot_fingerprint(self.motion.checker.robot),
            "options": self.motion.options.to_dict(),
            "nodes": self.node_count,
            "edges": int(keep.sum()),
            "edge_checked": [int(s == _VALID) for s in self.edge_state[keep]],
            "graph": graph.name,
            "graph_sha256": hashlib.sha256(graph.read_bytes()).hexdigest(),
        }
        meta_path = directory / "roadmap.json"
        try:
            meta_path.write_text(json.dumps(meta, indent=1) + "\n")
        except OSError as exc:
            raise ValueError(f"roadmap: cannot write {meta_path}: {exc.strerror}") from None
        return directory

    @classmethod
    def load(cls, directory, robot) -> Roadmap:
        """Read a roadmap saved by :meth:`save` for ``robot``; ValueError if the files are
        missing, damaged, or were made for other robot parameters."""
        directory = Path(directory)
        meta_path = directory / "roadmap.json"
        try:
            meta = json.loads(meta_path.read_text())
        except OSError as exc:
            raise ValueError(f"roadmap: cannot read {meta_path}: {exc.strerror}") from None
        except json.JSONDecodeError as exc:
            raise ValueError(f"roadmap: {meta_path} is not valid JSON: {exc}") from None
        if not isinstance(meta, dict) or meta.get("format") != FORMAT:
            raise ValueError(f"roadmap: {meta_path}: expected format {FORMAT!r}")
        if meta.get("robot") != robot_fingerprint(robot):
            raise ValueError(f"roadmap: {directory} was built for other robot parameters")
        if meta.get("planner") not in PLANNERS:
            raise ValueError(f"roadmap: unknown planner {meta.get('planner')!r}")
        try:
            options = PlanningOptions.from_dict(meta["options"])
            lazy, seed = bool(meta["lazy"]), int(meta["seed"])
            nodes, edge_count = int(meta["nodes"]), int(meta["edges"])
            checked = np.asarray(meta["edge_checked"], dtype=np.int8)
        except (KeyError, TypeError, ValueError) as exc:
            raise ValueError(f"roadmap: {meta_path}: missing or bad field ({exc})") from None
        motion = MotionChecker(ValidityChecker(robot, options.validity), options)
        space = EyeSpace(motion)
        data = ob.PlannerData(space.si)
        graph = directory / str(meta.get("graph", "graph.ompl"))
        if not graph.is_file():
            raise ValueError(f"roadmap: missing {graph}")
        # A damaged file is caught here, before OMPL's deserialiser reads lengths from it.
        if hashlib.sha256(graph.read_bytes()).hexdigest() != meta.get("graph_sha256"):
            raise ValueError(f"roadmap: {graph} is damaged (its checksum does not match "
                             f"{meta_path.name})")
        try:
            with quiet_ompl(ou.LOG_NONE):  # our error below says it once
                loaded = ob.PlannerDataStorage().load(str(graph), data)
        except (ValueError, RuntimeError, MemoryError, OverflowError) as exc:
            raise ValueError(f"roadmap: {graph} is damaged ({exc})") from None
        if not loaded:
            raise ValueError(f"roadmap: {graph} could not be read")
        vertices, edges = _graph_of(space, data)
        if len(vertices) != nodes or len(edges) != edge_count or len(checked) != len(edges):
            raise ValueError(f"roadmap: {graph} does not match {meta_path}")
        if not motion.checker.valid_eye(vertices).all():
            raise ValueError(f"roadmap: {graph} holds milestones that are not valid")
        state = np.where(checked == 1, _VALID, _UNKNOWN).astype(np.int8)
        return cls(motion, meta["planner"], vertices, edges, state, lazy=lazy, seed=seed)


class _Collector(ob.MotionValidator):
    """Accepts every motion while PRM grows: its edges are checked in one batch afterwards."""

    def checkMotion(self, s1, s2, *last_valid):  # noqa: N802 (OMPL's name)
        return True


def grow(space: EyeSpace, planner: str, nodes: int):
    """OMPL's ``planner`` ("PRM", k = ``neighbours`` nearest, or "PRMstar") grown on ``space``
    until it has ``nodes`` milestones; its ``PlannerData``. Connections are checked by the
    space's motion validator."""
    si = space.si
    with quiet_ompl():
        prm = og.PRMstar(si) if planner == "PRMstar" else og.PRM(si)
        if planner == "PRM":
            prm.setMaxNearestNeighbors(space.motion.options.neighbours)
        pdef = ob.ProblemDefinition(si)
        pdef.setOptimizationObjective(ob.PathLengthOptimizationObjective(si))
        prm.setProblemDefinition(pdef)
        prm.setup()
        prm.growRoadmapPtc(ob.PlannerTerminationCondition(lambda: prm.milestoneCount() >= nodes))
        data = ob.PlannerData(si)
        prm.getPlannerData(data)
    data.decoupleFromPlanner()  # its own copies of the states: prm is freed on return
    return data


def _graph_of(space: EyeSpace, data) -> tuple[np.ndarray, np.ndarray]:
    """Milestones (n, 5) in eye coordinates and undirected edges (m, 2), i < j, sorted."""
    n = data.numVertices()
    units = np.array([[data.getVertex(i).getState()[k] for k in range(5)] for i in range(n)])
    vertices = space.from_units(units.reshape(-1, 5))
    pairs = {(min(i, j), max(i, j)) for i in range(n) for j in data.getEdges(i) if i != j}
    edges = np.array(sorted(pairs), dtype=np.int64).reshape(-1, 2)
    return vertices, edges
