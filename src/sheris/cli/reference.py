"""``--reference FILE`` of ``sheris sim`` and ``sheris evaluate``: run a trajectory planned and
written by ``sheris plan -o FILE`` (CSV or npz, :mod:`sheris.planning.export`).

``sim`` plays the planned joint trajectory (:class:`JointPlayer`: the planned speeds with
feedback on the joints); ``evaluate`` tracks its tip path under the constrained controller, as
it does the standard trajectories.
"""

from __future__ import annotations

import numpy as np

from ..kinematics import checks

HELP = ("a timed trajectory written by `sheris plan -o FILE` (.csv or .npz) to run instead of "
        "the scripted motion")


def load_reference(path, robot):
    """The planned file at ``path`` as a :class:`sheris.trajectories.Trajectory` of ``robot``;
    ``ValueError`` naming the option and the file for one that is not readable."""
    from ..planning.export import load_planned

    try:
        return load_planned(path).trajectory(robot)
    except ValueError as exc:
        raise ValueError(f"--reference: {exc}") from None


class JointPlayer:
    """``controller(state) -> qd``: follows a trajectory's joints, the planned speeds plus
    ``gain`` (1/s) times the joint error, scaled down together (never clipped per joint) to stay
    within the speed limits; at rest on the last sample after the end."""

    def __init__(self, robot, trajectory, gain: float = 20.0):
        self.robot = robot
        self.t = trajectory.q_reference_t
        self.q = trajectory.q_reference
        dt = np.diff(self.t)
        self.qd = np.vstack((np.diff(self.q, axis=0) / dt[:, None], np.zeros((1, 7))))
        self.gain = checks.number("gain", gain, positive=True)

    def reference(self, t: float) -> np.ndarray:
        """The planned joints (7,) at time t (s), linearly interpolated, held at the ends."""
        return np.array([np.interp(t, self.t, self.q[:, j]) for j in range(7)])

    def __call__(self, state) -> np.ndarray:
        t = float(state.t)
        i = int(np.clip(np.searchsorted(self.t, t, side="right") - 1, 0, len(self.t) - 1))
        ff = self.qd[i] if t < self.t[-1] else np.zeros(7)
        qd = ff + self.gain * (self.reference(t) - np.asarray(state.q))
        scale = float(np.max(np.abs(qd) / self.robot.velocity_limit))
        return qd / scale if scale > 1.0 else qd
