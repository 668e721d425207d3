"""Mission resolution: scenario + vehicle spec + camera -> what the vehicle flies or drives.

One function, :func:`resolve_mission`, turns a vehicle's mission table into a
:class:`ResolvedMission`: the ground path (legs), the commanded altitude, the speed and, for a
``planned`` mission, the orbit planner's matched orbit. The scenario check
(:func:`sim.plan.check_scenario`, ``angprof schema --check``) and the runner both call it, so
the orbit that is checked is the orbit that is flown.

How each mission kind resolves:

``orbit``
    A circle of the given radius about the target (or ``center``) at the given altitude
    (with ``laps``: that many laps from where the aircraft joins the circle, then the loiter
    below). The
    planner checks the orbit is flyable (bank, load factor, stall margin, wind) at that radius
    within the aircraft's limits, and that the altitude keeps the line of sight to the aim
    point within ``VIEW_TOLERANCE`` of half the vertical field of view.
``planned``
    The planner's matched orbit for the mission's speed, the aircraft's limits with the
    mission's ``max_bank_deg`` / ``min_altitude`` / ``max_altitude`` applied, the scenario's
    wind and the mission's pin (``radius``, ``altitude`` or ``bank_deg``, at most one). The
    altitude flown is the plan's height above the aim point plus the aim point's height.
``arcs``
    The legs in order, each at its altitude and speed (the mission's where it gives none),
    ``cycles`` times (None: for ever), then the loiter below; arcs in the turn sense of the
    camera are checked like orbits. Every arc starts where the vehicle joins its circle and
    every straight where the vehicle begins it (where the previous leg ended).
``circle`` (UGV)
    A circle on the ground at the mission's speed (with ``laps``: that many laps from where
    the vehicle joins it, then it stops).

When a UAV's mission is complete (its ``laps`` or ``cycles`` flown) the aircraft returns to
its start point and loiters there (like a return-to-launch): an endless circle about the
start's ``[x, y]`` in the camera's turn sense, at the altitude and speed of the last leg, of
the last arc's radius (the orbit's) when that is flyable there, else the planner's smallest
matched radius. A UGV whose mission is complete stops. Without ``laps`` / ``cycles`` the
mission goes on until the scenario ends.
``sweep`` (UAV)
    The planner's matched orbit at each radius in turn (``sweep``: leg, altitude and laps of
    each); the first one is the path at the start, the runner's mission controller
    (:mod:`sim.adaptive`) switches to the next after its laps.
``adaptive`` (UAV, UGV)
    The settings of the onboard planner (``adaptive``); the path at the start is the smallest
    matched orbit (a UGV: the smallest candidate circle) about the first candidate target,
    replaced by the first decision at t = 0.

The aim point of a mission with a ``target`` is the target object's centre (``aim_z`` gives its
ENU height); with a ``center`` or neither, the ground (z = 0).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from sensors.camera import CameraModel
from sim.errors import ScenarioError
from sim.scenario.adaptive import AdaptiveMission, SweepMission
from sim.scenario.model import Scenario
from sim.scenario.vehicles import (
    ArcLeg as ArcLegSpec,
)
from sim.scenario.vehicles import (
    ArcsMission,
    CircleMission,
    OrbitMission,
    PlannedMission,
    Uav,
    Ugv,
)
from sim.scenario.vehicles import (
    StraightLeg as StraightLegSpec,
)
from vehicles.aircraft import AircraftLimits, config_for
from vehicles.errors import VehicleValueError
from vehicles.mounts import CameraMount, Pinhole
from vehicles.orbit import OrbitPlan, plan_orbit
from vehicles.paths import ArcLeg, LegPath, StraightLeg

#: Largest allowed line-of-sight error, as a fraction of the half vertical field of view.
VIEW_TOLERANCE = 0.8


class MissionError(ScenarioError):
    """A mission that cannot be flown as written; ``path`` is its key path relative to the
    vehicle (e.g. ``mission`` or ``mission.legs[2]``), ``reason`` says why."""

    def __init__(self, path: str, reason: str) -> None:
        self.path = path
        self.reason = reason
        super().__init__(f"{path}: {reason}")

    def __reduce__(self) -> tuple:
        return (type(self), (self.path, self.reason))


@dataclass(frozen=True)
class ResolvedMission:
    """What a vehicle follows: legs, altitude, speed and the planner's orbit.

    Attributes
    ----------
    vehicle : str
        The vehicle's id.
    kind : str
        The mission kind of the file (``orbit``, ``planned``, ``arcs`` or ``circle``).
    legs : tuple of vehicles.paths.StraightLeg / ArcLeg
        The ground path (ENU east, north; m), flown in order.
    loop : bool
        Start again at the first leg after the last.
    altitude : float or None
        Commanded altitude (ENU z, m above the origin) of a UAV; None for a UGV.
    speed : float
        Commanded airspeed (UAV) or ground speed (UGV), m/s.
    aim_z : float
        ENU height (m) of the point the camera is meant to centre (the target's centre).
    plan : OrbitPlan or None
        The planner's matched orbit of a ``planned`` mission (its ``height`` is above
        ``aim_z``); None otherwise.
    sweep : tuple of (ArcLeg, float, float)
        A ``sweep`` mission's orbits in order: leg, altitude (m above the origin), laps.
    adaptive : mapping or None
        An ``adaptive`` mission's planner settings (the scenario table's values, ``speed``
        filled in).
    cycles : int or None
        Passes through ``legs`` (``laps`` / ``cycles``); None: for ever.
    final : ArcLeg or None
        What follows the last pass: a UAV's loiter circle; None: a UGV stops.
    """

    vehicle: str
    kind: str
    legs: tuple[StraightLeg | ArcLeg, ...]
    loop: bool
    altitude: float | None
    speed: float
    aim_z: float = 0.0
    plan: OrbitPlan | None = None
    sweep: tuple[tuple[ArcLeg, float, float], ...] = ()
    adaptive: Mapping[str, Any] | None = None
    cycles: int | None = None
    final: ArcLeg | None = None

    def path(self) -> LegPath:
        """A fresh :class:`~vehicles.paths.LegPath` (it holds progress: one per vehicle)."""
        return LegPath(self.legs, loop=self.loop, cycles=self.cycles, final=self.final)

    @property
    def radius(self) -> float | None:
        """Radius (m) of a one-arc (circular) mission, else None."""
        if len(self.legs) == 1 and isinstance(self.legs[0], ArcLeg):
            return self.legs[0].radius
        return None

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-able data (angles of the plan in degrees, see ``OrbitPlan.to_dict``)."""
        return {
            "vehicle": self.vehicle,
            "kind": self.kind,
            "legs": [_leg_dict(leg) for leg in self.legs],
            "loop": self.loop,
            "cycles": self.cycles,
            "final": None if self.final is None else _leg_dict(self.final),
            "radius": self.radius,
            "altitude": self.altitude,
            "speed": self.speed,
            "aim_z": self.aim_z,
            "plan": None if self.plan is None else self.plan.to_dict(),
            "sweep": [{"center": list(leg.center), "radius": leg.radius, "altitude": alt,
                       "laps": laps} for leg, alt, laps in self.sweep],
            "adaptive": None if self.adaptive is None else dict(self.adaptive),
        }


