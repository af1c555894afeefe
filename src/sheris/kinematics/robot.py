"""``Robot``: the Python face of the C++ kinematics core.

A ``Robot`` holds the validated parameters, the eye geometry in the base frame and the C++
model; it is immutable, and every method is a pure function of the model and its arguments.
Units: m, rad. Frames: B (base, z up), E (eye: B's orientation, origin at the eye centre),
T (tip: origin at the tool tip, z the pointing direction).
"""

from __future__ import annotations

from functools import cached_property
from pathlib import Path

import numpy as np

from .. import _core
from ..description.coupling import virtual_joints
from ..geometry import origin_matrix, rotation_rpy
from ..model import params as _params
from ..model.eye import EyeGeometry
from ..model.params import RobotParams
from . import checks
from . import ik as _ik
from .ik import IKBatchResult, IKResult, PositionObjective

#: Names of the eye coordinates, in the seed's order.
EYE_COORDINATES = ("dist", "roll_rod", "pitch_rod", "pitch_snake", "yaw_snake")


def _core_model(p: RobotParams, eye: EyeGeometry) -> _core.Model:
    limits = p.limits
    return _core.Model(
        origins=[origin_matrix(j.origin) for j in p.joints],
        axes=[np.array(j.axis) for j in p.joints],
        prismatic=[int(j.type == "prismatic") for j in p.joints],
        mount=origin_matrix(p.tool.mount),
        shaft_length=p.tool.shaft_length,
        snake_joints=p.snake.joint_count,
        rolling_radius=p.snake.rolling_radius,
        link_length=p.snake.link_length,
        tip_length=p.snake.tip_length,
        lower=np.array([lim.lower for lim in limits]),
        upper=np.array([lim.upper for lim in limits]),
        velocity=np.array([lim.velocity for lim in limits]),
        trocar=eye.instrument_trocar_in_base,
        eye_centre=eye.centre_in_base,
        eye_radius=eye.radius,
    )


def _check_stage_axes(p: RobotParams) -> None:
    # The closed-form eye -> joint map inverts the stages' axes (in B): they must span 3-D.
    R = np.eye(3)
    axes = []
    for joint in p.joints[:3]:
        R = R @ rotation_rpy(joint.origin.rpy)
        axes.append(R @ np.array(joint.axis))
    if abs(np.linalg.det(np.array(axes))) < 1e-9:
        raise _params.ParameterError(
            "joints[0:3].axis", "the three stage axes (in the base frame) must not be coplanar",
            [np.round(a, 12).tolist() for a in axes])


