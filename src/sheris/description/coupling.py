"""The coupling of the 7 actuated joints to every movable joint of the generated URDF.

The URDF (``sheris.description.urdf``) has 5 + 2 + 2n movable joints: SHER's five, the two snake
masters (``snake_yaw``, ``snake_pitch``, on a side branch that moves nothing) and the 2n virtual
revolute joints of the n rolling joints, each mimicking its master with ratio ``1/n``. A tool
that ignores ``<mimic>`` (Pinocchio by default) sees them as independent joints; its joint vector
is ``C @ q`` with the coupling matrix C of this module, and its tip Jacobian maps back to ours as
``J_pin @ C``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..model.params import RobotParams


@dataclass(frozen=True)
class VirtualJoint:
    """One virtual revolute joint of the snake.

    ``name`` as in ``Robot.frame_names``; ``master`` the snake DoF it mimics; ``axis`` its local
    rotation axis (yaw about y, pitch about x); ``multiplier`` its angle per radian of the master;
    ``offset`` (m) the translation along the local z that precedes it (0 for the first one, 2r
    between the two halves of a rolling joint, ``link_length`` between rolling joints)."""

    name: str
    master: str
    axis: tuple[float, float, float]
    multiplier: float
    offset: float


def virtual_joints(params: RobotParams) -> tuple[VirtualJoint, ...]:
    """The 2n virtual joints in chain order, with the geometry of docs/kinematics.md."""
    snake = params.snake
    ratio = 1.0 / snake.joint_count  # each half of rolling joint k turns theta_k / 2 = q / n
    out = []
    for k in range(1, snake.joint_count + 1):
        yaw = k % 2 == 1  # odd k: yaw about local y; even k: pitch about local x
        kind, master = ("yaw", snake.yaw_name) if yaw else ("pitch", snake.pitch_name)
        axis = (0.0, 1.0, 0.0) if yaw else (1.0, 0.0, 0.0)
        before = 0.0 if k == 1 else snake.link_length
        out.append(VirtualJoint(f"snake_{kind}_{k:02d}a", master, axis, ratio, before))
        out.append(VirtualJoint(f"snake_{kind}_{k:02d}b", master, axis, ratio,
                                2.0 * snake.rolling_radius))
    return tuple(out)


def full_joint_names(params: RobotParams) -> tuple[str, ...]:
    """Every movable joint of the URDF in declaration order: the 7 actuated joints
    (``params.joint_names``), then the virtual joints."""
    return params.joint_names + tuple(v.name for v in virtual_joints(params))


def coupling_matrix(params: RobotParams, joint_order: Sequence[str] | None = None) -> np.ndarray:
    """Coupling matrix C (m x 7): the full joint vector is ``C @ q``.

    ``joint_order`` names the rows (for instance a Pinocchio model's ``model.names[1:]``);
    by default :func:`full_joint_names`. Raises ``ValueError`` for a name that is not a movable
    joint of the URDF."""
    actuated = params.joint_names
    rows: dict[str, np.ndarray] = {}
    for i, name in enumerate(actuated):
        rows[name] = np.eye(7)[i]
    for v in virtual_joints(params):
        row = np.zeros(7)
        row[actuated.index(v.master)] = v.multiplier
        rows[v.name] = row
    order = full_joint_names(params) if joint_order is None else tuple(joint_order)
    for name in order:
        if name not in rows:
            raise ValueError(f"joint_order: not a movable joint of the URDF (got {name!r})")
    C = np.array([rows[name] for name in order]).reshape(len(order), 7)
    C.setflags(write=False)
    return C


def virtual_joint_values(params: RobotParams, q, joint_order: Sequence[str] | None = None
                         ) -> np.ndarray:
    """Values of every movable URDF joint (m, rad) for the actuated joints q (7,) or (N, 7):
    ``C @ q`` in the order of :func:`coupling_matrix`."""
    try:
        q = np.asarray(q, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"q: expected 7 numbers or an (N, 7) array (got {q!r})") from None
    if q.shape[-1:] != (7,) or q.ndim not in (1, 2):
        raise ValueError(f"q: expected shape (7,) or (N, 7) (got shape {q.shape})")
    if not np.all(np.isfinite(q)):
        raise ValueError(f"q: must be finite (got {q.tolist()!r})")
    return q @ coupling_matrix(params, joint_order).T


def pinocchio_joint_order(model) -> tuple[str, ...]:
    """Names of the joints of a Pinocchio model built from the URDF that own a configuration
    coordinate, in the order of its q: pass to :func:`coupling_matrix` to get ``q_pin = C @ q``.

    Works both when the model ignores ``<mimic>`` (``mimic=False``, Pinocchio's default: all
    5 + 2 + 2n joints are independent, m = nq = 7 + 2n) and when it honours it (``mimic=True``:
    the virtual joints own no coordinate, nq = 7, C is a permutation)."""
    pairs = []
    for i in range(1, model.njoints):
        joint = model.joints[i]
        if joint.nq == 0:  # a mimic joint: driven by its master's coordinate
            continue
        if joint.nq != 1:
            raise ValueError(f"model: joint {model.names[i]!r} has {joint.nq} coordinates, "
                             "expected 1 (was a floating base added?)")
        pairs.append((joint.idx_q, model.names[i]))
    return tuple(name for _, name in sorted(pairs))
