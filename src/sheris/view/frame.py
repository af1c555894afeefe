"""What a control loop hands the live view each cycle: one :class:`ViewFrame` (SI units).

Publishing is one reference assignment (:meth:`LiveView.publish`): the loop thread builds a
small frame from what it already has (copies of a few arrays) and never waits for the view.
The builders below make frames from each kind of loop: a teleoperation session, a control loop
on a simulation (``sheris evaluate``), the ROS 2 node's snapshot (``sheris serve``), a sample
of a :class:`~sheris.sim.Recording` (replay).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class ViewFrame:
    """One instant for the view. Units SI (s, m, rad, N); vectors in the base frame B unless
    the name says eye (E has B's axes, its origin at the eye centre).

    ``target_in_eye`` and ``target_direction``: the controller's tip target (None without
    one); ``tip_force_estimate_in_base``: the FBG estimate (None when there is none);
    ``tip_force_in_base``, ``sclera_force_in_base``: the simulation's true forces (None on a
    real robot). ``status``: the controller's (``ok``, ``relaxed``, ``safe_stop``, ...) with the
    ``relaxed`` groups and its ``message``; ``state``: the operating state (``ENABLED``,
    ``teleop``, ``hold``, ``replay``...); ``cycle_seconds``: the latest cycle's compute time."""

    t: float
    q: np.ndarray
    tip_pose_in_base: np.ndarray
    target_in_eye: np.ndarray | None = None
    target_direction: np.ndarray | None = None
    tip_force_estimate_in_base: np.ndarray | None = None
    tip_force_in_base: np.ndarray | None = None
    sclera_force_in_base: np.ndarray | None = None
    status: str = "-"
    relaxed: tuple[str, ...] = ()
    message: str = ""
    state: str = "-"
    cycle_seconds: float = float("nan")


def _copy(a):
    return None if a is None else np.array(a, dtype=float)


def _target(loop):
    """The target a ControlLoop used last (position in E, direction), or (None, None)."""
    target = getattr(loop, "_last_target", None)
    if target is None:
        return None, None
    position = getattr(target, "position_in_eye", None)
    direction = getattr(target, "direction_in_eye", None)
    return _copy(position), _copy(direction)


def from_state(state, *, mode: str = "-") -> ViewFrame:
    """A frame from a simulation's :class:`~sheris.sim.SimState` alone (a scripted motion:
    no constrained controller, no target)."""
    return ViewFrame(
        t=state.t, q=np.array(state.q), tip_pose_in_base=np.array(state.tip_pose),
        tip_force_in_base=np.array(state.tip_force_in_base),
        sclera_force_in_base=np.array(state.sclera_force_in_base), state=mode)


def from_loop(state, loop, *, mode: str | None = None, estimate=None) -> ViewFrame:
    """A frame from a simulation's :class:`~sheris.sim.SimState` and the
    :class:`~sheris.control.modes.ControlLoop` that just ran on it."""
    out = loop.last
    position, direction = _target(loop)
    return ViewFrame(
        t=state.t, q=np.array(state.q), tip_pose_in_base=np.array(state.tip_pose),
        target_in_eye=position, target_direction=direction,
        tip_force_estimate_in_base=_copy(estimate),
        tip_force_in_base=np.array(state.tip_force_in_base),
        sclera_force_in_base=np.array(state.sclera_force_in_base),
        status=out.status if out else "-", relaxed=tuple(out.relaxed) if out else (),
        message=out.message if out else "",
        state=mode or getattr(loop.mode, "name", "-"),
        cycle_seconds=float(getattr(loop, "last_cpu_seconds", float("nan"))))


def from_session(session) -> ViewFrame:
    """A frame from a :class:`~sheris.teleop.TeleopSession` after a cycle."""
    state = session.sim.state()
    est = session.last_estimate
    estimate = None
    if est is not None:
        estimate = state.tip_pose[:3, :3] @ np.asarray(est.tip_force_in_tip[0], dtype=float)
    mode = "hold" if session.hold_requested else ("teleop (holding)" if session.holding
                                                   else "teleop")
    return from_loop(state, session.loop, mode=mode, estimate=estimate)


def from_node(node) -> ViewFrame | None:
    """A frame from a :class:`~sheris.ros2.node.RobotNode`'s latest snapshot (None before the
    first cycle); read from the view's thread (the snapshot is replaced, never changed)."""
    s = node._snapshot
    if s is None:
        return None
    compute = node._compute[-1] if node._compute else float("nan")
    mode = getattr(node.mode, "name", type(node.mode).__name__ if node.mode else "idle")
    return ViewFrame(
        t=s.cycle * 1e-3, q=s.q, tip_pose_in_base=s.tip_pose,
        tip_force_estimate_in_base=s.tip_force if s.force_valid else None,
        tip_force_in_base=_copy(s.true_tip_force), sclera_force_in_base=_copy(
            s.true_sclera_force if s.true_sclera_force is not None else s.sclera_force),
        status=node._last_status, state=f"{node.state} ({mode})", cycle_seconds=compute)


def from_recording(recording, i: int) -> ViewFrame:
    """Sample ``i`` of a :class:`~sheris.sim.Recording` (any source: an ``.npz`` run, a
    log read back): joints, tip pose, true forces; status and target unknown."""
    return ViewFrame(
        t=float(recording.t[i]), q=np.array(recording.q[i]),
        tip_pose_in_base=np.array(recording.tip_pose[i]),
        tip_force_in_base=np.array(recording.tip_force_in_base[i]),
        sclera_force_in_base=np.array(recording.sclera_force_in_base[i]), state="replay")
