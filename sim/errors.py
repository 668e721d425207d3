"""Exceptions raised by the :mod:`sim` package."""

from __future__ import annotations


class SimError(Exception):
    """Base class of every error raised by :mod:`sim`."""


class ScenarioError(SimError, ValueError):
    """A scenario file is invalid; the message names the file, key path, value and expectation."""


class WorldError(SimError, ValueError):
    """Bad object or field definition; the message names the parameter and value."""
