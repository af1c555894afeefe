"""``--view [HOST:]PORT`` (the live 3-D web view) for the commands that run a loop, and
``sheris view RUN``: replay a saved run in the browser with a time slider.

The view binds to 127.0.0.1 unless a host is given; the address is printed on standard error
(standard output stays the command's, for ``--json``).
"""

from __future__ import annotations

import argparse
import json
import sys
import time

VIEW_HELP = ("open the live 3-D web view at [HOST:]PORT (default host 127.0.0.1, this machine "
             "only; port 0: any free one); the run is paced to the wall clock")


def _address(text: str) -> tuple[str, int]:
    """``--view``'s value, checked as argparse reads it (before any work)."""
    from ..view.address import parse_address

    try:
        return parse_address(text, "")
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc).lstrip(": ")) from None


def add_view_option(p, *, extra: str = "") -> None:
    p.add_argument("--view", metavar="[HOST:]PORT", type=_address, default=None,
                   help=VIEW_HELP + extra)


def open_view(args, robot, **kwargs):
    """The :class:`~sheris.view.LiveView` asked for by ``--view`` (started, address printed),
    or None without the option. ``ValueError`` naming ``--view`` for a bad address or one
    that cannot be bound."""
    if getattr(args, "view", None) is None:
        return None
    from ..view.server import LiveView

    host, port = args.view
    try:
        view = LiveView(robot, host, port, **kwargs)
    except OSError as exc:
        raise ValueError(f"--view: cannot listen on {host}:{port} "
                         f"({exc.strerror or exc})") from None
    print(f"view: {view.url} (open it in a browser)", file=sys.stderr, flush=True)
    return view.start()


def register(sub) -> None:
    p = sub.add_parser("view", help="replay a saved run in the browser (live 3-D view with a "
                       "time slider)")
    p.add_argument("run", metavar="RUN", help="a recording (.npz from --record), a run file "
                   "(.npz from evaluate --save-runs) or an MCAP log (.mcap from --mcap)")
    p.add_argument("--view", metavar="[HOST:]PORT", type=_address, default="8080",
                   help="where to serve it (default 8080 on 127.0.0.1)")
    p.add_argument("--speed", type=float, default=1.0, help="playback speed (default 1)")
    p.add_argument("--duration", type=float, default=None, metavar="S",
                   help="stop after S seconds of wall time (default: until Ctrl-C)")
    p.add_argument("--json", action="store_true",
                   help="print what was served as JSON at the end (SI units: s)")
    p.set_defaults(func=view_run)


def load_run(path):
    """The :class:`~sheris.sim.Recording` in ``path``: a recording, an evaluation run file (its
    recording) or an MCAP log (``--mcap``). ``ValueError`` saying why none reads."""
    from ..evaluation import EvaluationRun
    from ..sim import Recording

    if str(path).endswith(".mcap"):
        from ..logs.reader import read_recording

        try:
            return read_recording(path)
        except ValueError as exc:
            raise ValueError(f"RUN: {exc}") from None
    try:
        return Recording.load(path)
    except ValueError as first:
        try:
            return EvaluationRun.load(path).recording
        except ValueError:
            raise ValueError(f"RUN: {first}") from None


def view_run(args) -> int:
    from ..view.replay import Replay
    from .main import load_robot

    if not (args.speed > 0 and args.speed <= 100):
        raise ValueError(f"--speed: expected a number in (0, 100] (got {args.speed!r})")
    if args.duration is not None and not args.duration > 0:
        raise ValueError(f"--duration: expected a positive number of seconds "
                         f"(got {args.duration!r})")
    recording = load_run(args.run)
    if len(recording) == 0:
        raise ValueError(f"RUN: the recording has no samples (got {args.run!r})")
    robot = load_robot(args)
    view = open_view(args, robot)
    url, shown = view.url, 0
    try:
        replay = Replay(view, recording, speed=args.speed)
        t_end = None if args.duration is None else time.monotonic() + args.duration
        while t_end is None or time.monotonic() < t_end:
            shown = replay.tick()
            time.sleep(1.0 / view.rate)
    except KeyboardInterrupt:
        pass
    finally:
        view.stop()
    summary = {"url": url, "samples": len(recording), "duration": recording.duration,
               "time_shown": float(recording.t[shown])}
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        print(f"sheris view: served {summary['samples']} samples "
              f"({summary['duration']:.3f} s) at {url}")
    return 0