class Robot:
    """SHER + I²RIS in the eye. Build with :meth:`reference` or :meth:`from_file`."""

    def __init__(self, params: RobotParams):
        self.params = params
        self.eye = EyeGeometry.from_params(params.eye)
        _check_stage_axes(params)
        self.model = _core_model(params, self.eye)
        limits = params.limits
        self.lower = np.array([lim.lower for lim in limits])
        self.upper = np.array([lim.upper for lim in limits])
        self.velocity_limit = np.array([lim.velocity for lim in limits])
        self.acceleration_limit = np.array([lim.acceleration for lim in limits])
        for a in (self.lower, self.upper, self.velocity_limit, self.acceleration_limit):
            a.setflags(write=False)

    @classmethod
    def reference(cls) -> Robot:
        """The nominal robot of the shipped parameter file."""
        return cls(_params.load(_params.reference_path()))

    @classmethod
    def from_file(cls, path: str | Path) -> Robot:
        """A robot from a parameter file (TOML); ``ParameterError`` names any bad field."""
        return cls(_params.load(path))

    # ---- names -------------------------------------------------------------------------------
    @property
    def joint_names(self) -> tuple[str, ...]:
        """The 7 joints: x, y, z stages (m), roll, tilt (rad), snake yaw, snake pitch (rad)."""
        return self.params.joint_names

    @cached_property
    def frame_names(self) -> tuple[str, ...]:
        """Names of the frames :meth:`link_frames` returns, in order."""
        virtual = [v.name for v in virtual_joints(self.params)]  # as the URDF names them
        return (*(j.name for j in self.params.joints), "tool", "snake_base", *virtual, "tip")

    # ---- joint space -------------------------------------------------------------------------
    def within_limits(self, q, tol: float = 0.0) -> bool:
        """Whether q (7,; m, rad) lies within the position limits, widened by ``tol`` >= 0
        (m for the stages, rad for the rotations)."""
        q = checks.vector("q", q, 7)
        tol = checks.number("tol", tol, positive=False)
        return bool(np.all(q >= self.lower - tol) and np.all(q <= self.upper + tol))

    # ---- forward kinematics -----------------------------------------------------------------
    def forward(self, q) -> np.ndarray:
        """Tip pose (4x4) in the base frame for joints q (7,): m and rad."""
        return _core.forward(self.model, checks.vector("q", q, 7))

    def forward_batch(self, q) -> np.ndarray:
        """Tip poses (N x 4 x 4) in the base frame for configurations q (N x 7; m, rad).
        Releases the GIL."""
        return _core.forward_batch(self.model, checks.batch("q", q, 7))

    def link_frames(self, q) -> np.ndarray:
        """Every frame of the chain (F x 4 x 4) in the base frame, named by :attr:`frame_names`:
        SHER's 5 joint frames, the tool frame, the snake base, each virtual snake joint (after
        its rotation, at its rotation point) and the tip."""
        return _core.forward_frames(self.model, checks.vector("q", q, 7))

    def link_frames_batch(self, q) -> np.ndarray:
        """:meth:`link_frames` for N configurations (N x F x 4 x 4)."""
        return _core.forward_frames_batch(self.model, checks.batch("q", q, 7))

    def jacobian(self, q) -> np.ndarray:
        """Geometric Jacobian of the tip (6x7) in the base frame: ``[v; w] = J q_dot``, v the
        tip point's velocity (m/s), w the tip frame's angular velocity (rad/s)."""
        return _core.jacobian(self.model, checks.vector("q", q, 7))

    def jacobian_batch(self, q) -> np.ndarray:
        """Tip Jacobians (N x 6 x 7) for q (N x 7), as :meth:`jacobian`."""
        return _core.jacobian_batch(self.model, checks.batch("q", q, 7))

    # ---- eye coordinates --------------------------------------------------------------------
    def to_eye(self, q) -> tuple[np.ndarray, float]:
        """Robot joints q (7,) -> ``(q_eye, rcm_error)``.

        ``q_eye = (dist, roll_rod, pitch_rod, pitch_snake, yaw_snake)`` (m, rad): dist is the
        signed distance along the shaft from the trocar to the snake base; ``rcm_error`` (m) is
        the distance from the instrument trocar to the shaft line."""
        q_eye, err = _core.to_eye(self.model, checks.vector("q", q, 7))
        return q_eye, float(err)

    def to_eye_batch(self, q) -> tuple[np.ndarray, np.ndarray]:
        """``(q_eye (N x 5), rcm_error (N,))`` for q (N x 7)."""
        return _core.to_eye_batch(self.model, checks.batch("q", q, 7))

    def from_eye(self, q_eye) -> np.ndarray:
        """Eye coordinates (5,) -> robot joints (7,), closed form: the shaft passes through the
        trocar with the snake base at ``trocar + dist * u``. Limits are not applied; see
        :meth:`within_limits`."""
        return _core.from_eye(self.model, checks.vector("q_eye", q_eye, 5))

    def from_eye_batch(self, q_eye) -> np.ndarray:
        """Robot joints (N x 7; m, rad) for eye coordinates (N x 5; m, rad)."""
        return _core.from_eye_batch(self.model, checks.batch("q_eye", q_eye, 5))

    def from_eye_jacobian(self, q_eye) -> np.ndarray:
        """``d q / d q_eye`` (7x5) at eye coordinates q_eye (5; m, rad): joint velocities
        (m/s, rad/s) for eye-coordinate velocities."""
        return _core.from_eye_jacobian(self.model, checks.vector("q_eye", q_eye, 5))

    def eye_jacobian(self, q) -> np.ndarray:
        """``d q_eye / d q`` (5x7) at robot joints q (7; m, rad)."""
        return _core.eye_jacobian(self.model, checks.vector("q", q, 7))

    def tip_jacobian_eye(self, q_eye) -> np.ndarray:
        """Tip geometric Jacobian with respect to the eye coordinates (6x5), base frame: the
        tip twist for eye-coordinate velocities, with the RCM held by construction."""
        q_eye = checks.vector("q_eye", q_eye, 5)
        q = _core.from_eye(self.model, q_eye)
        return _core.jacobian(self.model, q) @ _core.from_eye_jacobian(self.model, q_eye)

    def rcm_error_vector(self, q) -> tuple[np.ndarray, np.ndarray]:
        """``(e, J_e)``: e (3,) the vector from the trocar to the nearest point of the shaft
        line, base frame (m), at joints q (7; m, rad); J_e (3x7) its Jacobian ``d e / d q``."""
        return _core.rcm_error_vector(self.model, checks.vector("q", q, 7))

    # ---- inverse kinematics (solvers in C++; see sheris.kinematics.ik) ----------------------
    def solve_ik(self, position, direction, seed=None, *, tol_position: float = 1e-7,
                 tol_direction: float = 1e-6, max_iterations: int = _ik.MAX_ITERATIONS,
                 restarts: int = _ik.RESTARTS, length_scale: float = _ik.LENGTH_SCALE) -> IKResult:
        """Joints that put the tip at ``position`` (m), pointing along ``direction``, both in
        the eye frame E (5-DoF target; the roll about the tip axis is free).

        Converged means: position error <= tol_position (m), direction error <= tol_direction
        (rad), the shaft through the trocar and all 7 joints within limits. ``seed`` (robot
        joints, 7) is the first start; then come the analytic guess (:meth:`ik_initial_guess`)
        and the guess with the snake bend scaled by 0.5, 0, -1 and 1.5, each run given
        ``max_iterations`` model evaluations, until one converges: at most ``1 + restarts``
        starts (with the default 5: all of them). ``length_scale`` (m) weighs position
        against direction errors (|dp| / length_scale vs rad) in the steps and in "nearest".

        Never raises for an unreachable target: the result holds the nearest reachable
        configuration (within limits, finite) with ``converged=False`` and a status saying why.
        Raises ValueError (naming ``position``, ``direction``, ``seed`` or the option) for a
        wrong shape, a non-finite value or a zero direction."""
        return _ik.solve(self.model, position, direction, seed, tol_position=tol_position,
                         tol_direction=tol_direction, max_iterations=max_iterations,
                         restarts=restarts, length_scale=length_scale)

    def solve_ik_batch(self, positions, directions, seeds=None, *, tol_position: float = 1e-7,
                       tol_direction: float = 1e-6, max_iterations: int = _ik.MAX_ITERATIONS,
                       restarts: int = _ik.RESTARTS, length_scale: float = _ik.LENGTH_SCALE
                       ) -> IKBatchResult:
        """:meth:`solve_ik` for N targets: positions, directions (N, 3) in E, seeds (N, 7) or
        None. Releases the GIL. A bad row raises ValueError naming its index."""
        return _ik.solve_batch(self.model, positions, directions, seeds,
                               tol_position=tol_position, tol_direction=tol_direction,
                               max_iterations=max_iterations, restarts=restarts,
                               length_scale=length_scale)

    def solve_ik_position(self, position, seed=None, *, objective: PositionObjective | None = None,
                          tol_position: float = 1e-7,
                          max_iterations: int = _ik.MAX_ITERATIONS_POSITION,
                          restarts: int = _ik.RESTARTS, length_scale: float = _ik.LENGTH_SCALE
                          ) -> IKResult:
        """Joints that put the tip at ``position`` (m, eye frame) and, with the 2 DoF left,
        minimise ``objective`` (:class:`PositionObjective`; default: the smallest snake bend,
        1/2 (pitch_snake² + yaw_snake²)).

        Converged means: position error <= tol_position, joints within limits, shaft through
        the trocar, and a KKT point of the objective on that set (reduced gradient ~0).
        ``direction_error`` is 0. Starts, until one converges: the seed, the straight tool
        toward the target, the snake bent about 40° four ways around it, bent toward the eye
        centre; at most ``1 + restarts`` of them. Errors and statuses as :meth:`solve_ik`."""
        return _ik.solve_position(self.model, position, seed, objective=objective,
                                  tol_position=tol_position, max_iterations=max_iterations,
                                  restarts=restarts, length_scale=length_scale)

    def solve_ik_position_batch(self, positions, seeds=None, *,
                                objective: PositionObjective | None = None,
                                tol_position: float = 1e-7,
                                max_iterations: int = _ik.MAX_ITERATIONS_POSITION,
                                restarts: int = _ik.RESTARTS,
                                length_scale: float = _ik.LENGTH_SCALE) -> IKBatchResult:
        """:meth:`solve_ik_position` for N targets (N, 3). Releases the GIL."""
        return _ik.solve_position_batch(self.model, positions, seeds, objective=objective,
                                        tol_position=tol_position, max_iterations=max_iterations,
                                        restarts=restarts, length_scale=length_scale)

    def ik_initial_guess(self, position, direction) -> np.ndarray:
        """The 5-DoF solver's analytic starting point (eye coordinates, 5) for a target in E."""
        return _ik.initial_guess(self.model, position, direction)

    def __repr__(self) -> str:
        return f"Robot({self.params.name!r}, source={self.params.source!r})"
