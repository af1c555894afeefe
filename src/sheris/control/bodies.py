"""Velocities of points on the tool (shaft and snake), from the kinematics core.

The controller keeps the shaft, the snake and the tip clear of the eye's keep-outs, so it needs
the velocity Jacobians of points other than the tip. One batched call of the core's link frames
at q and at ``q +- h e_j`` for each joint gives them for every frame origin along the tool by
central differences. Stage columns are exact (positions are linear in the stages); for the
revolute joints, h = 1e-5 rad gives a truncation error ~h^2 |p'''| / 6 < 1e-12 m/rad and a
round-off ~eps |p| / h < 2e-12 m/rad, against columns of ~1e-3 to 1e-1 m/rad. That is one C++
call per cycle instead of some forty numpy calls to sum SHER's and the 24 virtual joints' twists.

Points on the shaft between the tool frame S0 and the snake base S move rigidly, so their
velocity is the affine blend of those two frame origins' velocities.
"""

from __future__ import annotations

import numpy as np

from .. import _core

#: Index of the tool frame S0 and of the snake base S in ``Robot.link_frames``.
TOOL_FRAME = 5
SNAKE_BASE_FRAME = 6
#: Central-difference steps: m for the stages, rad for the revolute joints.
STEP_PRISMATIC = 1e-6
STEP_REVOLUTE = 1e-5


class ChainPoints:
    """Per-robot constants for the velocities of tool points (immutable). Units: m, rad.

    Snake points are indexed along the snake's axis: 0 the snake base, then each virtual
    joint's rotation point, the last one (:attr:`tip_index`) the tool tip.
    """

    def __init__(self, robot):
        self._model = robot.model
        tip_frame = len(robot.frame_names) - 1
        #: Slice of ``link_frames`` with the snake's axis points.
        self.snake_slice = slice(SNAKE_BASE_FRAME, tip_frame + 1)
        self.snake_count = tip_frame + 1 - SNAKE_BASE_FRAME
        self.tip_index = self.snake_count - 1
        prismatic = [j.type == "prismatic" for j in robot.params.joints] + [False, False]
        steps = np.where(prismatic, STEP_PRISMATIC, STEP_REVOLUTE)
        offsets = np.zeros((15, 7))
        offsets[1 + 2 * np.arange(7), np.arange(7)] = steps
        offsets[2 + 2 * np.arange(7), np.arange(7)] = -steps
        self._offsets = offsets
        self._inv_two_steps = (0.5 / steps)[:, None, None]

    def frames_and_columns(self, q) -> tuple[np.ndarray, np.ndarray]:
        """``(frames, columns)``: the link frames at q (as :meth:`Robot.link_frames`) and
        ``columns[j, i] = d p_i / d q_j`` (7, S + 1, 3) for the origins p_i of the tool frame S0
        (i = 0) and of the snake points (i = 1 + snake index)."""
        F = _core.forward_frames_batch(self._model, q + self._offsets)
        P = F[1:, TOOL_FRAME:, :3, 3]
        return F[0], (P[0::2] - P[1::2]) * self._inv_two_steps

    @staticmethod
    def snake_rows(columns, snake_index, gradients) -> np.ndarray:
        """``g . J(p)`` (K, 7) for snake points (K,) with gradients g (K, 3)."""
        return np.einsum("jkc,kc->kj", columns[:, np.asarray(snake_index) + 1], gradients)

    @staticmethod
    def shaft_jacobian(frames, columns, point) -> np.ndarray:
        """Velocity Jacobian (3, 7) of a point on the shaft's axis (between S0 and S, or on
        their line: a rigid body's point velocities are affine in the point)."""
        o = frames[TOOL_FRAME, :3, 3]
        axis = frames[SNAKE_BASE_FRAME, :3, 3] - o
        lam = float((point - o) @ axis) / float(axis @ axis)
        return ((1.0 - lam) * columns[:, 0] + lam * columns[:, 1]).T
