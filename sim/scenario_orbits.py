"""Orbit feasibility of a scenario's UAV missions, by the orbit planner of :mod:`vehicles`.

:func:`planner_orbit_checker` is an ``orbit_checker`` for :func:`sim.scenario.check_orbits` and
``load_scenario(path, orbit_checker=...)``. For each UAV it asks
:func:`vehicles.orbit.plan_orbit` for the matched orbit at the mission's speed and radius (or the
planned mission's pins), in the scenario's wind, within the aircraft's limits, and refuses:

- an orbit the planner refuses (bank, stall margin, load factor, altitude limits, wind), with the
  planner's reason;
- an orbit or arc whose altitude puts the camera's line of sight off the orbit centre by more than
  ``VIEW_TOLERANCE`` of the vertical field of view (the target would leave the image).
"""

from __future__ import annotations

import dataclasses
import math
from typing import TYPE_CHECKING

from sim.scenario_adaptive import SweepMission
from sim.scenario_vehicles import ArcLeg, ArcsMission, OrbitMission, PlannedMission, Uav

if TYPE_CHECKING:
    from sim.scenario import Scenario

#: Largest allowed line-of-sight error, as a fraction of the half vertical field of view.
VIEW_TOLERANCE = 0.8


def planner_orbit_checker(scenario: Scenario, uav: Uav) -> str | None:
    """Check one UAV's mission with the orbit planner.

    Parameters
    ----------
    scenario : Scenario
        The validated scenario (wind, object positions).
    uav : Uav
        One of its UAVs.

    Returns
    -------
    str or None
        None when every orbit or arc of the mission is flyable with the target in view, else the
        reason (naming the leg for an arcs mission).
    """
    from vehicles.aircraft import config_for
    from vehicles.errors import VehicleValueError
    from vehicles.mounts import CameraMount, Pinhole
    from vehicles.orbit import plan_orbit

    mission = uav.mission
    limits = config_for(uav.aircraft).limits
    if isinstance(mission, PlannedMission):
        overrides = {
            "max_bank": mission.max_bank_rad,
            "min_alt": mission.min_altitude,
            "max_alt": mission.max_altitude,
        }
        limits = dataclasses.replace(
            limits, **{k: v for k, v in overrides.items() if v is not None}
        )
    cam = uav.camera
    f_px = cam.focal_length_px
    pinhole = Pinhole(f_px, f_px, 0.5 * cam.width, 0.5 * cam.height, cam.width, cam.height)
    mount = CameraMount.lateral(uav.mount.side, uav.mount.depression_rad, uav.mount.lever_arm)
    wind = scenario.environment.wind.velocity_enu[:2]
    ground = {k: v[2] for k, v in scenario.object_positions().items()}

    def target_z(item: OrbitMission | PlannedMission | ArcLeg | SweepMission) -> float:
        return ground.get(item.target, 0.0) if item.target is not None else 0.0

    def check(label: str, speed: float, radius: float | None, altitude: float | None,
              bank: float | None, z: float) -> str | None:  # fmt: skip
        pins = {"radius": radius, "bank": bank}
        if radius is None and bank is None and altitude is not None:
            pins["height"] = altitude - z
        try:
            plan = plan_orbit(speed, mount, pinhole, limits, wind, **pins)
        except VehicleValueError as exc:
            return f"{label}{exc}"
        if altitude is None or radius is None:
            return None
        height = altitude - z
        if height <= 0:
            return f"{label}altitude {altitude:g} m is not above the target (z = {z:g} m)"
        error = abs(math.atan2(height, radius) - math.atan2(plan.height, radius))
        allowed = VIEW_TOLERANCE * 0.5 * cam.vfov_rad
        if error > allowed:
            return (
                f"{label}altitude {altitude:g} m puts the line of sight {math.degrees(error):.1f} "
                f"deg off the orbit centre (at most {math.degrees(allowed):.1f} deg); the matched "
                f"altitude for radius {radius:g} m at {speed:g} m/s is {plan.height + z:.0f} m"
            )
        return None

    if isinstance(mission, OrbitMission):
        return check("", mission.speed, mission.radius, mission.altitude, None, target_z(mission))
    if isinstance(mission, PlannedMission):
        return check(
            "",
            mission.speed,
            mission.radius,
            mission.altitude,
            mission.bank_rad,
            target_z(mission),
        )
    if isinstance(mission, SweepMission):
        for j, r in enumerate(mission.radii):
            reason = check(f"radii[{j}]: ", mission.speed, r, None, None, target_z(mission))
            if reason:
                return reason
    if isinstance(mission, ArcsMission):
        want = "cw" if uav.mount.side == "right" else "ccw"
        for j, leg in enumerate(mission.legs):
            if not isinstance(leg, ArcLeg) or leg.direction != want:
                continue
            speed = leg.speed if leg.speed is not None else mission.speed
            altitude = leg.altitude if leg.altitude is not None else mission.altitude
            reason = check(f"legs[{j}]: ", speed, leg.radius, altitude, None, target_z(leg))
            if reason:
                return reason
    return None
