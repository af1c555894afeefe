"""Inverse kinematics of SHER + I²RIS for tip targets in the eye (solvers in C++, ``sheris._core``).

Targets are in the eye frame E (the base frame's orientation, origin at the eye centre), in m;
directions are unit vectors (normalised here). Both solvers work in eye coordinates
``q_eye = (dist, roll_rod, pitch_rod, pitch_snake, yaw_snake)``, where the shaft passes through
the instrument trocar by construction, and keep every iterate in the feasible set:

* roll, tilt and the two snake DoF within their joint limits;
* the trocar on the rigid shaft, ``0 <= dist <= shaft_length`` (the snake never bends inside
  the trocar);
* the three stages within their limits (for given shaft angles they are affine in dist, so this
  is an interval of dist).

So every returned ``q`` is within limits with the RCM exact, whether or not the solve converged.
Method and measured success rates: docs/kinematics.md ("Inverse kinematics").

Statuses: ``converged``; ``unreachable`` (the solver stalled at the nearest reachable
configuration it found: the smallest ``(|dp| / length_scale)**2 + angle**2`` for 5-DoF targets,
the smallest ``|dp|`` for position-only ones); ``outside_eye`` (the target position is not
inside the eye sphere; the nearest reachable configuration is still returned); and
``max_iterations`` (the budget ran out first).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .. import _core
from . import checks

#: Status names, indexed by the status codes of batch results.
STATUS_NAMES = ("converged", "unreachable", "outside_eye", "max_iterations")

#: Default iteration budgets (model evaluations per start).
MAX_ITERATIONS = 30
MAX_ITERATIONS_POSITION = 200
#: Further deterministic starts tried when a start does not converge.
RESTARTS = 5
#: Position errors count as |dp| / LENGTH_SCALE against direction errors in rad (m).
LENGTH_SCALE = 0.005
#: The core takes the iteration counts as C ints.
_INT_MAX = 2**31 - 1


def _frozen(a: np.ndarray) -> np.ndarray:
    a.flags.writeable = False
    return a


@dataclass(frozen=True)
class IKResult:
    """One IK solve.

    Attributes:
        q: robot joints (7,), m and rad, within limits and with the shaft through the trocar.
        q_eye: the same configuration in eye coordinates (5,).
        converged: the target is met within tolerance (``status == "converged"``).
        iterations: model evaluations used, all starts together.
        position_error: distance from the tip to the target position (m).
        direction_error: angle between the tip direction and the target direction (rad);
            0 for position-only solves.
        status: one of :data:`STATUS_NAMES`.
    """

    q: np.ndarray
    q_eye: np.ndarray
    converged: bool
    iterations: int
    position_error: float
    direction_error: float
    status: str


@dataclass(frozen=True)
class IKBatchResult:
    """N IK solves. Arrays are read-only; ``result[i]`` is the :class:`IKResult` of row i.

    Attributes:
        q: (N, 7) robot joints; q_eye: (N, 5) eye coordinates.
        converged: (N,) bool. iterations: (N,) int. position_error: (N,) m.
        direction_error: (N,) rad. status: (N,) int codes into :attr:`STATUS_NAMES`.
    """

    q: np.ndarray
    q_eye: np.ndarray
    converged: np.ndarray
    iterations: np.ndarray
    position_error: np.ndarray
    direction_error: np.ndarray
    status: np.ndarray
    STATUS_NAMES = STATUS_NAMES

    @property
    def status_names(self) -> tuple[str, ...]:
        """The status name of each row."""
        return tuple(STATUS_NAMES[c] for c in self.status)

    def success_rate(self) -> float:
        """Fraction of converged rows."""
        return float(np.mean(self.converged)) if len(self) else 1.0

    def __len__(self) -> int:
        return len(self.status)

    def __getitem__(self, i: int) -> IKResult:
        code = int(self.status[i])
        return IKResult(self.q[i], self.q_eye[i], code == 0, int(self.iterations[i]),
                        float(self.position_error[i]), float(self.direction_error[i]),
                        STATUS_NAMES[code])


@dataclass(frozen=True)
class PositionObjective:
    """Secondary objective of the position-only IK, a function of the eye coordinates x:

    ``f(x) = 1/2 sum_i weights[i] (x[i] - reference[i])**2
    + 1/2 direction_weight |d(x) - preferred_direction|**2``

    with d the tip's pointing direction (so the last term is ``direction_weight (1 - cos angle)``).
    Units: weights in 1/m² for dist and 1/rad² for the angles; reference in m and rad (eye
    coordinate order: dist, roll_rod, pitch_rod, pitch_snake, yaw_snake); preferred_direction a
    vector in the eye frame (normalised). The default is the smallest snake bend,
    ``1/2 (pitch_snake**2 + yaw_snake**2)``: with it a target that a straight tool reaches is
    solved with the snake straight.

    The solver returns a KKT point of ``min f(x)`` subject to ``tip(x) = target`` and the
    limits (a local optimum; the straight-tool start makes it the global one in that case).
    """

    weights: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, 0.0, 1.0, 1.0]))
    reference: np.ndarray = field(default_factory=lambda: np.zeros(5))
    preferred_direction: np.ndarray | None = None
    direction_weight: float = 0.0

    def __post_init__(self):
        weights = checks.vector("weights", self.weights, 5)
        if np.any(weights < 0):
            raise ValueError(f"weights: must be >= 0 (got {weights.tolist()!r})")
        reference = checks.vector("reference", self.reference, 5)
        w = checks.number("direction_weight", self.direction_weight, positive=False)
        if self.preferred_direction is None:
            if w > 0:
                raise ValueError("preferred_direction: needed when direction_weight > 0 (got None)")
            direction = None
        else:
            direction = _direction("preferred_direction", self.preferred_direction)
        object.__setattr__(self, "weights", _frozen(weights.copy()))
        object.__setattr__(self, "reference", _frozen(reference.copy()))
        object.__setattr__(self, "preferred_direction",
                           None if direction is None else _frozen(direction))
        object.__setattr__(self, "direction_weight", float(w))

    def _core_args(self) -> tuple:
        d = np.array([0.0, 0.0, 1.0]) if self.preferred_direction is None else self.preferred_direction
        return self.weights, self.reference, d, self.direction_weight


DEFAULT_OBJECTIVE = PositionObjective()


# ---- validation (the slow path: only run to explain what the C++ core refused) ------------

def _direction(name: str, value) -> np.ndarray:
    d = checks.vector(name, value, 3)
    n = float(np.linalg.norm(d))
    if not n > 1e-12:
        raise ValueError(f"{name}: must be a non-zero vector (got {d.tolist()!r})")
    return d / n


def _check_options(tol_position, tol_direction, max_iterations, restarts, length_scale) -> None:
    for name, v in (("tol_position", tol_position), ("tol_direction", tol_direction),
                    ("length_scale", length_scale)):
        checks.number(name, v, positive=True)
    for name, v, least in (("max_iterations", max_iterations, 1), ("restarts", restarts, 0)):
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) \
                or not least <= v <= _INT_MAX:
            raise ValueError(f"{name}: must be an integer in [{least}, {_INT_MAX}] (got {v!r})")


def _floats(value) -> np.ndarray:
    """value as floats; TypeError when it is not numbers (the caller's _explain names it)."""
    a = checks.floats(value)
    if a is None:
        raise TypeError
    return a


def _has_bool(options) -> bool:
    """True when an option is a bool (Python's or numpy's): nanobind would read True as 1."""
    return any(isinstance(o, (bool, np.bool_)) for o in options)


def _explain(position, direction, seed, options, *, with_direction: bool = True) -> None:
    """Raise the ValueError that names the bad input; return if every input is fine."""
    checks.vector("position", position, 3)
    if with_direction:
        _direction("direction", direction)
    if seed is not None:
        checks.vector("seed", seed, 7)
    _check_options(*options)


def _batch_inputs(positions, directions, seeds, options):
    """Validated (positions, directions or None, seeds or None) as C-contiguous float arrays."""
    p = checks.batch("positions", positions, 3)
    d = s = None
    if directions is not None:
        d = checks.batch("directions", directions, 3)
        if d.shape[0] != p.shape[0]:
            raise ValueError(f"directions: expected {p.shape[0]} rows like positions "
                             f"(got {d.shape[0]})")
        bad = ~(np.linalg.norm(d, axis=1) > 1e-12)
        if bad.any():
            i = int(np.argmax(bad))
            raise ValueError(f"directions[{i}]: must be a non-zero vector (got {d[i].tolist()!r})")
    if seeds is not None:
        s = checks.batch("seeds", seeds, 7)
        if s.shape[0] != p.shape[0]:
            raise ValueError(f"seeds: expected {p.shape[0]} rows like positions (got {s.shape[0]})")
    _check_options(*options)
    return p, d, s


# ---- results ----------------------------------------------------------------------------

def _result(raw) -> IKResult:
    q, q_eye, code, iterations, position_error, direction_error = raw  # arrays are read-only
    return IKResult(q, q_eye, code == 0, iterations, position_error, direction_error,
                    STATUS_NAMES[code])


def _batch_result(raw) -> IKBatchResult:
    q, q_eye, status, iterations, position_error, direction_error = raw
    status = status.astype(np.int8)
    converged = status == 0
    return IKBatchResult(*(_frozen(a) for a in (q, q_eye, converged, iterations, position_error,
                                                direction_error, status)))


# ---- solvers ----------------------------------------------------------------------------

def solve(model, position, direction, seed=None, *, tol_position=1e-7, tol_direction=1e-6,
          max_iterations=MAX_ITERATIONS, restarts=RESTARTS, length_scale=LENGTH_SCALE) -> IKResult:
    """5-DoF IK (see :meth:`sheris.Robot.solve_ik`)."""
    options = (tol_position, tol_direction, max_iterations, restarts, length_scale)
    try:
        if _has_bool(options):  # nanobind would read True as 1
            raise TypeError
        p, d = _floats(position), _floats(direction)
        s = None if seed is None else _floats(seed)
        raw = _core.solve_ik(model, p, d, s, *options)
    except (TypeError, ValueError):
        _explain(position, direction, seed, options)
        raise
    return _result(raw)


def solve_position(model, position, seed=None, *, objective=None, tol_position=1e-7,
                   max_iterations=MAX_ITERATIONS_POSITION, restarts=RESTARTS,
                   length_scale=LENGTH_SCALE) -> IKResult:
    """Position-only IK (see :meth:`sheris.Robot.solve_ik_position`)."""
    objective = _objective(objective)
    options = (tol_position, 1.0, max_iterations, restarts, length_scale)
    try:
        if _has_bool(options):  # nanobind would read True as 1
            raise TypeError
        p = _floats(position)
        s = None if seed is None else _floats(seed)
        raw = _core.solve_ik_position(model, p, s, *objective._core_args(), tol_position,
                                      max_iterations, restarts, length_scale)
    except (TypeError, ValueError):
        _explain(position, None, seed, options, with_direction=False)
        raise
    return _result(raw)


def solve_batch(model, positions, directions, seeds=None, *, tol_position=1e-7,
                tol_direction=1e-6, max_iterations=MAX_ITERATIONS, restarts=RESTARTS,
                length_scale=LENGTH_SCALE) -> IKBatchResult:
    """5-DoF IK for N targets (see :meth:`sheris.Robot.solve_ik_batch`)."""
    options = (tol_position, tol_direction, max_iterations, restarts, length_scale)
    if directions is None:
        raise ValueError("directions: expected an (N, 3) array (got None)")
    p, d, s = _batch_inputs(positions, directions, seeds, options)
    return _batch_result(_core.solve_ik_batch(model, p, d, s, *options))


def solve_position_batch(model, positions, seeds=None, *, objective=None, tol_position=1e-7,
                         max_iterations=MAX_ITERATIONS_POSITION, restarts=RESTARTS,
                         length_scale=LENGTH_SCALE) -> IKBatchResult:
    """Position-only IK for N targets (see :meth:`sheris.Robot.solve_ik_position_batch`)."""
    objective = _objective(objective)
    options = (tol_position, 1.0, max_iterations, restarts, length_scale)
    p, _, s = _batch_inputs(positions, None, seeds, options)
    return _batch_result(_core.solve_ik_position_batch(
        model, p, s, *objective._core_args(), tol_position, max_iterations, restarts, length_scale))


def initial_guess(model, position, direction) -> np.ndarray:
    """The analytic initial guess of the 5-DoF solver (eye coordinates, 5): the shaft through
    the trocar, the snake bent toward the target direction, its tip on the target position, then
    projected onto the feasible set."""
    try:
        return _core.ik_initial_guess(model, _floats(position), _floats(direction))
    except (TypeError, ValueError):
        _explain(position, direction, None, (1.0, 1.0, 1, 0, 1.0))
        raise


def _objective(objective) -> PositionObjective:
    if objective is None:
        return DEFAULT_OBJECTIVE
    if not isinstance(objective, PositionObjective):
        raise ValueError(f"objective: expected a PositionObjective (got {objective!r})")
    return objective
