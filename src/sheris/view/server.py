"""The live 3-D web view (viser): the eye and the tool in the eye frame (mm), a status panel, the
target gizmo; a browser opens it at :attr:`LiveView.url`.

The control loop only calls :meth:`LiveView.publish` (one assignment), and only when
:attr:`LiveView.wants_frame` says the view is ready for one (building a frame costs a fraction
of a cycle: done every cycle it would slow a 1 kHz loop by a quarter; at the view's rate it is
lost in the noise). The view's own thread wakes at ``rate`` Hz, and when a browser is
connected and a new frame is there, it moves the scene's nodes, computes the clearances from the joints (its own controller instance, never
the loop's) and rewrites the panel. Buttons (enable, hold, resume) land in
:attr:`LiveView.commands` for the loop to apply in its own thread; camera presets act on the
browsers directly.
"""

from __future__ import annotations

import collections
import contextlib
import io
import math
import socket
import sys
import threading
import time

import numpy as np

from ..geometry.meshes import sphere_cap
from .address import DEFAULT_HOST
from .frame import ViewFrame
from .scene import (MM, EyeScene, ToolPose, cylinder_between, force_arrow, quaternion_of,
                    quaternion_z_to)

#: Colours (RGB 0-255), as the MJCF scene's materials.
COLOURS = {"sclera": (242, 237, 224), "retina": (217, 89, 56), "lens": (153, 204, 255),
           "light_pipe": (230, 230, 153), "cone": (255, 244, 170), "trocar": (51, 115, 230),
           "shaft": (184, 184, 194), "snake": (217, 166, 51), "tip": (230, 26, 26),
           "trail": (20, 120, 200), "target": (40, 180, 80), "rcm": (20, 200, 120),
           "estimate": (40, 90, 230), "true": (220, 30, 30), "sclera_force": (150, 60, 200)}
#: The interpreter's thread switch interval (s) while a view runs (see :meth:`LiveView.start`).
SWITCH_INTERVAL = 2e-4
#: Buttons that become :attr:`LiveView.commands` entries.
COMMANDS = ("enable", "hold", "resume")
#: Tip positions kept in the trail, and the move (mm) that adds one.
TRAIL_POINTS, TRAIL_STEP = 600, 0.005
#: Rate (Hz) of the panel's text and the trail, the larger messages (each on a frame of its
#: own: no frame carries both).
SLOW_RATE = 5.0
#: The longest the view's thread waits at a tick for the loop's next frame (s). It asks for one
#: and draws as soon as it is there, right after the loop's cycle: the drawing then runs in the
#: loop's sleep, not in the middle of its work (where the two threads would trade the
#: interpreter every switch interval, stretching the cycle).
FRESH_WAIT = 0.01
#: The longest a piece of a frame waits for the loop's sleep (s): a loop that stopped, or
#: runs behind and never sleeps, does not stop the view.
IDLE_WAIT = 0.003
GOOD, WARN, BAD = "#1a7f37", "#b07d00", "#cf222e"


def check_host(host: str) -> None:
    """``OSError`` (saying why) unless this machine can listen on ``host`` (a busy port is not
    checked: viser then moves on to the next free one)."""
    try:
        family, _, _, _, address = socket.getaddrinfo(host, 0, type=socket.SOCK_STREAM)[0]
    except socket.gaierror as exc:
        raise OSError(f"unknown host {host!r} ({exc.strerror})") from None
    with socket.socket(family, socket.SOCK_STREAM) as probe:
        probe.bind(address[:2] if family == socket.AF_INET else address)


def _quiet():
    return contextlib.redirect_stdout(io.StringIO())


def _html_colour(value: float, limit: float, *, below_is_bad: bool = True) -> str:
    """Green, amber within twice the limit, red past it (NaN: grey)."""
    if not math.isfinite(value):
        return "#888"
    if below_is_bad:
        return BAD if value < limit else WARN if value < 2.0 * limit else GOOD
    return BAD if value > limit else WARN if value > 0.5 * limit else GOOD


