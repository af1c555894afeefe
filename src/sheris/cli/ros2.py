"""``sheris serve``: the simulated robot as a ROS 2 node (CRTK topics, the Gazebo velocity
interface), optionally teleoperated from ROS 2 devices or driving a remote robot.

Runs until Ctrl-C / SIGTERM (clean shutdown) or ``--duration``. Prints one ``ready`` line once
the node is up, and the loop's numbers at the end. See docs/ros2.md.
"""

from __future__ import annotations

import json
import signal
import sys
import threading
import time

from .mcaplog import add_mcap_option, mcap_path, record_live
from .view import add_view_option, open_view
from .plant_option import add_plant_option


def register(sub) -> None:
    p = sub.add_parser("serve", help="run the robot as a ROS 2 node (CRTK topics over DDS)")
    p.add_argument("--namespace", default="/SHER", help="topic namespace (default /SHER)")
    p.add_argument("--duration", type=float, default=None, metavar="S",
                   help="stop after S seconds of wall time (default: until Ctrl-C / SIGTERM)")
    p.add_argument("--network", action="store_true",
                   help="discover peers on every interface (default: this host only; "
                   "CYCLONEDDS_URI, when set, is used instead)")
    p.add_argument("--rate", action="append", default=[], metavar="TOPIC=HZ",
                   help="publishing rate of a topic (0: off), e.g. measured_cp=1000; repeatable")
    p.add_argument("--force-rate", type=float, default=1000.0, metavar="HZ",
                   help="FBG read and force estimate rate (default 1000: every cycle; lower it "
                   "on a loaded host; 0: off)")
    p.add_argument("--publisher", choices=("process", "thread"), default="process",
                   help="where the streamed topics are written: a separate process (default: "
                   "its own GIL, off the loop's core) or a thread of this one (the old way)")
    p.add_argument("--priority", type=int, default=50, metavar="N",
                   help="SCHED_FIFO priority of the control loop thread, 1-99 (default 50, "
                   "as ros2_control; the topic publisher one below; 0: normal scheduling; "
                   "needs the privilege, else it runs at normal priority and says so on status)")
    p.add_argument("--no-gazebo", action="store_true",
                   help="without the Gazebo topics (/joint_states, /velocity_controller/commands,"
                   " /tool/wrench)")
    p.add_argument("--nice", type=int, default=-10, metavar="N",
                   help="scheduling niceness for this process, a real-time loop's claim on "
                   "the CPU (default -10; needs the privilege, else it runs at normal "
                   "priority and says so)")
    p.add_argument("--seed", type=int, default=0, help="sensor noise seed (default 0)")
    p.add_argument("--json", action="store_true",
                   help="print the final loop statistics as JSON (SI units: s)")
    p.add_argument("--config", metavar="TOML", default=None,
                   help="controller (and teleop) configuration ([control], [teleop] tables)")
    p.add_argument("--teleop", choices=("omni", "joy"), default=None,
                   help="teleoperate from a Phantom Omni (omni_common and CRTK device topics) "
                   "or a gamepad (/joy)")
    p.add_argument("--device", default="phantom", metavar="NAME",
                   help="the Omni's name: /NAME/pose, /NAME/button (default phantom)")
    p.add_argument("--crtk-device", default="arm", metavar="NAME",
                   help="the CRTK device name: /NAME/measured_cp, /NAME/button1 (default arm)")
    p.add_argument("--joy-map", default=None, metavar="SPEC",
                   help="gamepad map, e.g. x=0,y=1,z=4,yaw=3,pitch=-1,deadman=5,clutch=4,hold=0,"
                   "bend=6 (axes, buttons; a minus sign inverts an axis)")
    mode = p.add_mutually_exclusive_group()
    mode.add_argument("--robot", dest="remote", default=None, metavar="crtk:/NS",
                      help="drive a remote joint-level CRTK robot (measured_js, servo_jv, "
                      "operating_state under NS) instead of the in-process simulation")
    mode.add_argument("--driver", action="store_true",
                      help="run the bare simulation as a joint-level CRTK robot (no "
                      "controller, no fixtures: it obeys servo_jv)")
    add_mcap_option(p)
    add_view_option(p, extra="; without --teleop, the view's target gizmo teleoperates "
                    "the robot once enabled")
    add_plant_option(p)
    p.set_defaults(func=serve)


