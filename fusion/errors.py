"""Exceptions raised by the :mod:`fusion` package.

Every error message names the offending index, key or file and the value received.
"""

from __future__ import annotations


class FusionError(Exception):
    """Base class of every error raised by :mod:`fusion`."""


class FusionValueError(FusionError, ValueError):
    """Bad input (shape, non-finite value, out-of-range index, invalid mesh ...)."""


class NotObservableError(FusionError):
    """The information matrix is singular: the profile is not yet observable."""


class ProfileFileError(FusionError, OSError):
    """A profile file is truncated, corrupt, or of an unsupported format version."""


class StrictModeError(FusionValueError):
    """An invariant of a profile or node does not hold (:mod:`fusion.strict`)."""
