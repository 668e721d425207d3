"""The ``angprof`` command line.

Subcommands live in :mod:`sim.commands`; each module there exposes
``register(subparsers) -> None`` and sets ``func`` on its parser via ``set_defaults``.
The handler receives the parsed :class:`argparse.Namespace` and returns an exit code.

Errors: every problem is one line on stderr, ``angprof CMD: error: ...`` (a scenario's
problems one line each, problems of the whole file first), and the exit status is 2 (3 when a
run could not even mark its ``summary.json`` incomplete: :class:`sim.errors.RunWriteError`); a
command stopped by SIGINT or SIGTERM prints one line ``angprof CMD: interrupted by SIGNAL``
and exits with 128 + the signal's number (130, 143).
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import pkgutil
import signal
import sys
import threading
from collections.abc import Iterator, Sequence

import sim.commands
from sim.errors import USER_ERRORS, Interrupted, error_lines

#: The signals a command stops on cleanly (a run marks its summary incomplete).
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)


class _Parser(argparse.ArgumentParser):
    """An argument parser whose errors are the one line ``PROG: error: ...`` (no usage)."""

    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(2, f"{self.prog}: error: {' '.join(message.split())} (see {self.prog} -h)\n")


def build_parser() -> argparse.ArgumentParser:
    """Build the parser with every subcommand found in :mod:`sim.commands`."""
    parser = _Parser(
        prog="angprof",
        description="Cooperative UAV/UGV angular characterisation of ground objects.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for info in sorted(pkgutil.iter_modules(sim.commands.__path__), key=lambda m: m.name):
        module = importlib.import_module(f"sim.commands.{info.name}")
        module.register(sub)
    return parser


@contextlib.contextmanager
def _stop_on_signals() -> Iterator[None]:
    """SIGINT and SIGTERM raise :class:`~sim.errors.Interrupted` while the command runs."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def stop(signum, _frame):
        raise Interrupted(signum)

    old = {s: signal.signal(s, stop) for s in STOP_SIGNALS}
    try:
        yield
    finally:
        for s, handler in old.items():
            signal.signal(s, handler)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``angprof`` console script; returns the exit status."""
    parser = build_parser()
    try:
        args, extra = parser.parse_known_args(argv)
    except SystemExit as exc:  # argparse: --help (0) or one error line (2)
        return exc.code if isinstance(exc.code, int) else 2
    if getattr(args, "func", None) is None:
        parser.print_help()
        return 2
    prog = f"angprof {args.command}"
    if extra:
        words = " ".join(" ".join(extra).split())
        print(f"{prog}: error: unrecognized arguments: {words} (see {prog} -h)", file=sys.stderr)
        return 2
    try:
        with _stop_on_signals():
            return int(args.func(args) or 0)
    except KeyboardInterrupt as exc:
        signum = exc.signum if isinstance(exc, Interrupted) else int(signal.SIGINT)
        print(f"{prog}: interrupted by {signal.Signals(signum).name}", file=sys.stderr)
        return 128 + signum
    except USER_ERRORS as exc:
        for line in error_lines(exc):
            print(f"{prog}: error: {line}", file=sys.stderr)
        return int(getattr(exc, "exit_status", 2))
    except OSError as exc:  # the environment (a file, a disk): name it, no traceback
        where = f"{exc.filename}: " if exc.filename else ""
        print(f"{prog}: error: {where}{exc.strerror or exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
