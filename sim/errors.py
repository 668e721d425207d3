"""Exceptions raised by the :mod:`sim` package."""

from __future__ import annotations

from fusion.errors import FusionError
from sensors.errors import SensorError
from vehicles.errors import VehicleError


class SimError(Exception):
    """Base class of every error raised by :mod:`sim`."""


class ScenarioError(SimError, ValueError):
    """A scenario file is invalid; the message names the file, key path, value and expectation."""


class WorldError(SimError, ValueError):
    """Bad object or field definition; the message names the parameter and value."""


class RunWriteError(SimError):
    """A run could not write its results; ``exit_status`` is 3 when even the run's
    ``summary.json`` could not be marked incomplete (it may still say ``"running"``)."""

    def __init__(self, message: str, exit_status: int = 2) -> None:
        super().__init__(message)
        self.exit_status = exit_status


class Interrupted(KeyboardInterrupt):
    """A run stopped by a signal (SIGINT or SIGTERM); ``signum`` says which.

    A :class:`KeyboardInterrupt`, so everything that cleans up after Ctrl-C does so here.
    """

    def __init__(self, signum: int) -> None:
        import signal

        super().__init__(signal.Signals(signum).name)
        self.signum = signum
        self.signame = signal.Signals(signum).name


#: Errors of the user's input or environment (a bad file, a full disk): the CLI prints them as
#: one line each and exits with status 2 (or their ``exit_status``).
USER_ERRORS = (FusionError, SensorError, SimError, VehicleError)


def error_lines(exc: BaseException) -> list[str]:
    """The problems of an error, one line each, the most important first: a scenario's
    problems of the whole file before those of single keys."""
    problems = getattr(exc, "problems", None)
    source = getattr(exc, "source", None)
    if problems and source is not None:
        ordered = sorted(problems, key=lambda p: 0 if not p.path else 1)
        return [" ".join(f"{source}: {p}".split()) for p in ordered]
    return [" ".join(str(exc).split()) or type(exc).__name__]
