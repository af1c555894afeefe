"""The live view wired into each kind of loop: what publishes frames, what applies the panel's
buttons, and the gizmo as the teleoperation source (all in the loop's own thread but for
:func:`watch_node`, which reads the ROS 2 node's snapshots from the view's thread).
"""

from __future__ import annotations

import time

from .frame import from_loop, from_node, from_session, from_state
from .gizmo import GizmoDevice


def apply_session_commands(session, view, gizmo: GizmoDevice | None = None) -> None:
    """The panel's buttons on a :class:`~sheris.teleop.TeleopSession` (its thread): ``hold``
    holds; ``enable`` and ``resume`` end a hold and, with a gizmo, put it on the tip and
    re-anchor the mapping there, so nothing jumps (a gizmo moved during the hold moves the
    robot from where it is, as a clutch would)."""
    while view.commands:
        command = view.commands.popleft()
        if command == "hold":
            session.request_hold(True)
            continue
        session.request_hold(False)
        if gizmo is not None:
            session.mapping.disengage()
            gizmo.engage(session.sim.state().tip_pose, session.robot.eye.centre_in_base)


def watch_session(session, view, gizmo: GizmoDevice | None = None):
    """Publish every cycle of ``session`` to ``view`` and apply its buttons, whoever drives the
    session (a stream, the keyboard's terminal, the gizmo): wraps ``session.advance``. Returns
    the session."""
    advance = session.advance

    def advance_and_publish(samples=(), **kwargs):
        if view.commands:
            apply_session_commands(session, view, gizmo)
        advance(samples, **kwargs)
        if view.wants_frame:
            view.publish(from_session(session))

    session.advance = advance_and_publish
    return session


def run_gizmo(session, gizmo: GizmoDevice, duration: float | None = None, *,
              frame: float = 0.01, should_stop=None) -> None:
    """Teleoperate ``session`` from the gizmo in real time until ``duration`` s of simulated
    time (None: until Ctrl-C or ``should_stop()``): each ``frame`` s, that many control cycles,
    each fed the gizmo's sample (none while it is not engaged or no browser is connected: the
    watchdog holds), then a sleep to the wall clock. Call :func:`watch_session` first for the
    view and the buttons."""
    steps = max(1, int(round(frame / session.sim.options.timestep)))
    wall0, t0 = time.perf_counter(), session.sim.time
    while duration is None or session.sim.time - t0 < duration - 1e-9:
        if should_stop is not None and should_stop():
            return
        for _ in range(steps):
            sample = gizmo.sample(session.sim.time)
            session.advance(() if sample is None else (sample,))
        ahead = (session.sim.time - t0) - (time.perf_counter() - wall0)
        if ahead > 0:
            time.sleep(ahead)


def publishing(controller, view, mode: str = "scripted"):
    """``controller(state) -> qd`` that also publishes each state it is called with."""
    def control(state):
        if view.wants_frame:
            view.publish(from_state(state, mode=mode))
        return controller(state)
    return control


def observer(view):
    """``on_cycle(state, loop)`` for :func:`~sheris.evaluation.run_trajectory`: publishes each
    cycle of a trajectory run."""
    def on_cycle(state, loop):
        if view.wants_frame:
            view.publish(from_loop(state, loop))
    return on_cycle


def watch_node(node, view, gizmo: GizmoDevice | None = None, teleop_config=None) -> None:
    """``sheris serve``: the view reads the node's snapshots in its own thread; the buttons go
    to the node's command queue as ``state_command`` would (enable, pause for hold, resume);
    with a gizmo (and no other teleoperation) the gizmo teleoperates the node."""
    view.source = lambda: from_node(node)
    view.source_cycles = True  # read right after a cycle (the hook below says when)
    view.loop_idle = getattr(node, "idle", None)  # drawn in pieces while the loop sleeps
    commands = {"enable": "enable", "hold": "pause", "resume": "resume"}

    def cycle(node, state, wall, tip_force) -> None:
        if view.wants_frame:
            view.cycle_done()
        while view.commands:
            command = view.commands.popleft()
            node._queue("state", commands[command])
            if gizmo is not None and command != "hold":
                teleop.mapping.disengage()
                gizmo.engage(state.tip_pose, node.robot.eye.centre_in_base)

    node.cycle_hooks.insert(0, cycle)
    if gizmo is None:
        return
    from ..ros2.teleop import _Teleop

    class GizmoTeleop(_Teleop):
        def poll(self, wall):
            sample = gizmo.sample(wall)
            if sample is not None:
                self.samples.append(sample)

    teleop = GizmoTeleop(node, teleop_config)
