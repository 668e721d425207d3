"""The ``angprof`` command line.

Subcommands live in :mod:`sim.commands`; each module there exposes
``register(subparsers) -> None`` and sets ``func`` on its parser via ``set_defaults``.
The handler receives the parsed :class:`argparse.Namespace` and returns an exit code.
"""

from __future__ import annotations

import argparse
import importlib
import pkgutil
import sys
from collections.abc import Sequence

import sim.commands
from fusion.errors import FusionError
from sensors.errors import SensorError
from sim.errors import SimError
from vehicles.errors import VehicleError

#: Errors that are the user's input at fault: printed as one line, exit status 2.
USER_ERRORS = (FusionError, SensorError, SimError, VehicleError)


def build_parser() -> argparse.ArgumentParser:
    """Build the parser with every subcommand found in :mod:`sim.commands`."""
    parser = argparse.ArgumentParser(
        prog="angprof",
        description="Cooperative UAV/UGV angular characterisation of ground objects.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for info in sorted(pkgutil.iter_modules(sim.commands.__path__), key=lambda m: m.name):
        module = importlib.import_module(f"sim.commands.{info.name}")
        module.register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``angprof`` console script."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if getattr(args, "func", None) is None:
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except USER_ERRORS as exc:
        print(f"angprof {args.command}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