def _leg_dict(leg: StraightLeg | ArcLeg) -> dict[str, Any]:
    """A leg as plain data (angles in degrees; an open start is None)."""
    d = dataclasses.asdict(leg)
    d = {k: (list(v) if isinstance(v, tuple) else v) for k, v in d.items()}
    if isinstance(leg, ArcLeg):
        b = d.pop("start_bearing")
        d["start_bearing_deg"] = None if b is None else math.degrees(b)
        d["sweep_deg"] = math.degrees(d.pop("sweep"))
        return {"kind": "arc", **d}
    return {"kind": "straight", **d}


def pinhole_of(camera: CameraModel) -> Pinhole:
    """The vehicles package's geometric pinhole of a camera model (no distortion)."""
    K = camera.K
    return Pinhole(fx=float(K[0, 0]), fy=float(K[1, 1]), cx=float(K[0, 2]), cy=float(K[1, 2]),
                   width=camera.width, height=camera.height)


def aircraft_limits(uav: Uav) -> AircraftLimits:
    """The aircraft's limits with a planned mission's pins applied."""
    limits = config_for(uav.aircraft).limits
    mission = uav.mission
    if isinstance(mission, PlannedMission):
        overrides = {"max_bank": mission.max_bank_rad, "min_alt": mission.min_altitude,
                     "max_alt": mission.max_altitude}
        limits = dataclasses.replace(limits, **{k: v for k, v in overrides.items()
                                                if v is not None})
    return limits


