"""Simulation: the field, scenarios, the lock-step runner, outputs, telemetry and the CLI."""