def _rates(specs) -> dict:
    out = {}
    for spec in specs:
        name, sep, value = spec.partition("=")
        if not sep:
            raise ValueError(f"--rate: expected TOPIC=HZ (got {spec!r})")
        try:
            out[name] = float(value)
        except ValueError:
            raise ValueError(f"--rate {name}: expected a number of Hz (got {value!r})") from None
    return out


def _claim_cpu(nice: int) -> None:
    """Raise this process's scheduling priority (a 1 kHz loop on a shared host)."""
    if not -20 <= nice <= 19:
        raise ValueError(f"--nice: expected -20 to 19 (got {nice!r})")
    import os

    try:
        os.setpriority(os.PRIO_PROCESS, 0, nice)
    except OSError as exc:
        print(f"sheris serve: note: running at normal priority ({exc.strerror})", flush=True)


def _view(args, robot, server):
    """``--view``: the live view on the robot node (read in the view's thread), its buttons as
    state commands, and the gizmo as the teleoperation source unless ``--teleop`` is given."""
    if args.view is None:
        return None
    from ..ros2.server import _controller_config
    from ..view import GizmoDevice
    from ..view.loops import watch_node
    from ..view.server import COMMANDS

    teleop_config = _controller_config(args)[1]
    gizmo = None if args.teleop else GizmoDevice(teleop_config)
    view = open_view(args, robot, controls=COMMANDS, gizmo=gizmo,
                     controller_config=server.node.config)
    watch_node(server.node, view, gizmo, teleop_config)
    return view


def serve(args) -> int:
    from .main import load_robot

    if args.duration is not None and not (args.duration > 0 and args.duration < 1e9):
        raise ValueError(f"--duration: expected a positive number of seconds "
                         f"(got {args.duration!r})")
    rates = _rates(args.rate)
    mcap = mcap_path(args)
    if args.view is not None and args.driver:
        raise ValueError("--view: not with --driver (the bare driver has no tip or controller "
                         "to show)")
    robot = load_robot(args)
    from ..ros2 import dds
    from ..ros2.server import build

    namespace = dds.namespace(args.namespace)
    sys.setswitchinterval(2e-4)  # the control thread must get the GIL back within its cycle
    _claim_cpu(args.nice)  # before any thread starts: Linux threads inherit it, Cyclone's too
    from ..ros2.publisher import check_priority

    priority = check_priority(args.priority)  # Cyclone's data threads one below the loop
    node = dds.Node(network=args.network, priority=max(priority - 1, 0))
    recorder = view = None
    try:
        server = build(robot, node, args, namespace, rates)
        recorder = record_live(mcap, server.node)
        view = _view(args, robot, server)
        stop = threading.Event()
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, lambda *_: stop.set())
        server.start()
        print(f"sheris serve: ready ({server.describe()}, domain {node.domain}, "
              f"{'network' if args.network else 'localhost only'})", flush=True)
        t_end = None if args.duration is None else time.monotonic() + args.duration
        while not stop.is_set() and server.running:
            stop.wait(0.1 if t_end is None else max(min(0.1, t_end - time.monotonic()), 0.0))
            if t_end is not None and time.monotonic() >= t_end:
                break
        server.stop()
        if recorder is not None:
            print(f"sheris serve: MCAP log {recorder.close()} ({recorder.log.messages} messages)",
                  file=sys.stderr if args.json else sys.stdout, flush=True)
        if args.json:
            print(json.dumps({"stopped": "cleanly", **server.node.loop_stats()}, default=float),
                  flush=True)
        else:
            print(f"sheris serve: stopped cleanly ({server.summary()})", flush=True)
    finally:
        if view is not None:
            view.stop()
        if recorder is not None:
            recorder.close()
        node.close()
    return 0
