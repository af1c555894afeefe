"""The ``sheris`` command line: one subcommand module per area of sheris.

Each module in ``AREAS`` exposes ``register(subparsers)``, adding its subcommands; each
subcommand sets ``func(args) -> int``. Errors in the user's input (``ValueError``, including
``ParameterError``) are printed as one line, exit code 2; no traceback.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys

AREAS = ("kinematics", "force", "planning", "sim", "control", "ros2")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="sheris",
        description="SHER + I²RIS: kinematics, force sensing, planning, simulation, control. "
                    "Units: m, rad, N, s.")
    parser.add_argument("--robot", metavar="TOML", default=None,
                        help="robot parameter file (default: the shipped nominal robot)")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for area in AREAS:
        try:
            module = importlib.import_module(f"sheris.cli.{area}")
        except ModuleNotFoundError as exc:
            if exc.name != f"sheris.cli.{area}":
                raise
            continue
        module.register(sub)
    return parser


def load_robot(args: argparse.Namespace):
    """The robot named by ``--robot`` (or the reference robot)."""
    from sheris import Robot

    return Robot.from_file(args.robot) if args.robot else Robot.reference()


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except ValueError as exc:
        print(f"sheris {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # output piped into a reader that stopped early (| head)
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 1


if __name__ == "__main__":
    sys.exit(main())
