"""Exceptions of :mod:`sim.regression`."""

from __future__ import annotations

from sim.errors import SimError


class CompareError(SimError, ValueError):
    """Two profiles or run directories cannot be compared (different meshes, missing files ...)."""


class GoldenError(SimError, ValueError):
    """A golden reference is missing, unreadable or belongs to another version of its scenario."""
