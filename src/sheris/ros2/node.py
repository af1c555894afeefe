"""``RobotNode``: the robot as a ROS 2 node with CRTK topics and the Gazebo velocity interface.

The control thread runs at 1 kHz paced to the wall clock: it applies the commands received
since the last cycle, reads the robot (simulation step, FBG read), estimates the forces, runs
the constrained controller on the current mode's tip target and commands the robot. It never
writes to DDS: it puts the cycle's state into a shared-memory ring and rings a doorbell
(:mod:`.ring`, :mod:`.publisher`); the streamed topics are packed and written from there by a
separate process (the default; its own GIL) or a thread (``publisher="thread"``, the baseline),
each at its own rate. A thread of this process writes the rare lines (``error``, ``warning``,
``status``, ``operating_state``) and the extra topics (teleop feedback, the MCAP recorder).
The command topics have readers without listeners: the loop takes what has arrived at the
start of each cycle (under a microsecond for an empty reader), checks each message
(:mod:`.commands`) and applies it in that cycle, so a command waits for no receive thread and
no GIL hand-over; a refused one gets a line on ``error`` and is never applied (planned moves
and teleop devices queue into the same inbox from their threads). The state published for a
cycle is the one read after its step, so a command is seen on ``measured_js`` the cycle it is
applied.

CRTK state machine: DISABLED (zero velocity) --enable--> ENABLED (obeys commands, holds
between them) --pause--> PAUSED (holds, refuses commands) --resume--> ENABLED; disable from
anywhere; a controller or robot fault -> FAULT (zero velocity) until enable or disable.
``is_homed`` starts true (the simulation knows where it is); ``unhome`` clears it and commands
are then refused until ``home`` (a planned move to the home configuration). ``is_busy`` while a
``move_*`` is being planned or executed. A ``servo_*`` stream silent for more than 50 ms puts
the robot in hold.
"""

from __future__ import annotations

import collections
import math
import threading
import time
import numpy as np

from ..control import Controller, ControllerConfig, TipTarget
from ..control.modes import HoldMode, TrajectoryMode
from . import commands as cmd
from . import publisher as topics
from . import messages as m
from .dds import LATCHED, Node
from .modes import CartesianServo, JointServo
from .ring import Snapshot, StateRing, snapshot
from .robot import home_configuration

PERIOD = 1e-3
WATCHDOG = 0.05
#: Default publishing rates (Hz): joints and forces at the loop rate, the rest at 100 Hz.
DEFAULT_RATES = {
    "measured_js": 1000.0, "measured_cf": 1000.0, "sclera/measured_cf": 1000.0,
    "setpoint_js": 100.0, "measured_cp": 100.0, "measured_cv": 100.0, "fbg/measured": 100.0,
    "/joint_states": 100.0, "/tool/wrench": 100.0, "handle/measured_cf": 100.0,
}
#: The Gazebo face: joint_state_broadcaster, JointGroupVelocityController, the F/T sensor of
#: ``sheris.description.gazebo`` (its ``<topic>tool/wrench</topic>`` through ros_gz_bridge).
GAZEBO_JOINT_STATES = "/joint_states"
GAZEBO_COMMANDS = "/velocity_controller/commands"
GAZEBO_WRENCH = "/tool/wrench"
HANDLE_WRENCH = "handle/measured_cf"
_ZERO3 = np.zeros(3)
_ZERO3.setflags(write=False)
_NAN3, _NAN6, _NAN9 = (np.full(n, np.nan) for n in (3, 6, 9))  # absent values in a row
STATES = ("DISABLED", "ENABLED", "PAUSED", "FAULT")


