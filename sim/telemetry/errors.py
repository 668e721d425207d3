"""Errors of the telemetry package."""

from __future__ import annotations

from sim.errors import SimError


class TelemetryError(SimError, ValueError):
    """Bad telemetry settings (rates, connection strings); the message names the value."""


class TelemetryLogError(SimError):
    """A telemetry log cannot be used: the message names the file and what is missing."""