def resolve_mission(
    scenario: Scenario,
    vehicle: Uav | Ugv,
    camera: CameraModel,
    mount: CameraMount,
    aim_z: Mapping[str, float],
) -> ResolvedMission:
    """Resolve one vehicle's mission (see the module notes).

    Parameters
    ----------
    scenario : Scenario
        The validated scenario (object positions, wind).
    vehicle : Uav or Ugv
        One of its vehicles.
    camera : CameraModel
        The vehicle's camera (calibration applied); its pinhole sets the field of view.
    mount : CameraMount
        The vehicle's camera mount.
    aim_z : mapping of object id -> float
        ENU height (m) of each object's centre.

    Raises
    ------
    MissionError
        The planner finds no flyable orbit, or an altitude puts the target out of view.
    """
    mission = vehicle.mission

    def z_of(item: Any) -> float:
        return float(aim_z[item.target]) if item.target is not None else 0.0

    if isinstance(mission, AdaptiveMission):
        return _adaptive(scenario, vehicle, camera, mount, aim_z)
    if isinstance(vehicle, Ugv):
        if isinstance(mission, CircleMission):
            leg = _circling(scenario.center_of(mission), mission.radius, mission.direction,
                            mission.laps)
            return ResolvedMission(vehicle.id, mission.kind, (leg,), True, None, mission.speed,
                                   z_of(mission), cycles=None if mission.laps is None else 1)
        legs = _legs(scenario, mission, uav=False)
        return ResolvedMission(vehicle.id, mission.kind, legs, True, None, mission.speed,
                               cycles=mission.cycles)

    pinhole = pinhole_of(camera)
    try:
        limits = aircraft_limits(vehicle)
    except VehicleValueError as exc:
        key = "max_altitude" if getattr(mission, "max_altitude", None) is not None else \
            "min_altitude"
        raise MissionError(f"mission.{key}", f"the aircraft's limits with this pin: {exc}") \
            from None
    wind = scenario.environment.wind.velocity_enu[:2]
    vfov = pinhole.vfov

    def check(where: str, speed: float, radius: float, altitude: float, z: float) -> None:
        """A fixed orbit or arc: flyable at that radius, altitude keeps the aim point in view."""
        try:
            plan = plan_orbit(speed, mount, pinhole, limits, wind, radius=radius)
        except VehicleValueError as exc:
            raise MissionError(where, str(exc)) from None
        height = altitude - z
        if height <= 0:
            raise MissionError(where, f"altitude {altitude:g} m is not above the aim point "
                                      f"(z = {z:g} m)")
        error = abs(math.atan2(height, radius) - math.atan2(plan.height, radius))
        allowed = VIEW_TOLERANCE * 0.5 * vfov
        if error > allowed:
            raise MissionError(
                where,
                f"altitude {altitude:g} m puts the line of sight {math.degrees(error):.1f} deg "
                f"off the orbit centre (at most {math.degrees(allowed):.1f} deg); the matched "
                f"altitude for radius {radius:g} m at {speed:g} m/s is {plan.height + z:.0f} m")

    def loiter(radius: float | None, altitude: float, speed: float) -> ArcLeg:
        """The loiter circle about the start point after the mission (module notes)."""
        plan = None
        if radius is not None:
            try:
                plan = plan_orbit(speed, mount, pinhole, limits, wind, radius=radius)
            except VehicleValueError:
                plan = None
        if plan is None:
            try:
                plan = plan_orbit(speed, mount, pinhole, limits, wind)
            except VehicleValueError as exc:
                raise MissionError("mission", f"no loiter circle to end the mission on at "
                                              f"{speed:g} m/s: {exc}") from None
        x, y = vehicle.start.position[:2]
        return ArcLeg((float(x), float(y)), plan.radius, mount.orbit_direction,
                      altitude=altitude, speed=speed)

    def circling(kind: str, leg: ArcLeg, altitude: float, z: float, plan=None):
        laps = mission.laps
        if laps is None:
            return ResolvedMission(vehicle.id, kind, (leg,), True, altitude, mission.speed, z,
                                   plan)
        leg = _circling(leg.center, leg.radius, leg.direction, laps)
        return ResolvedMission(vehicle.id, kind, (leg,), True, altitude, mission.speed, z, plan,
                               cycles=1, final=loiter(leg.radius, altitude, mission.speed))

    if isinstance(mission, OrbitMission):
        z = z_of(mission)
        check("mission", mission.speed, mission.radius, mission.altitude, z)
        leg = ArcLeg(scenario.center_of(mission), mission.radius, mission.direction)
        return circling(mission.kind, leg, mission.altitude, z)
    if isinstance(mission, PlannedMission):
        z = z_of(mission)
        pins: dict[str, float] = {}
        if mission.radius is not None:
            pins["radius"] = mission.radius
        elif mission.bank_rad is not None:
            pins["bank"] = mission.bank_rad
        elif mission.altitude is not None:
            if mission.altitude <= z:
                raise MissionError("mission.altitude", f"altitude {mission.altitude:g} m is not "
                                                       f"above the aim point (z = {z:g} m)")
            pins["height"] = mission.altitude - z
        try:
            plan = plan_orbit(mission.speed, mount, pinhole, limits, wind, **pins)
        except VehicleValueError as exc:
            raise MissionError("mission", str(exc)) from None
        leg = ArcLeg(scenario.center_of(mission), plan.radius, mission.direction)
        return circling(mission.kind, leg, plan.height + z, z, plan)
    if isinstance(mission, SweepMission):
        z = z_of(mission)
        c = scenario.center_of(mission)
        orbits = []
        for j, r in enumerate(mission.radii):
            try:
                p = plan_orbit(mission.speed, mount, pinhole, limits, wind, radius=r)
            except VehicleValueError as exc:
                raise MissionError(f"mission.radii[{j}]", str(exc)) from None
            orbits.append((ArcLeg(c, p.radius, mission.direction), p.height + z,
                           mission.laps_each))
        return ResolvedMission(vehicle.id, mission.kind, (orbits[0][0],), True, orbits[0][1],
                               mission.speed, z, None, tuple(orbits))
    assert isinstance(mission, ArcsMission)
    want = mount.orbit_direction
    for j, leg in enumerate(mission.legs):
        if isinstance(leg, ArcLegSpec) and leg.direction == want:
            speed = leg.speed if leg.speed is not None else mission.speed
            altitude = leg.altitude if leg.altitude is not None else mission.altitude
            check(f"mission.legs[{j}]", speed, leg.radius, altitude, z_of(leg))
    legs = _legs(scenario, mission, uav=True)
    final = None
    if mission.cycles is not None:
        arcs = [leg for leg in legs if isinstance(leg, ArcLeg)]
        final = loiter(arcs[-1].radius if arcs else None, legs[-1].altitude, legs[-1].speed)
    return ResolvedMission(vehicle.id, mission.kind, legs, True, mission.altitude,
                           mission.speed, cycles=mission.cycles, final=final)