class RobotNode:
    """The ROS 2 node of one robot (mutable; ``start()``, ``stop()``)."""

    def __init__(self, robot, backend, node: Node, *, namespace: str = "/SHER", rates=None,
                 controller_config: ControllerConfig | None = None, gazebo: bool = True,
                 force_rate: float = 1000.0, publisher: str = "process", priority: int = 0):
        self.robot = robot
        self.backend = backend
        self.node = node
        self.ns = namespace
        self.publisher_mode = topics.check_mode(publisher)
        self.priority = topics.check_priority(priority)
        self.rates = dict(DEFAULT_RATES)
        for name, rate in (rates or {}).items():
            if name not in DEFAULT_RATES:
                raise ValueError(f"rate: unknown topic {name!r} (expected one of "
                                 f"{', '.join(DEFAULT_RATES)})")
            self.rates[name] = cmd.check_rate(name, rate)
        if not gazebo:
            for name in (GAZEBO_JOINT_STATES, GAZEBO_WRENCH):
                self.rates[name] = 0.0
        self.config = ControllerConfig() if controller_config is None else controller_config
        self.controller = Controller(robot, self.config)
        self.data = self.controller.new_data()
        self._eye = robot.eye
        self._centre = np.array(robot.eye.centre_in_base)
        self._estimator = self._monitor = None
        # FBG read + estimate (every cycle by default): the streaming monitor's step, one call
        # into the C++ core (~10 µs; the estimate with the gratings it found faulty as dead)
        self._force_every = max(1, round(1.0 / (cmd.check_rate("force", force_rate) * PERIOD))) \
            if force_rate else 0
        if getattr(backend, "has_fbg", False):
            from ..force import ForceEstimator, ForceMonitor
            self._estimator = ForceEstimator.from_robot(robot)
            if self._force_every:
                self._monitor = ForceMonitor(self._estimator,
                                             sample_period=self._force_every * PERIOD)
        self._faults_said = 0
        from ..sim.handle import HandleSensor
        # the handle's force/torque sensor; no hand holds it in the server: bias and noise
        self._handle = HandleSensor(robot)
        self._handle_wrench = None  # its latest reading, in every row until the next one
        self.home_q = home_configuration(robot)
        self._forces_last = (_ZERO3, _ZERO3, False, None)

        self.state = "DISABLED"
        self.is_homed = True
        self.mode = None
        self._servo_last = 0.0
        self._move_generation = 0
        self._planning = False
        self._planner = None
        self._last_status = "ok"
        self.default_mode = None  # a callable -> mode used when enabled and idle (teleop)
        self.cycle_hooks: list = []  # f(node, state, wall, tip_force) each control cycle
        self.extra_topics: list = []  # (every n cycles, f(snapshot)) in the publisher thread

        self._inbox: collections.deque = collections.deque()
        self._lines: collections.deque = collections.deque()
        self._ring = StateRing()
        self._publisher = None  # started with the loop (topics.start)
        self._publisher_broken = False
        self._state = None  # a stepped robot's state after the last step (read once a cycle)
        self._tick = threading.Event()
        self._stop = threading.Event()
        #: set while the control loop sleeps between its cycles (the live view draws then)
        self.idle = threading.Event()
        self._threads: list[threading.Thread] = []
        self.cycles = 0
        self.overruns = 0
        self._periods = collections.deque(maxlen=600_000)
        self._compute = collections.deque(maxlen=600_000)
        self._writers: dict = {}
        self._polls: list = []  # poll() of each subscription, taken by the loop (subscribe)
        self._published_state = None
        self._setup_topics()

    # ---- topics ------------------------------------------------------------------------------
    def topic(self, name: str) -> str:
        return name if name.startswith("/") else f"{self.ns}/{name}"

    def _setup_topics(self) -> None:
        n, t = self.node, self.topic
        pubs = topics.TYPES
        # the streamed topics: written by the publisher (thread or process) from the ring
        streamed = [name for name in pubs if self.rates[name] > 0
                    and not (name == "fbg/measured" and self._estimator is None)]
        self._every = {name: max(1, round(1.0 / (self.rates[name] * PERIOD)))
                       for name in streamed}
        self._offsets = topics.offsets(self._every)
        # the derived values' due cycles: (every, offset), or None when not published
        self._due = {name: (self._every[name], self._offsets[name]) if name in self._every
                     else None for name in topics.DERIVED}
        for name in ("error", "warning", "status"):
            self._writers[name] = n.publisher(t(name), m.String)
        self._writers["operating_state"] = n.publisher(t("operating_state"), m.OperatingState,
                                                       LATCHED)
        subs = {"state_command": (m.StringStamped, self._on_state_command, LATCHED),
                "servo_jv": (m.JointState, self._on_servo_jv, None),
                "servo_jp": (m.JointState, self._on_servo_jp, None),
                "servo_cp": (m.PoseStamped, self._on_servo_cp, None),
                "servo_cv": (m.TwistStamped, self._on_servo_cv, None),
                "move_jp": (m.JointState, self._on_move_jp, None),
                "move_cp": (m.PoseStamped, self._on_move_cp, None),
                "hold": (m.Empty, self._on_hold, None)}
        if self.rates[GAZEBO_JOINT_STATES] > 0:
            subs[GAZEBO_COMMANDS] = (m.Float64MultiArray, self._on_gazebo_velocity, None)
        for name, (cls, callback, qos) in subs.items():
            self.subscribe(t(name), cls, self._guard(t(name), callback), qos)

    def subscribe(self, topic, cls, callback, qos=None) -> None:
        """A subscription the control loop takes at the start of each cycle: ``callback(msg)``
        runs on the loop thread (keep it short: check and queue). No Python listener: a
        receive thread waiting for the loop's GIL would hold back every other sample (Cyclone
        delivers them one after the other). An exception in it is said on ``error``; it
        never stops the loop."""
        def safe(msg):
            try:
                callback(msg)
            except Exception as exc:
                self.line("error", f"{topic}: internal error {type(exc).__name__}: {exc}")
        self._polls.append(self.node.polled(topic, cls, safe,
                                            *(() if qos is None else (qos,))))

    def _guard(self, topic, callback):
        def receive(msg):
            try:
                callback(topic, msg)
            except cmd.Refused as exc:
                self.line("error", str(exc))
            except Exception as exc:  # a bug must not kill Cyclone's thread; say it
                self.line("error", f"{topic}: internal error {type(exc).__name__}: {exc}")
        return receive

    def line(self, kind: str, text: str) -> None:
        """Queue a line for ``error``, ``warning`` or ``status``."""
        self._lines.append((kind, text))
        self._tick.set()

    # ---- receive (Cyclone's threads): check, then queue ---------------------------------------
    def _queue(self, kind, *payload) -> None:
        self._inbox.append((kind, time.perf_counter(), payload))

    def _on_state_command(self, topic, msg):
        self._queue("state", cmd.state_command(topic, msg))

    def _on_servo_jv(self, topic, msg):
        self._queue("servo_jv", cmd.joint_velocity(topic, msg.velocity, msg.name, self.robot),
                    topic)

    def _on_gazebo_velocity(self, topic, msg):
        self._queue("servo_jv", cmd.velocity_array(topic, msg, self.robot), topic)

    def _on_servo_jp(self, topic, msg):
        self._queue("servo_jp", cmd.joint_position(topic, msg, self.robot), topic)

    def _on_servo_cp(self, topic, msg):
        self._queue("servo_cp", *cmd.tip_pose(topic, msg, self._eye), topic)

    def _on_servo_cv(self, topic, msg):
        self._queue("servo_cv", *cmd.tip_twist(topic, msg, self.config.max_tip_speed,
                                               self.config.max_tip_angular_speed), topic)

    def _on_move_jp(self, topic, msg):
        self._queue("move_jp", cmd.joint_position(topic, msg, self.robot), topic)

    def _on_move_cp(self, topic, msg):
        self._queue("move_cp", *cmd.tip_pose(topic, msg, self._eye), topic)

    def _on_hold(self, topic, msg):
        self._queue("hold", topic)

    # ---- the control thread ------------------------------------------------------------------
    def start(self) -> None:
        """Start the topic publisher (its writers exist when this returns), then the loop."""
        self._publisher = topics.start(self.publisher_mode, self.node, self._ring, {
            "namespace": self.ns, "joint_names": list(self.robot.joint_names),
            "every": self._every, "offsets": self._offsets, "centre": self._centre.tolist(),
            "priority": max(self.priority - 1, 0)})
        self._publish_state()
        for target, name in ((self._control_loop, "sheris-control"),
                             (self._publish_loop, "sheris-publish")):
            th = threading.Thread(target=target, name=name, daemon=True)
            th.start()
            self._threads.append(th)

    def stop(self) -> None:
        """Stop the loop (the robot commanded to rest), flush and stop the topic publisher,
        join the threads."""
        self._stop.set()
        self._tick.set()
        for th in self._threads:
            th.join(timeout=5.0)
            if th.name == "sheris-control" and self._publisher is not None:
                self._publisher.stop()  # the rows left are written first
        self._threads.clear()

    @property
    def _snapshot(self) -> Snapshot | None:
        """The latest cycle's state (None before the first); the view reads it."""
        row = self._ring.latest()
        return None if row is None else snapshot(row)

    @property
    def running(self) -> bool:
        return any(th.is_alive() for th in self._threads)

    def _control_loop(self) -> None:
        why = topics.claim_realtime(self.priority)
        if why:
            self.line("status", f"control loop: normal scheduling ({why})")
        next_t = time.perf_counter()
        last_start = None
        try:
            while not self._stop.is_set():
                start = time.perf_counter()
                if last_start is not None:
                    self._periods.append(start - last_start)
                last_start = start
                self._cycle(start)
                end = time.perf_counter()
                self._compute.append(end - start)
                next_t += PERIOD
                if end > next_t:
                    self.overruns += 1
                    if end - next_t > 0.02:  # far behind: start a new schedule, do not race
                        next_t = end
                delay = next_t - time.perf_counter()
                if delay > 0:
                    self.idle.set()
                    time.sleep(delay)
                    self.idle.clear()
        except Exception as exc:  # stop safely and say why
            self.line("error", f"control loop stopped: {type(exc).__name__}: {exc}")
        finally:
            try:
                self.backend.command(np.zeros(7))
            except Exception:
                pass
            self._tick.set()

    def _cycle(self, wall: float) -> None:
        for poll in self._polls:  # the commands received since the last cycle
            poll()
        while self._inbox:
            kind, received, payload = self._inbox.popleft()
            self._apply(kind, received, payload)
        b = self.backend
        state = self._state if self._state is not None else b.state()
        if b.fault and self.state != "FAULT":
            self._fault(b.fault)
        tip_force, sclera_force, valid, fbg = self._forces(state)
        qd = np.zeros(7)
        if self.state in ("ENABLED", "PAUSED"):
            self._watchdog(wall, state)
            if self.mode is None:
                self.mode = self._idle_mode()
            target = self.mode.target(self._mode_time(state, wall), state.tip_pose)
            out = self.controller.step(self.data, state.q, target)
            if out.status == "fault":
                self._fault(out.message)
            else:
                qd = out.qd
                if out.status != self._last_status:
                    self.line("status", out.message or f"controller: {out.status}")
            self._last_status = out.status
            if isinstance(self.mode, TrajectoryMode) and self.mode.finished(state.t):
                self._move_done()
            if isinstance(self.mode, JointServo) and self.mode.at_limit:
                self.line("warning", f"servo: {self.mode.at_limit} reached its limit")
                self.mode.at_limit = ""
        for hook in self.cycle_hooks:
            hook(self, state, wall, tip_force)
        b.command(qd)
        b.advance()
        self.cycles += 1
        after = b.state()  # what this cycle's command did: published now, used next cycle
        self._state = after if getattr(b, "stepped", False) else None
        self._put_row(self.cycles, after, qd, tip_force, sclera_force, valid, fbg)
        if self.extra_topics:
            self._tick.set()

    def _put_row(self, cycle, s, qd_cmd, tip_force, sclera_force, valid, fbg) -> None:
        """This cycle's row into the ring (its fields straight into the slot, one copy), the
        doorbell rung (the publisher's: never waits). The twist and the tool and handle
        wrenches only on the cycles their topics are due (NaN otherwise)."""
        due = self._due
        true_tip = getattr(s, "tip_force_in_base", None)
        true_sclera = getattr(s, "sclera_force_in_base", None)
        wall = time.time()
        d = due["measured_cv"]
        twist = self.robot.jacobian(s.q) @ s.qd if d and (cycle - d[1]) % d[0] == 0 else _NAN6
        d = due[GAZEBO_WRENCH]
        tool = self._wrench_in_tool(s.q, s.tip_pose, tip_force, sclera_force, true_tip,
                                    true_sclera) if d and (cycle - d[1]) % d[0] == 0 else _NAN6
        d = due[HANDLE_WRENCH]  # the handle sensor's reading (H frame): bias and noise, no
        # hand holds the server's handle; the latest reading in every row until the next (the
        # MCAP recorder sees only some rows)
        if d and ((cycle - d[1]) % d[0] == 0 or self._handle_wrench is None):
            self._handle_wrench = self._handle.read(wall, s.q, _ZERO3, _ZERO3).wrench
        handle = self._handle_wrench if d and self._handle_wrench is not None else _NAN6
        self._ring.put_parts(cycle, (
            (wall,), s.q, s.qd, qd_cmd, s.tip_pose.ravel(), tip_force, sclera_force,
            (1.0 if valid else 0.0,), _NAN9 if fbg is None else fbg, twist, tool,
            _NAN3 if true_tip is None else true_tip,
            _NAN3 if true_sclera is None else true_sclera, handle))
        p = self._publisher
        if p is not None:
            p.doorbell.ring()
            if p.doorbell.broken and not self._publisher_broken:
                self._publisher_broken = True
                self.line("error", f"topic publisher ({p.mode}) stopped: the streamed topics "
                          "are no longer written")

    def _mode_time(self, state, wall):
        return wall if getattr(self.mode, "wall_clock", False) else state.t

    def _forces(self, state):
        """(tip force in B, sclera force in B, both valid, the FBG shifts) of this cycle's
        sample (N, N, -, m); zeros and not valid where the estimate is not finite."""
        if self._monitor is None:
            return _ZERO3, _ZERO3, False, None
        if self.cycles % self._force_every:
            return self._forces_last
        fbg = state.fbg_shifts
        monitor = self._monitor
        try:
            est = monitor.step(fbg, state.q)
        except ValueError:  # shifts or joints the estimator cannot take: no estimate
            self._forces_last = (_ZERO3, _ZERO3, False, None)
            return self._forces_last
        tip = state.tip_pose[:3, :3] @ est.tip_force_in_tip[0]
        sclera = est.sclera_force_in_base[0]
        ok_tip = math.isfinite(sum(tip.tolist()))
        ok_sclera = math.isfinite(sum(sclera.tolist()))
        self._forces_last = (tip if ok_tip else _ZERO3, sclera.copy() if ok_sclera else _ZERO3,
                             ok_tip and ok_sclera, fbg)
        if len(monitor.faults) > self._faults_said:
            self._say_faults()
        return self._forces_last

    def _say_faults(self) -> None:
        faults = list(self._monitor.faults.values())
        for f in faults[self._faults_said:]:
            self.line("warning", f"fbg: grating {f.grating} declared {f.kind} (sample "
                      f"{f.sample}); estimated without it from now on")
        self._faults_said = len(faults)

    def _idle_mode(self):
        return self.default_mode() if self.default_mode is not None else HoldMode(self._eye)

    def _hold(self, why: str | None = None) -> None:
        self.mode = HoldMode(self._eye)
        if why:
            self.line("status", why)

    def _watchdog(self, wall, state) -> None:
        """A servo stream silent for more than 50 ms: hold where the robot is. A stream that
        ended on a zero velocity (or a position servo) has a still setpoint: hold that one."""
        silent = wall - self._servo_last
        mode = self.mode
        if not getattr(mode, "servo", False) or silent <= WATCHDOG:
            return
        why = (f"watchdog: no servo command for more than {WATCHDOG * 1e3:.0f} ms "
               f"({silent * 1e3:.0f} ms): holding")
        if mode.still:
            mode.servo = False  # a hold at its setpoint
            self.line("status", why + " at the last setpoint")
        else:
            self._hold(why)

    def _fault(self, why: str) -> None:
        self.state = "FAULT"
        self.mode = None
        self._cancel_move()
        self.line("error", f"fault: {why}")
        self._publish_state()

    # ---- applying commands (control thread) --------------------------------------------------
    def _apply(self, kind, received, payload) -> None:
        if kind == "state":
            return self._state_command(payload[0])
        if kind == "move_ready":
            return self._move_ready(*payload)
        topic = payload[-1]
        if self.state != "ENABLED":
            hint = " (send enable first)" if self.state in ("DISABLED", "FAULT") else \
                " (send resume first)"
            return self.line("error", f"{topic}: refused while {self.state}{hint}")
        if not self.is_homed:
            return self.line("error", f"{topic}: refused while not homed (send home first)")
        if kind == "hold":
            self._cancel_move()
            return self._hold()
        if kind.startswith("move"):
            return self._start_move(kind, payload[:-1])
        self._cancel_move()
        self._servo_last = received
        q = self.backend.state().q
        if kind in ("servo_jv", "servo_jp"):
            if not isinstance(self.mode, JointServo):
                self.mode = JointServo(self.robot, q)
            if kind == "servo_jv":
                self.mode.set_velocity(payload[0])
            else:
                self.mode.set_position(payload[0])
        else:
            if not isinstance(self.mode, CartesianServo):
                pose = self.robot.forward(q)
                self.mode = CartesianServo(pose[:3, 3] - self._centre, pose[:3, 2])
            if kind == "servo_cp":
                self.mode.set_pose(payload[0], payload[1])
            else:
                self.mode.set_twist(payload[0], payload[1])

    def _state_command(self, what: str) -> None:
        s = self.state
        if what == "enable":
            if s != "ENABLED":
                self.data.reset()
            if not self.is_busy:  # (again while enabled: back to the idle mode)
                self.state, self.mode = "ENABLED", None
        elif what == "disable":
            self._cancel_move()
            self.state, self.mode = "DISABLED", None
        elif what == "pause":
            if s != "ENABLED":
                return self.line("error", f"state_command: cannot pause while {s}")
            self._cancel_move()
            self.state = "PAUSED"
            self._hold()
        elif what == "resume":
            if s != "PAUSED":
                return self.line("error", f"state_command: cannot resume while {s}")
            self.state = "ENABLED"
            self._hold()
        elif what == "home":
            if s != "ENABLED":
                return self.line("error", f"state_command: cannot home while {s} "
                                 "(send enable first)")
            self._start_move("home", (self.home_q,))
        elif what == "unhome":
            self._cancel_move()
            self.is_homed = False
            if self.state == "ENABLED":
                self._hold()
        self.line("status", f"state_command: {what} -> {self.state}")
        self._publish_state()

    # ---- moves: planned off the control thread -----------------------------------------------
    def _start_move(self, kind, args) -> None:
        self._cancel_move()
        self._hold()
        self._move_generation += 1
        self._planning = True
        self._move_kind = kind
        self._publish_state()
        q0 = np.array(self.backend.state().q)
        th = threading.Thread(target=self._plan, args=(self._move_generation, kind, q0, args),
                              name="sheris-plan", daemon=True)
        th.start()

    def _plan(self, generation, kind, q0, args) -> None:
        try:
            from ..planning import Planner, TipTarget as PlanTarget

            if self._planner is None:
                self._planner = Planner(self.robot)
            p = self._planner
            if kind in ("move_jp", "home"):
                result = p.plan_q(q0, args[0])
            else:
                pose = self.robot.forward(q0)
                start = PlanTarget.of("start", pose[:3, 3] - self._centre, pose[:3, 2])
                result = p.plan_tip(start, PlanTarget.of("goal", args[0], args[1]), seed_q=q0)
            if not result.ok:
                raise ValueError(f"no plan ({result.status}): {result.message}")
            timed = p.time(result, limit_fraction=0.5)
            trajectory = timed.tip_trajectory(kind)
            self._inbox.append(("move_ready", time.perf_counter(), (generation, trajectory, "")))
        except Exception as exc:
            self._inbox.append(("move_ready", time.perf_counter(), (generation, None, str(exc))))

    def _move_ready(self, generation, trajectory, why) -> None:
        if generation != self._move_generation or not self._planning:
            return  # cancelled meanwhile
        self._planning = False
        if trajectory is None:
            self.line("error", f"{self._move_kind}: {why}")
            self._publish_state()
            return
        if self.state != "ENABLED":
            self._publish_state()
            return
        self.mode = TrajectoryMode(trajectory)
        self.line("status", f"{self._move_kind}: moving ({trajectory.duration:.3f} s)")
        self._publish_state()

    def _move_done(self) -> None:
        kind = self._move_kind
        self._hold(f"{kind}: reached")
        if kind == "home":
            self.is_homed = True
        self._publish_state()

    def _cancel_move(self) -> None:
        was = self._planning or isinstance(self.mode, TrajectoryMode)
        self._planning = False
        self._move_generation += 1
        if isinstance(self.mode, TrajectoryMode):
            self.mode = None
        if was:
            self._publish_state()

    @property
    def is_busy(self) -> bool:
        return self._planning or isinstance(self.mode, TrajectoryMode)

    def _publish_state(self) -> None:
        self._lines.append(("operating_state", (self.state, self.is_homed, self.is_busy)))
        self._tick.set()

    # ---- the lines thread: error, warning, status, operating_state; the extra topics ---------
    def _publish_loop(self) -> None:
        extra_last = [-1] * len(self.extra_topics)
        while True:
            self._tick.wait(0.1)
            self._tick.clear()
            stopping = self._stop.is_set() and not any(
                th.is_alive() for th in self._threads if th.name == "sheris-control")
            while self._lines:
                kind, value = self._lines.popleft()
                self._write_line(kind, value)
            if len(extra_last) != len(self.extra_topics):
                extra_last += [-1] * (len(self.extra_topics) - len(extra_last))
            snap = self._snapshot if self.extra_topics else None
            if snap is not None:
                for i, (every, publish) in enumerate(self.extra_topics):
                    if snap.cycle // every > extra_last[i] // every:
                        extra_last[i] = snap.cycle
                        publish(snap)
            if stopping:
                break
        self.state = "DISABLED" if self.state != "FAULT" else self.state
        self._write_line("operating_state", (self.state, self.is_homed, False))

    def _write_line(self, kind, value) -> None:
        w = self._writers[kind]
        if kind == "operating_state":
            if value == self._published_state:
                return
            self._published_state = value
            state, homed, busy = value
            w.write(m.OperatingState(m.Header(m.stamp(time.time())), state, homed, busy))
        else:
            w.write(m.String(value))

    def _tool_wrench(self, s: Snapshot) -> list[float]:
        """``/tool/wrench`` of a snapshot (see :meth:`_wrench_in_tool`)."""
        return self._wrench_in_tool(s.q, s.tip_pose, s.tip_force, s.sclera_force,
                                    s.true_tip_force, s.true_sclera_force)

    def _wrench_in_tool(self, q, tip_pose, tip_force, sclera_force, true_tip, true_sclera):
        """What Gazebo's F/T sensor on ``tool_mount`` measures: the tissue's forces on the
        instrument (tip and sclera, the true ones of the simulation, else the estimates) and
        their moment about the mount, in the tool frame (``child``): [N, N m] * 3."""
        tool = self.robot.link_frames(q)[5]
        R, origin = tool[:3, :3], tool[:3, 3]
        f_tip = true_tip if true_tip is not None else tip_force
        f_scl = true_sclera if true_sclera is not None else sclera_force
        trocar = np.array(self._eye.instrument_trocar_in_base)
        force = f_tip + f_scl
        torque = np.cross(tip_pose[:3, 3] - origin, f_tip) + np.cross(trocar - origin, f_scl)
        return [*(R.T @ force).tolist(), *(R.T @ torque).tolist()]

    # ---- numbers -----------------------------------------------------------------------------
    def loop_stats(self) -> dict:
        """Loop period and compute time (s): median and p99; overrun share."""
        p = np.array(self._periods) if self._periods else np.zeros(1)
        c = np.array(self._compute) if self._compute else np.zeros(1)
        return {"cycles": self.cycles, "period_median": float(np.median(p)),
                "period_p99": float(np.percentile(p, 99)),
                "compute_median": float(np.median(c)), "compute_p99": float(np.percentile(c, 99)),
                "overrun_share": self.overruns / max(self.cycles, 1)}
