"""The ``sheris`` command line: one subcommand module per area of sheris.

Each module in ``AREAS`` exposes ``register(subparsers)``, adding its subcommands; each
subcommand sets ``func(args) -> int``. Errors in the user's input (``ValueError``, including
``ParameterError``) are printed as one line, exit code 2; no traceback. Ctrl-C stops a command
with exit code 130 (the long ones first print a summary of what they did); no traceback.

``--robot`` is accepted before the subcommand and after it; the parameter file is validated
whole on load, the sections other areas own (``force_sensor``) included.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys

AREAS = (
    "kinematics",
    "force",
    "planning",
    "sim",
    "control",
    "fuzz",
    "ros2",
    "view",
    "study",
)

#: Exit code of a command stopped by Ctrl-C (128 + SIGINT, as the shells report it).
INTERRUPTED = 130

#: Sections of the parameter file that other areas own, and their validators
#: (``module:function`` taking the ``RobotParams``): the model layer keeps them unparsed and
#: must not import those areas; the command line sits above every area and checks them all.
SECTION_VALIDATORS = {"force_sensor": "sheris.force.params:from_robot_params",
                      "plant": "sheris.sim.plant_params:from_robot_params",
                      "handle_sensor": "sheris.sim.handle:from_robot_params"}

_ROBOT_HELP = "robot parameter file (default: the shipped nominal robot)"


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("sheris")
    except PackageNotFoundError:  # running from a source tree that was never installed
        from sheris import __version__
        return __version__


def _leaf_parsers(parser: argparse.ArgumentParser):
    """The parsers of every (sub)subcommand under ``parser``."""
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for sub in dict.fromkeys(action.choices.values()):  # aliases share a parser
                yield sub
                yield from _leaf_parsers(sub)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="sheris",
        description="SHER + I²RIS: kinematics, force sensing, planning, simulation, control. "
                    "Units: m, rad, N, s.")
    parser.add_argument("--version", action="version", version=f"sheris {_version()}")
    parser.add_argument("--robot", metavar="TOML", default=None, help=_ROBOT_HELP)
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for area in AREAS:
        try:
            module = importlib.import_module(f"sheris.cli.{area}")
        except ModuleNotFoundError as exc:
            if exc.name != f"sheris.cli.{area}":
                raise
            continue
        module.register(sub)
    for p in _leaf_parsers(parser):  # also after the subcommand; SUPPRESS keeps one given before
        if "--robot" not in p._option_string_actions:
            p.add_argument("--robot", metavar="TOML", default=argparse.SUPPRESS,
                           help=_ROBOT_HELP)
    return parser


def validate_sections(params) -> None:
    """Check the sections of ``params`` that other areas own (:data:`SECTION_VALIDATORS`);
    ``ParameterError`` naming the field and the value."""
    for section, target in SECTION_VALIDATORS.items():
        if section in params.sections:
            module, function = target.split(":")
            getattr(importlib.import_module(module), function)(params)


def load_robot(args: argparse.Namespace):
    """The robot named by ``--robot`` (or the reference robot), its whole file validated."""
    from sheris import Robot

    robot = Robot.from_file(args.robot) if args.robot else Robot.reference()
    validate_sections(robot.params)
    return robot


def main(argv: list[str] | None = None) -> int:
    command = "sheris"
    try:
        parser = build_parser()
        args = parser.parse_args(argv)
        if not getattr(args, "func", None):
            parser.print_help()
            return 2
        command = f"sheris {args.command}"
        return int(args.func(args) or 0)
    except ValueError as exc:
        print(f"{command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"\n{command}: interrupted", file=sys.stderr)
        return INTERRUPTED
    except BrokenPipeError:  # output piped into a reader that stopped early (| head)
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 1


if __name__ == "__main__":
    sys.exit(main())