def _adaptive(scenario: Scenario, vehicle: Uav | Ugv, camera: CameraModel, mount: CameraMount,
              aim_z: Mapping[str, float]) -> ResolvedMission:
    """An adaptive mission: its planner settings and a start path (see the module notes)."""
    m = vehicle.mission
    is_uav = isinstance(vehicle, Uav)
    speed = m.speed if m.speed is not None else (30.0 if is_uav else 3.0)
    settings = {"targets": None if m.targets is None else list(m.targets),
                "radii": None if m.radii is None else list(m.radii), "speed": speed,
                "decide_every_s": m.decide_every_s, "coordinate": m.coordinate,
                "prior_sigma_rel": m.prior_sigma_rel, "climb_rate": m.climb_rate}
    first = m.targets[0] if m.targets else next(iter(scenario.profiled_object_ids()), None)
    c = (0.0, 0.0) if first is None else tuple(scenario.object_positions()[first][:2])
    z = float(aim_z[first]) if first is not None else 0.0
    direction = mount.orbit_direction
    if not is_uav:
        r = min(m.radii) if m.radii else 8.0
        return ResolvedMission(vehicle.id, m.kind, (ArcLeg(c, r, direction),), True, None, speed,
                               z, adaptive=settings)
    wind = scenario.environment.wind.velocity_enu[:2]
    pins = {"radius": min(m.radii)} if m.radii else {}
    try:
        plan = plan_orbit(speed, mount, pinhole_of(camera), aircraft_limits(vehicle), wind,
                          **pins)
    except VehicleValueError as exc:
        raise MissionError("mission", f"no matched orbit to start from: {exc}") from None
    return ResolvedMission(vehicle.id, m.kind, (ArcLeg(c, plan.radius, direction),), True,
                           plan.height + z, speed, z, plan, adaptive=settings)


def _circling(center: tuple[float, float], radius: float, direction: str,
              laps: float | None) -> ArcLeg:
    """The circle of a circling mission: endless, or ``laps`` laps from where it is joined."""
    if laps is None:
        return ArcLeg(center, radius, direction)
    return ArcLeg(center, radius, direction, start_bearing=None, sweep=2.0 * math.pi * laps)


def _legs(scenario: Scenario, mission: ArcsMission,
          uav: bool) -> tuple[StraightLeg | ArcLeg, ...]:
    """The legs of an ``arcs`` mission with their altitude (a UAV's; None for a UGV) and speed
    filled in; each arc starts where the vehicle joins its circle, each straight where the
    vehicle begins it."""
    legs: list[StraightLeg | ArcLeg] = []
    for leg in mission.legs:
        speed = mission.speed if leg.speed is None else leg.speed
        altitude = (mission.altitude if leg.altitude is None else leg.altitude) if uav else None
        if isinstance(leg, ArcLegSpec):
            legs.append(ArcLeg(center=scenario.center_of(leg), radius=leg.radius,
                               direction=leg.direction, start_bearing=None,
                               sweep=leg.sweep_rad, altitude=altitude, speed=speed))
        elif isinstance(leg, StraightLegSpec):
            legs.append(StraightLeg(start=None, end=tuple(leg.to), altitude=altitude,
                                    speed=speed))
    return tuple(legs)
