"""Vehicles: JSBSim fixed-wing UAV with autopilot and orbit guidance, ground vehicle, mounts."""

from vehicles.aircraft import AircraftLimits, AutopilotGains
from vehicles.errors import InfeasibleOrbitError, VehicleError, VehicleValueError
from vehicles.frames import LocalFrame
from vehicles.guidance import PathGuidance, orbit_guidance
from vehicles.mounts import CameraMount, Pinhole
from vehicles.orbit import OrbitPlan, plan_orbit
from vehicles.paths import ArcLeg, LegPath, StraightLeg, circle, racetrack_passes
from vehicles.state import VehicleState
from vehicles.uav import UAV, Turbulence
from vehicles.ugv import UGV

__all__ = [
    "UAV",
    "UGV",
    "AircraftLimits",
    "ArcLeg",
    "AutopilotGains",
    "CameraMount",
    "InfeasibleOrbitError",
    "LegPath",
    "LocalFrame",
    "OrbitPlan",
    "PathGuidance",
    "Pinhole",
    "StraightLeg",
    "Turbulence",
    "VehicleError",
    "VehicleState",
    "VehicleValueError",
    "circle",
    "orbit_guidance",
    "plan_orbit",
    "racetrack_passes",
]
