"""Exceptions raised by the :mod:`vehicles` package."""

from __future__ import annotations


class VehicleError(Exception):
    """Base class of every error raised by :mod:`vehicles`."""


class VehicleValueError(VehicleError, ValueError):
    """Bad configuration or input value; the message names the parameter and the value."""


class InfeasibleOrbitError(VehicleValueError):
    """The orbit planner cannot meet the request within the aircraft limits."""
