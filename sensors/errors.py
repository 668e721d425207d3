"""Exceptions raised by the :mod:`sensors` package."""

from __future__ import annotations


class SensorError(Exception):
    """Base class of every error raised by :mod:`sensors`."""


class SensorValueError(SensorError, ValueError):
    """Bad camera / trigger / ISP configuration or input; names the parameter and the value."""


class DependencyNotInstalled(SensorError, ImportError):
    """A system library or optional package needed by a backend is missing."""