class LiveView:
    """A viser server showing one robot in its eye (mutable; :meth:`start`, :meth:`stop`, or
    use it as a context manager).

    ``controls``: the buttons of :data:`COMMANDS` the loop honours (none: a view only);
    ``gizmo``: a :class:`~sheris.view.gizmo.GizmoDevice` the target gizmo drives (None: no
    gizmo); ``controller_config``: the limits the clearances are coloured against; ``rate``:
    updates per second (Hz)."""

    def __init__(self, robot, host: str = DEFAULT_HOST, port: int = 8080, *, controls=(),
                 gizmo=None, controller_config=None, rate: float = 30.0,
                 title: str = "sheris live view"):
        import viser

        from ..control import Controller, ControllerConfig

        if not 1.0 <= rate <= 240.0:
            raise ValueError(f"rate: expected 1 to 240 Hz (got {rate!r})")
        for c in controls:
            if c not in COMMANDS:
                raise ValueError(f"controls: expected some of {list(COMMANDS)} (got {c!r})")
        self.robot = robot
        self.config = ControllerConfig() if controller_config is None else controller_config
        self._controller = Controller(robot, self.config)
        self._data = self._controller.new_data()
        self.eye = EyeScene.of(robot)
        self.rate = float(rate)
        self.gizmo = gizmo
        self.commands: collections.deque = collections.deque()
        self.updates = 0  # frames drawn
        self._frame: ViewFrame | None = None
        #: True when the view will draw the next published frame (the loop builds one then)
        self.wants_frame = True
        #: drawing paused: the view sends nothing and the loop builds no frame
        self.paused = False
        #: a callable -> ViewFrame | None polled by the view's thread in place of publish()
        self.source = None
        #: the loop calls :meth:`cycle_done` after its cycles (a ``source`` the view then
        #: reads right after a cycle, as it draws a published frame)
        self.source_cycles = False
        self._fresh = threading.Event()  # a frame was published (or a cycle done) as asked
        #: an Event the loop sets while it sleeps between cycles (None: none): the view draws
        #: in pieces, each when it is set, so that it does not take the interpreter mid-cycle
        self.loop_idle: threading.Event | None = None
        self._drawn: ViewFrame | None = None
        self._trail: collections.deque = collections.deque(maxlen=TRAIL_POINTS)
        self._snap = None  # a gizmo pose to show (set by the loop's thread, drawn here)
        self._panel_text = ""
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        check_host(host)  # viser would retry an address it cannot bind forever
        with _quiet():  # viser prints its own banner; the command prints the address
            self.server = viser.ViserServer(host=host, port=port, label=title, verbose=False)
        self.host = host
        self.port = self.server.get_port()
        self._build_scene()
        self._build_panel(controls, title)
        if gizmo is not None:
            self._build_gizmo()
        self.server.on_client_connect(self._on_connect)
        self.server.on_client_disconnect(lambda client: self._clients_changed())

    # ---- life ----------------------------------------------------------------------------------
    @property
    def url(self) -> str:
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"http://{host}:{self.port}"

    def start(self) -> LiveView:
        # The loop thread must get the interpreter back within a fraction of its cycle while
        # the view's threads draw and send (Python's default hand-over is every 5 ms).
        sys.setswitchinterval(min(sys.getswitchinterval(), SWITCH_INTERVAL))
        if self._thread is None:
            self._thread = threading.Thread(target=self._run, name="sheris-view", daemon=True)
            self._thread.start()
        return self

    def stop(self) -> None:
        """Stop the update thread and the web server (idempotent)."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5.0)
            self._thread = None
        if self.server is not None:
            with _quiet():
                self.server.stop()
            self.server = None

    def __enter__(self) -> LiveView:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()

    def publish(self, frame: ViewFrame) -> None:
        """The latest frame (called from the loop; never blocks)."""
        self._frame = frame
        self.wants_frame = False
        self._fresh.set()

    def cycle_done(self) -> None:
        """For a ``source``: the loop's cycle just ended (called from the loop; never
        blocks): when the view asked for a frame, it reads the source now."""
        if self.wants_frame:
            self.wants_frame = False
            self._fresh.set()

    def snap_gizmo(self, position_in_eye, R_in_eye) -> None:
        """Show the gizmo at this pose (m, 3x3), e.g. on the tip when teleoperation engages."""
        self._snap = (np.array(position_in_eye, dtype=float), np.array(R_in_eye, dtype=float))

    def set_trail(self, points_in_eye_mm) -> None:
        """Replace the tip's trail (points (N, 3) in E, mm), e.g. a replay's path so far."""
        self._trail = collections.deque((np.asarray(p, dtype=float) for p in points_in_eye_mm),
                                        maxlen=max(TRAIL_POINTS, len(points_in_eye_mm)))

    def clients(self) -> int:
        return 0 if self.server is None else len(self.server.get_clients())

    # ---- the scene -----------------------------------------------------------------------------
    def _build_scene(self) -> None:
        s, e = self.server.scene, self.eye
        s.set_up_direction("+z")
        # plain lights, no environment map: nothing to download (the view works offline) and
        # cheap to draw in a software renderer
        s.configure_environment_map(None)
        s.configure_default_lights(True, cast_shadow=False)
        s.add_light_ambient("/lights/ambient", intensity=0.6)
        s.add_icosphere("/eye/sclera", e.radius, COLOURS["sclera"], subdivisions=4,
                        opacity=0.18, side="double", cast_shadow=False, receive_shadow=False)
        v, f = sphere_cap(0.997 * e.radius, e.retina_polar_from, rings=16, sectors=48)
        s.add_mesh_simple("/eye/retina", v, f, color=COLOURS["retina"], side="back")
        v, f = sphere_cap(e.radius - e.retina_margin, e.retina_polar_from, rings=8, sectors=24)
        s.add_mesh_simple("/eye/retina_margin", v, f, color=(255, 255, 255), opacity=0.15,
                          side="double", cast_shadow=False, receive_shadow=False)
        s.add_icosphere("/eye/lens", 1.0, COLOURS["lens"], subdivisions=4, opacity=0.35,
                        scale=tuple(e.lens_semi_axes), position=tuple(e.lens_centre))
        for name, point in (("instrument", e.instrument_trocar), ("light_pipe",
                                                                  e.light_pipe_trocar)):
            normal = point / np.linalg.norm(point)
            s.add_cylinder(f"/eye/trocar_{name}", 1.1, 0.5, COLOURS["trocar"],
                           position=tuple(point + 0.15 * normal), wxyz=quaternion_z_to(normal))
        mid, quat, length = cylinder_between(e.light_pipe_start, e.light_pipe_tip)
        s.add_cylinder("/eye/light_pipe", e.light_pipe_radius, length, COLOURS["light_pipe"],
                       position=tuple(mid), wxyz=quat)
        v, f = e.light_cone()
        s.add_mesh_simple("/eye/light_cone", v, f, color=COLOURS["cone"], opacity=0.2,
                          side="double", cast_shadow=False, receive_shadow=False)
        s.add_icosphere("/eye/rcm", 0.2, COLOURS["rcm"], position=tuple(e.instrument_trocar))
        p = self.robot.params
        tool = ToolPose.of(self.robot, np.clip(np.zeros(7), self.robot.lower, self.robot.upper))
        segments = tool.segments()
        colours = np.array([COLOURS["shaft"]] + [COLOURS["snake"]] * (len(segments) - 1),
                           dtype=np.uint8)
        # one node, one message a frame: the shaft and the snake share their radius
        self._tool = s.add_line_segments("/tool/axis", segments,
                                         np.repeat(colours[:, None], 2, axis=1),
                                         thickness=2.0 * p.tool.shaft_radius * MM)
        self._tip = s.add_icosphere("/tool/tip", p.snake.radius * MM, COLOURS["tip"],
                                    position=tuple(tool.tip))
        self._trail_node = s.add_line_segments("/tool/trail", np.zeros((1, 2, 3)),
                                               COLOURS["trail"], thickness=2.0,
                                               thickness_units="screen", visible=False)
        self._target = s.add_frame("/target", axes_length=1.0, axes_radius=0.05,
                                   origin_radius=0.15, origin_color=COLOURS["target"],
                                   visible=False)
        self._forces = s.add_arrows("/forces", np.zeros((1, 2, 3)), (0, 0, 0), shaft_radius=0.05,
                                    head_radius=0.15, head_length=0.3, visible=False)
        self._forces_shown: tuple = ()
        self._tip_shown: tuple = ()  # the last position, orientation... sent (no resend)
        self._target_shown: tuple = ((), (), ())  # position, wxyz, direction
        self.server.initial_camera.position = tuple(self._orbit_position())
        self.server.initial_camera.look_at = (0.0, 0.0, 0.0)
        self.server.initial_camera.up = (0.0, 0.0, 1.0)

    def _orbit_position(self) -> np.ndarray:
        r = self.eye.radius
        return np.array([1.1 * r, -1.7 * r, 1.5 * r])

    def set_camera(self, preset: str, client=None) -> None:
        """``"microscope"``: down the eye's optical axis (-z of E), image x along E's x;
        ``"orbit"``: from the front and above. On one client or all."""
        if preset == "microscope":
            position, up = self.eye.microscope_position, (0.0, 1.0, 0.0)
        elif preset == "orbit":
            position, up = self._orbit_position(), (0.0, 0.0, 1.0)
        else:
            raise ValueError(f"preset: expected 'microscope' or 'orbit' (got {preset!r})")
        targets = [client] if client is not None else list(self.server.get_clients().values())
        for c in targets:
            with c.atomic():
                c.camera.up_direction = up
                c.camera.position = tuple(position)
                c.camera.look_at = (0.0, 0.0, 0.0)

    # ---- the panel -----------------------------------------------------------------------------
    def _build_panel(self, controls, title: str) -> None:
        gui = self.server.gui
        gui.add_markdown(f"**{title}** (eye frame, mm)")
        self._panel = gui.add_html("<i>waiting for the first cycle</i>")
        if controls:
            with gui.add_folder("Robot"):
                for name in controls:
                    button = gui.add_button(name.capitalize())
                    button.on_click(lambda _, name=name: self.commands.append(name))
        with gui.add_folder("Camera"):
            for preset in ("microscope", "orbit"):
                button = gui.add_button(preset.capitalize())
                button.on_click(lambda event, preset=preset: self.set_camera(preset,
                                                                             event.client))

    def panel_html(self, frame: ViewFrame, clearances) -> str:
        """The panel's text for a frame and its clearances (mm, um, ms)."""
        cfg, eye = self.config, self.robot.eye
        status = frame.status
        colour = GOOD if status == "ok" else WARN if status in ("relaxed", "deadline", "-") \
            else BAD
        if status == "relaxed" and frame.relaxed:
            status += ": " + ", ".join(frame.relaxed)
        if status in ("safe_stop", "fault"):
            status = "safe stop" if status == "safe_stop" else "FAULT"
        rows = [("time", f"{frame.t:.3f} s"), ("state / mode", frame.state),
                ("controller", f'<b style="color:{colour}">{status}</b>')]
        if clearances is not None:
            c = clearances  # value, limit (m); below the limit is bad but for the RCM error
            for name, value, limit, low in (
                    ("lens", c.lens, cfg.lens_clearance, True),
                    ("light pipe", c.light_pipe, cfg.light_pipe_clearance, True),
                    ("retina", c.retina, eye.retina_margin, True),
                    ("RCM error", c.rcm_error, cfg.rcm_tolerance, False)):
                text = f"{value * 1e6:.1f} um" if not low else f"{value * MM:.3f} mm"
                colour = _html_colour(value, limit, below_is_bad=low)
                rows.append((name, f'<b style="color:{colour}">{text}</b>'))
        ms = frame.cycle_seconds * 1e3
        rows.append(("cycle time", f"{ms:.3f} ms" if math.isfinite(ms) else "-"))
        if frame.message:
            rows.append(("message", frame.message[:160]))
        body = "".join(f"<tr><td>{k}</td><td style='text-align:right'>{v}</td></tr>"
                       for k, v in rows)
        return f"<table style='width:100%;font-size:0.85em'>{body}</table>"

    # ---- the gizmo -----------------------------------------------------------------------------
    def _build_gizmo(self) -> None:
        self._gizmo = self.server.scene.add_transform_controls(
            "/gizmo", scale=3.0, line_width=2.0, depth_test=False, visible=False)

        @self._gizmo.on_update
        def _moved(event) -> None:
            handle = event.target
            self.gizmo.set_pose(np.asarray(handle.position, dtype=float) / MM, handle.wxyz)

        self.gizmo.on_snap = self.snap_gizmo

    def _on_connect(self, client) -> None:
        self._clients_changed()
        self._drawn = None  # draw the latest frame for the newcomer
        self.wants_frame = True

    def _clients_changed(self) -> None:
        if self.gizmo is not None and self.server is not None:
            self.gizmo.connected = len(self.server.get_clients()) > 0
            if not self.gizmo.connected:  # resume only by Enable, the gizmo back on the tip
                self.gizmo.disengage()

    # ---- the update thread ---------------------------------------------------------------------
    def _run(self) -> None:
        period = 1.0 / self.rate
        next_t = time.perf_counter()
        while not self._stop.wait(max(0.0, next_t - time.perf_counter())):
            next_t += period  # a late tick is made up once; far behind, start afresh
            if time.perf_counter() - next_t > period:
                next_t = time.perf_counter()
            try:
                self._await_frame()
                self.draw_pending()
            except Exception as exc:  # a view must never take the loop down: say it, go on
                print(f"sheris view: update failed: {type(exc).__name__}: {exc}", flush=True)

    def _await_frame(self) -> None:
        """With someone watching: ask the loop for its next frame and wait for it (up to
        :data:`FRESH_WAIT`; a loop that has stopped publishing leaves the last frame)."""
        if self.paused or (self.source is not None and not self.source_cycles) \
                or not self.clients():
            return
        self._fresh.clear()
        self.wants_frame = True
        self._fresh.wait(FRESH_WAIT)

    def draw_pending(self) -> bool:
        """Draw the latest frame if it is new and someone watches; True if drawn."""
        snap, self._snap = self._snap, None
        if snap is not None and self.gizmo is not None:
            self._gizmo.position = tuple(snap[0] * MM)
            self._gizmo.wxyz = tuple(quaternion_of(snap[1]))
            self._gizmo.visible = True
        if self.paused or not self.clients():
            self.wants_frame = not self.paused and self.wants_frame
            return False
        frame = self._frame if self.source is None else self.source()
        if frame is None or frame is self._drawn:
            self.wants_frame = True
            return False
        self.draw(frame)
        self._drawn = frame
        self.updates += 1
        # the next tick asks for the next frame (a frame built now would wait there unused)
        self.wants_frame = self.source is not None and not self.source_cycles
        return True

    def clearances(self, frame: ViewFrame):
        """The frame's clearances (:class:`~sheris.control.Clearances`, m) from its joints,
        or None when they cannot be computed (joints outside what the model accepts)."""
        from ..control.target import TipTarget

        pose = frame.tip_pose_in_base
        try:
            hold = TipTarget.make(pose[:3, 3] - self.robot.eye.centre_in_base, pose[:3, 2])
            return self._controller.build(self._data, frame.q, hold)[1]
        except ValueError:
            return None

    def _between_cycles(self) -> None:
        """Wait (up to a few ms) until the loop sleeps between its cycles, if it says when."""
        idle = self.loop_idle
        if idle is not None:
            idle.wait(IDLE_WAIT)

    def draw(self, frame: ViewFrame) -> None:
        """Move every node to ``frame`` (the view's thread), in pieces each started while the
        loop sleeps (:attr:`loop_idle`)."""
        wait = self._between_cycles
        wait()
        tool = ToolPose.of(self.robot, frame.q)
        if not self._trail or np.linalg.norm(self._trail[-1] - tool.tip) > TRAIL_STEP:
            self._trail.append(tool.tip)
        # the panel and the trail (the large messages) at a few Hz, on frames of their own;
        # the scene every frame, each node only when it changed
        every = max(2, round(self.rate / SLOW_RATE))
        k = self.updates % every
        segments = tool.segments()
        wait()
        with self.server.atomic():
            self._tool.points = segments
            tip = tuple(tool.tip.tolist())
            if tip != self._tip_shown:
                self._tip.position = self._tip_shown = tip
        wait()
        with self.server.atomic():
            if frame.target_in_eye is not None:
                self._draw_target(frame)
            self._draw_forces(frame, tool)
        if k == 0 and len(self._trail) > 1:
            wait()
            trail = np.array(self._trail)
            with self.server.atomic():
                self._trail_node.points = np.stack([trail[:-1], trail[1:]], axis=1)
                self._trail_node.visible = True
        if k == every // 2 or not self.updates:  # (the first frame: a trail of one)
            wait()
            text = self.panel_html(frame, self.clearances(frame))
            if text != self._panel_text:
                wait()
                self._panel.content = text
                self._panel_text = text

    def _draw_target(self, frame: ViewFrame) -> None:
        """The target's frame, its messages only for what changed."""
        position = tuple((np.asarray(frame.target_in_eye, dtype=float) * MM).tolist())
        shown = self._target_shown
        if position != shown[0]:
            self._target.position = position
        wxyz = shown[1]
        if frame.target_direction is not None:
            direction = tuple(np.asarray(frame.target_direction, dtype=float).tolist())
            if direction != shown[2]:
                wxyz = tuple(quaternion_z_to(direction).tolist())
                self._target.wxyz = wxyz
                shown = (shown[0], wxyz, direction)
        if not self._target.visible:
            self._target.visible = True
        self._target_shown = (position, wxyz, shown[2])

    def _draw_forces(self, frame: ViewFrame, tool: ToolPose) -> None:
        """The estimated and true tip forces at the tip, the sclera force at the trocar: one
        arrows node (its colours resent only when the set of forces shown changes)."""
        trocar = self.eye.instrument_trocar
        shown, arrows = [], []
        for name, origin, force in (("estimate", tool.tip, frame.tip_force_estimate_in_base),
                                    ("true", tool.tip, frame.tip_force_in_base),
                                    ("sclera_force", trocar, frame.sclera_force_in_base)):
            if force is not None and float(np.linalg.norm(force)) > 1e-6:
                shown.append(name)
                arrows.append(force_arrow(origin, force))
        node = self._forces
        if arrows:
            node.points = np.array(arrows)
            if tuple(shown) != self._forces_shown:
                node.colors = np.array([COLOURS[n] for n in shown], dtype=np.uint8)
        if tuple(shown) != self._forces_shown:
            node.visible = bool(arrows)
            self._forces_shown = tuple(shown)
