"""Exceptions of :mod:`sim.batch`."""

from __future__ import annotations

from sim.errors import SimError


class SweepError(SimError, ValueError):
    """A sweep file is invalid: the message names the file, the key (path) and the value."""


class BatchError(SimError):
    """A batch cannot run or be resumed (unusable output folder or database, no scheduler)."""
