"""The loops' side of the view: frames are built only when the view wants one, from every kind
of loop (an evaluation run's cycles, a scripted controller, a teleoperation session), and the
panel's buttons act in the loop's thread."""

from __future__ import annotations

import numpy as np

from sheris.view.loops import apply_session_commands, observer, publishing, watch_session


class FakeView:
    """What the loops use of a LiveView: wants_frame, publish, cycle_done, commands."""

    def __init__(self):
        import collections

        self.wants_frame = True
        self.frames = []
        self.cycles_done = 0
        self.commands = collections.deque()

    def publish(self, frame):
        self.frames.append(frame)
        self.wants_frame = False

    def cycle_done(self):
        self.cycles_done += 1
        self.wants_frame = False


def _short_trajectory(robot):
    from sheris.teleop import start_configuration
    from sheris.trajectories import Path, TimingLimits, Trajectory, line, time_parameterise

    q0 = start_configuration(robot)
    p0, d0 = robot.forward(q0)[:3, 3] - robot.eye.centre_in_base, robot.forward(q0)[:3, 2]
    path = Path((line(p0, p0 + np.array([0.2e-3, 0.0, 0.0]), d0, d0, "move"),))
    s = time_parameterise(path, TimingLimits(speed=2e-3), dt=1e-3)
    return Trajectory("short", "a 0.2 mm move", s, q0, q0[None], np.zeros(1), ("move",), 1e-3)


def test_an_evaluation_run_publishes_a_frame_only_when_wanted(robot):
    from sheris.evaluation import run_trajectory

    traj = _short_trajectory(robot)
    view, calls = FakeView(), []
    publish = observer(view)

    def on_cycle(state, loop):
        calls.append(state.t)
        if len(calls) % 50 == 0:  # the view's thread asks for a frame now and then
            view.wants_frame = True
        publish(state, loop)

    run = run_trajectory(robot, traj, settle=0.05, on_cycle=on_cycle)
    assert len(calls) == len(run.control.t) == round((traj.duration + 0.05) / 1e-3)
    assert len(view.frames) == 1 + len(calls) // 50
    # each frame is its cycle's: the target the controller logged at that time
    for frame in view.frames:
        k = int(np.argmin(np.abs(run.control.t - frame.t)))
        assert run.control.t[k] == frame.t
        assert np.allclose(frame.target_in_eye, run.control.target_position[k], atol=1e-12)
    assert view.frames[-1].status == "ok" and view.frames[-1].state == "trajectory"


def test_a_scripted_controller_is_wrapped_not_changed(robot):
    from sheris.sim import Simulation
    from sheris.sim.scripted import CircleController, start_configuration

    q0 = start_configuration(robot)
    circle = CircleController(robot, robot.forward(q0)[:3, 3], radius=1e-3, period=5.0)
    sim = Simulation(robot)
    sim.reset(q0)
    state = sim.state()
    view = FakeView()
    assert np.array_equal(publishing(circle, view)(state), circle(state))
    assert len(view.frames) == 1 and view.frames[0].state == "scripted"
    publishing(circle, view)(state)
    assert len(view.frames) == 1  # not wanted: nothing built


def test_buttons_on_a_session(robot):
    from sheris.teleop import TeleopSession
    from sheris.view import GizmoDevice

    session = TeleopSession(robot, force_every=100)
    gizmo = GizmoDevice(session.teleop_config)
    view = FakeView()
    watch_session(session, view, gizmo)
    view.commands.extend(["hold"])
    session.advance(())
    assert session.hold_requested and not gizmo.engaged and len(view.frames) == 1
    view.commands.append("resume")
    apply_session_commands(session, view, gizmo)
    assert not session.hold_requested and gizmo.engaged
    tip = session.sim.state().tip_pose
    assert np.allclose(gizmo.pose()[0], tip[:3, 3] - robot.eye.centre_in_base)


class FakeNode:
    """What watch_node uses of a RobotNode: its command queue, cycle hooks, the teleop slots."""

    def __init__(self, robot):
        self.robot = robot
        self.cycle_hooks = []
        self.extra_topics = []
        self.default_mode = None
        self.state = "DISABLED"
        self.cycles = 0
        self.queued = []
        self._snapshot = None
        self._compute = []

    def _queue(self, kind, *payload):
        self.queued.append((kind, *payload))


def test_serve_buttons_are_state_commands_and_the_gizmo_teleoperates(robot):
    from sheris.teleop import start_configuration
    from sheris.view import GizmoDevice
    from sheris.view.loops import watch_node

    node, view, gizmo = FakeNode(robot), FakeView(), GizmoDevice()
    watch_node(node, view, gizmo)
    assert view.source() is None  # no cycle yet: nothing to draw
    assert node.default_mode is not None  # the gizmo is the node's teleoperation
    q = start_configuration(robot)

    class State:
        tip_pose = robot.forward(q)

    hook, teleop_hook = node.cycle_hooks[0], node.cycle_hooks[1]
    assert view.source_cycles  # the view reads the source after a cycle, when it asked
    view.commands.extend(["enable", "hold", "resume"])
    hook(node, State, 0.0, np.zeros(3))
    hook(node, State, 0.0, np.zeros(3))
    assert view.cycles_done == 1  # once per frame asked for
    assert node.queued == [("state", "enable"), ("state", "pause"), ("state", "resume")]
    assert gizmo.engaged  # on the tip
    node.state = "ENABLED"
    teleop_hook(node, State, 0.001, np.zeros(3))  # the gizmo's sample, on the wall clock
    mode = node.default_mode()
    assert mode.target(0.001, State.tip_pose) is not None
