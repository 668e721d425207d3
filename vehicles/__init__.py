"""Vehicles: JSBSim fixed-wing UAV with autopilot and orbit guidance, ground vehicle, mounts."""

from vehicles.errors import InfeasibleOrbitError, VehicleError, VehicleValueError

__all__ = ["InfeasibleOrbitError", "VehicleError", "VehicleValueError"]
