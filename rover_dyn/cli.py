"""The ``rover-dyn`` command line.

Each subcommand lives in the module of its stage; that module exposes
``register_cli(subparsers)`` which adds its parser(s) and sets ``func`` (a callable taking
the parsed ``args`` and returning an exit code). ``main(argv=None)`` so tests can call it.
"""
from __future__ import annotations

import argparse
import importlib
import sys

from .errors import RoverDynError

# Modules that contribute subcommands, in the order they appear in --help.
COMMAND_MODULES = (
    "rover_dyn.testbed",      # wheel
    "rover_dyn.rollout",      # simulate
    "rover_dyn.steering",     # steer, steering-map
    "rover_dyn.viz",          # view
    "rover_dyn.bench",        # bench
    "rover_dyn.discrepancy",  # diagnose, diagnose-trajectory
    "rover_dyn.sweep",        # sweep
    "rover_dyn.demo",         # demo
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="rover-dyn",
        description="Dynamics of planetary rovers on loose soil (terramechanics + Pinocchio).",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMAND_MODULES:
        try:
            module = importlib.import_module(name)
        except ModuleNotFoundError as exc:
            if exc.name == name:  # stage not built yet
                continue
            raise
        register = getattr(module, "register_cli", None)
        if register is not None:
            register(sub)
    return parser


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except RoverDynError as exc:
        print(f"rover-dyn {args.command}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
