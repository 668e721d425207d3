"""Scenario models of the vehicles: UAVs and UGVs, their missions, camera mounts and cameras.

Conventions (the file's units; properties give radians):

- positions ENU metres at the scenario origin; ``altitude`` is metres above the origin (ENU z);
- ``heading_deg`` is a compass heading, clockwise from north; ``yaw_enu_rad`` is the same
  direction as an ENU yaw, counter-clockwise from east;
- orbit ``direction`` ``"cw"`` is clockwise seen from above (a right turn): its centre lies on
  the vehicle's right, so the lateral camera must be mounted on the right (validated);
- lever arms are in the vehicle body frame (x forward, y right, z down), metres.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Annotated, Any, Literal

from pydantic import Field, Strict, field_validator

from sensors.camera import GAIN_RANGE_DB, SHUTTER_RANGE_S
from sim.scenario.adaptive import AdaptiveMission, SweepMission
from sim.scenario.base import (
    MAX_ALTITUDE_M,
    MAX_GROUND_SPEED,
    MAX_LAPS,
    MISSING,
    Airspeed,
    Altitude,
    AngleDeg,
    Direction,
    GroundSpeed,
    Id,
    Issue,
    Laps,
    LeverArm,
    Point3,
    PosFloat,
    Radius,
    Side,
    SpecModel,
    Str,
    Vec2,
    compass_to_enu_yaw,
)

#: Name of the project's small UAV model (``assets/aircraft/<name>/<name>.xml``).
DEFAULT_AIRCRAFT = "delta_pusher"
#: Physical bounds of the vehicles' quantities (in the JSON Schema too).
MAX_RATE_HZ = 1000
#: Trigger limits: the camera runs at most at 100 Hz; jitter at most 10 ms.
MAX_TRIGGER_HZ = 100.0
MAX_TRIGGER_JITTER_S = 0.01
#: Largest image side (px).
MAX_IMAGE_PX = 4096

Laps_int = Annotated[int, Strict(), Field(ge=1, le=MAX_LAPS)]
Rate = Annotated[int, Strict(), Field(ge=1, le=MAX_RATE_HZ)]
TriggerRate = Annotated[float, Strict(), Field(gt=0.0, le=MAX_TRIGGER_HZ)]
#: Lens focal length (mm): 1 mm fisheye to 1 m telephoto.
FocalLength = Annotated[float, Strict(), Field(ge=1.0, le=1000.0)]
ImageSide = Annotated[int, Strict(), Field(ge=16, le=MAX_IMAGE_PX)]
#: A distortion coefficient.
Coeff = Annotated[float, Strict(), Field(ge=-10.0, le=10.0)]

#: Shutter (s) and gain (dB) limits of the camera, as the sensors package has them.
SHUTTER_RANGE = SHUTTER_RANGE_S
GAIN_RANGE = GAIN_RANGE_DB


def _target_issues(model: Any) -> list[Issue]:
    if model.target is not None and model.center is not None:
        return [Issue(("center",), list(model.center), "either 'target' or 'center', not both")]
    return []


def _default_kind(value: Any, kind: str) -> Any:
    """Fill in a mission table's ``kind`` when the file leaves it out."""
    if isinstance(value, Mapping) and "kind" not in value:
        return {**value, "kind": kind}
    return value


# ---------------------------------------------------------------------------- missions


class _Circling(SpecModel):
    """Keys shared by the circling missions: what to circle, which way, how many laps."""

    target: Id | None = None
    """Id of the world object to circle (its resolved position); or give ``center``."""
    center: Vec2 | None = None
    """ENU point ``[x, y]`` (m) to circle; with neither ``target`` nor ``center``: the origin."""
    direction: Direction = "cw"
    """Turn direction seen from above."""
    laps: Laps | None = None
    """Laps from where the vehicle joins the circle; then a UAV returns to its start point and
    loiters there, a UGV stops. None: until the scenario ends."""

    def issues(self) -> list[Issue]:
        """Cross-field problems of this table (key paths relative to it)."""
        return _target_issues(self)


class OrbitMission(_Circling):
    """Orbit a ground point at a fixed radius, altitude and airspeed (the default mission)."""

    kind: Literal["orbit"] = "orbit"
    """Mission kind; may be left out."""
    radius: Radius = 130.0
    """Ground-track radius (m)."""
    altitude: Altitude = 131.0
    """Altitude above the origin (m)."""
    speed: Airspeed = 30.0
    """Commanded airspeed (m/s)."""


class PlannedMission(SpecModel):
    """Orbit whose radius, altitude and bank the orbit planner matches to the camera and FOV."""

    kind: Literal["planned"]
    """Mission kind."""
    target: Id | None = None
    """Id of the world object to orbit; or give ``center``."""
    center: Vec2 | None = None
    """ENU point ``[x, y]`` (m) to orbit; with neither: the origin."""
    speed: Airspeed = 30.0
    """Commanded airspeed (m/s)."""
    direction: Direction = "cw"
    """Turn direction seen from above."""
    laps: Laps | None = None
    """Laps from where the aircraft joins the circle; then it returns to its start point and
    loiters there. None: until the scenario ends."""
    radius: Radius | None = None
    """Pin the ground radius (m) and let the planner match the altitude; at most one pin."""
    altitude: Altitude | None = None
    """Pin the altitude above the origin (m) and let the planner match the radius."""
    bank_deg: PosFloat | None = Field(default=None, lt=90.0)
    """Pin the calm-air bank (deg) and let the planner match radius and altitude."""
    max_bank_deg: PosFloat | None = Field(default=None, lt=90.0)
    """Bank limit (deg) for the planner; None: the aircraft's."""
    min_altitude: Altitude | None = None
    """Lowest altitude (m) the planner may choose; None: the aircraft's."""
    max_altitude: Altitude | None = None
    """Highest altitude (m) the planner may choose; None: the aircraft's."""

    def issues(self) -> list[Issue]:
        """Cross-field problems of this table (key paths relative to it)."""
        issues = _target_issues(self)
        pins = [k for k in ("radius", "altitude", "bank_deg") if getattr(self, k) is not None]
        for key in pins[1:]:
            issues.append(
                Issue(
                    (key,),
                    getattr(self, key),
                    f"at most one of {pins} (the planner matches the rest)",
                )
            )
        lo, hi = self.min_altitude, self.max_altitude
        if lo is not None and hi is not None and not lo < hi:
            issues.append(Issue(("max_altitude",), hi, f"a value above min_altitude = {lo:g}"))
        return issues

    @property
    def bank_rad(self) -> float | None:
        """Pinned bank in radians, or None."""
        return None if self.bank_deg is None else math.radians(self.bank_deg)

    @property
    def max_bank_rad(self) -> float | None:
        """Bank limit in radians, or None."""
        return None if self.max_bank_deg is None else math.radians(self.max_bank_deg)


class ArcLeg(SpecModel):
    """A circular arc around a point: part of a banked pass."""

    kind: Literal["arc"]
    """Leg kind."""
    target: Id | None = None
    """Id of the world object at the arc's centre; or give ``center``."""
    center: Vec2 | None = None
    """ENU centre ``[x, y]`` (m); with neither: the origin."""
    radius: Radius
    """Ground-track radius (m)."""
    sweep_deg: PosFloat = Field(le=3600.0)
    """Angle swept around the centre (deg)."""
    direction: Direction = "cw"
    """Turn direction seen from above."""
    altitude: Altitude | None = None
    """Altitude (m) on this leg; None: the mission's. UAV only."""
    speed: Airspeed | None = None
    """Speed (m/s) on this leg; None: the mission's."""

    def issues(self) -> list[Issue]:
        """Cross-field problems of this table (key paths relative to it)."""
        return _target_issues(self)

    @property
    def sweep_rad(self) -> float:
        """Swept angle in radians."""
        return math.radians(self.sweep_deg)


class StraightLeg(SpecModel):
    """A straight leg to a ground point."""

    kind: Literal["straight"]
    """Leg kind."""
    to: Vec2
    """ENU end point ``[x, y]`` (m)."""
    altitude: Altitude | None = None
    """Altitude (m) on this leg; None: the mission's. UAV only."""
    speed: Airspeed | None = None
    """Speed (m/s) on this leg; None: the mission's."""


Leg = Annotated[ArcLeg | StraightLeg, Field(discriminator="kind")]


class ArcsMission(SpecModel):
    """A list of straight and arc legs (banked passes), flown in order."""

    kind: Literal["arcs"]
    """Mission kind."""
    legs: tuple[Leg, ...] = Field(min_length=1)
    """The legs, flown in order from the vehicle's start; an arc starts where the vehicle joins
    its circle, a straight where the vehicle begins it."""
    altitude: Altitude = 131.0
    """Altitude (m) of legs that give none (UAV; refused for a UGV)."""
    speed: Airspeed = 30.0
    """Speed (m/s) of legs that give none."""
    cycles: Laps_int | None = None
    """Times the leg list is flown; then a UAV returns to its start point and loiters there, a
    UGV stops. None: repeated until the scenario ends."""


UavMission = Annotated[
    OrbitMission | ArcsMission | PlannedMission | AdaptiveMission | SweepMission,
    Field(discriminator="kind"),
]


class CircleMission(_Circling):
    """UGV: drive a circle around a ground point (the default UGV mission)."""

    kind: Literal["circle"] = "circle"
    """Mission kind; may be left out."""
    radius: Radius = 15.0
    """Radius (m)."""
    speed: GroundSpeed = 3.0
    """Speed (m/s)."""


UgvMission = Annotated[CircleMission | ArcsMission | AdaptiveMission, Field(discriminator="kind")]


# ---------------------------------------------------------------------------- camera


class Trigger(SpecModel):
    """Hardware trigger of a camera, on the simulation clock."""

    rate_hz: TriggerRate = 10.0
    """Trigger rate (Hz); a rate above the camera's limit drops frames (counted)."""
    mode: Literal[0, 1] = 0
    """Trigger mode: 0, exposure = shutter; 1, exposure = pulse width."""
    pulse_width_s: float | None = Field(default=None, strict=True, gt=0.0, le=1.0)
    """Pulse width (s); required in mode 1."""
    jitter_s: float = Field(default=20e-6, strict=True, ge=0.0, le=MAX_TRIGGER_JITTER_S)
    """Standard deviation of the timestamp jitter (s), at most 10 ms."""
    latency_s: float = Field(default=10e-6, strict=True, ge=0.0, le=1.0)
    """Trigger-to-exposure latency (s)."""
    phase_s: float = Field(default=0.0, strict=True, ge=0.0, le=3600.0)
    """Time of the first trigger after the scenario start (s)."""

    def issues(self) -> list[Issue]:
        """Cross-field problems of this table (key paths relative to it)."""
        issues = []
        if 6.0 * self.jitter_s >= self.period_s:
            issues.append(Issue(("jitter_s",), self.jitter_s,
                                f"a jitter below a sixth of the trigger period "
                                f"{self.period_s:g} s (so timestamps stay in order)"))
        if self.mode == 1 and self.pulse_width_s is None:
            issues.append(Issue(("pulse_width_s",), MISSING, "a pulse width (s) in trigger mode 1"))
        if self.pulse_width_s is not None:
            lo, hi = SHUTTER_RANGE
            if not lo <= self.pulse_width_s <= hi:
                issues.append(
                    Issue(
                        ("pulse_width_s",),
                        self.pulse_width_s,
                        f"a pulse width within [{lo:g}, {hi:g}] s",
                    )
                )
            elif self.pulse_width_s >= 1.0 / self.rate_hz:
                issues.append(
                    Issue(
                        ("pulse_width_s",),
                        self.pulse_width_s,
                        f"a pulse shorter than the trigger period {1.0 / self.rate_hz:g} s",
                    )
                )
        return issues

    @property
    def period_s(self) -> float:
        """Trigger period (s)."""
        return 1.0 / self.rate_hz


class UgvTrigger(Trigger):
    """The UGV camera's trigger (default 5 Hz)."""

    rate_hz: TriggerRate = 5.0
    """Trigger rate (Hz)."""


class Camera(SpecModel):
    """The camera (a Sony XCD-X710CR by default) and its settings."""

    model: Str = "XCD-X710CR"
    """Camera model name (informative)."""
    focal_length_mm: FocalLength = 12.0
    """Lens focal length (mm)."""
    width: ImageSide = 1024
    """Image width (px)."""
    height: ImageSide = 768
    """Image height (px)."""
    pixel_size_um: float = Field(default=4.65, strict=True, ge=0.5, le=50.0)
    """Square pixel pitch (um)."""
    distortion: tuple[Coeff, Coeff, Coeff, Coeff, Coeff] = (0.0, 0.0, 0.0, 0.0, 0.0)
    """Brown-Conrady coefficients ``[k1, k2, p1, p2, k3]``."""
    calibration: Str | None = None
    """OpenCV/ROS calibration YAML, relative to the scenario file; replaces the intrinsics
    above and must match width and height."""
    shutter_s: float = Field(default=0.001, strict=True, ge=SHUTTER_RANGE[0], le=SHUTTER_RANGE[1])
    """Shutter (exposure in trigger mode 0), s."""
    gain_db: float = Field(default=0.0, strict=True, ge=GAIN_RANGE[0], le=GAIN_RANGE[1])
    """Gain (dB)."""
    trigger: Trigger = Field(default_factory=Trigger)
    """Trigger settings."""

    def issues(self) -> list[Issue]:
        """Cross-field problems of this table (key paths relative to it)."""
        trig = self.trigger
        if trig.mode == 0 and self.shutter_s >= trig.period_s:
            return [Issue(("shutter_s",), self.shutter_s,
                          f"a shutter shorter than the trigger period {trig.period_s:g} s "
                          "(in trigger mode 0 the exposure is the shutter)")]
        return []


class UgvCamera(Camera):
    """The UGV's camera: the same camera, a shorter lens and a 5 Hz trigger by default."""

    focal_length_mm: FocalLength = 6.0
    """Lens focal length (mm)."""
    trigger: UgvTrigger = Field(default_factory=UgvTrigger)
    """Trigger settings (default 5 Hz)."""


class Mount(SpecModel):
    """Fixed lateral camera mount: optical axis along the body's y axis, tilted down."""

    side: Side = "right"
    """Which side the camera looks out of."""
    depression_deg: float = Field(default=10.0, strict=True, gt=-90.0, lt=90.0)
    """Tilt of the optical axis below the body's x-y plane (deg)."""
    lever_arm: LeverArm = (0.3, 0.0, 0.0)
    """Camera position in the body frame (x forward, y right, z down), m."""

    @property
    def depression_rad(self) -> float:
        """Depression in radians."""
        return math.radians(self.depression_deg)


class UgvMount(Mount):
    """The UGV's lateral mount; its lever arm is added to ``camera_height`` above the ground."""

    depression_deg: float = Field(default=3.0, strict=True, gt=-90.0, lt=90.0)
    """Tilt of the optical axis below the horizontal (deg)."""
    lever_arm: LeverArm = (0.0, 0.0, 0.0)
    """Horizontal offset in the body frame (x forward, y right, z down) of the camera from the
    vehicle reference point, m; z adds to ``-camera_height``."""


# ---------------------------------------------------------------------------- vehicles


class _Heading:
    """The heading conversions of a start table (its ``heading_deg`` field)."""

    heading_deg: float

    @property
    def heading_rad(self) -> float:
        """Compass heading in radians (clockwise from north, as ``vehicles`` takes it)."""
        return math.radians(self.heading_deg)

    @property
    def yaw_enu_rad(self) -> float:
        """Heading as an ENU yaw (rad, counter-clockwise from east)."""
        return compass_to_enu_yaw(self.heading_deg)


class UavStart(_Heading, SpecModel):
    """Initial state of a UAV."""

    position: Point3 = (-400.0, 0.0, 131.0)
    """ENU position (m); z is the altitude above the origin."""
    heading_deg: AngleDeg = 90.0
    """Compass heading (deg, clockwise from north)."""
    airspeed: Airspeed = 30.0
    """Initial airspeed (m/s)."""

    def issues(self) -> list[Issue]:
        """Cross-field problems of this table (key paths relative to it)."""
        z = self.position[2]
        if not 0.0 < z <= MAX_ALTITUDE_M:
            return [Issue(("position",), list(self.position),
                          f"a start above the ground: 0 < z <= {MAX_ALTITUDE_M:g} m (z is the "
                          "altitude above the flat ground at the origin)")]
        return []


class UgvStart(_Heading, SpecModel):
    """Initial state of a UGV (on the ground, z = 0)."""

    position: Point3 = (0.0, -15.0, 0.0)
    """ENU position (m), ``[x, y]`` or ``[x, y, 0]``."""
    heading_deg: AngleDeg = 270.0
    """Compass heading (deg, clockwise from north)."""
    speed: float = Field(default=0.0, strict=True, ge=0.0, le=MAX_GROUND_SPEED)
    """Initial speed (m/s)."""

    def issues(self) -> list[Issue]:
        """Cross-field problems of this table (key paths relative to it)."""
        if self.position[2] != 0.0:
            return [Issue(("position",), list(self.position), "z = 0 (the ground is flat)")]
        return []


def _rate_issues(physics_hz: int, control_hz: int) -> list[Issue]:
    if physics_hz % control_hz:
        return [
            Issue(
                ("control_hz",),
                control_hz,
                f"a rate that divides physics_hz = {physics_hz} (the control step must be a whole "
                f"multiple of the physics step)",
            )
        ]
    return []


def _side_issues(mission: Any, side: str) -> list[Issue]:
    """A lateral camera must look toward the centre of the turn."""
    if isinstance(mission, OrbitMission | PlannedMission | CircleMission | SweepMission):
        want = "right" if mission.direction == "cw" else "left"
        if side != want:
            return [
                Issue(
                    ("mount", "side"),
                    side,
                    f"'{want}': a '{mission.direction}' mission keeps its centre on the {want}, "
                    f"where the lateral camera must look",
                )
            ]
    return []


class Uav(SpecModel):
    """A fixed-wing UAV (JSBSim) with a lateral camera."""

    type: Literal["uav"]
    """Vehicle type."""
    id: Id
    """Unique identifier (also the fusion node's name)."""
    aircraft: Str = DEFAULT_AIRCRAFT
    """Aircraft model: the project's small UAV or any aircraft shipped with jsbsim (e.g. c172p)."""
    start: UavStart = Field(default_factory=UavStart)
    """Initial state."""
    mission: UavMission = Field(default_factory=OrbitMission)
    """Mission: ``kind`` = ``orbit`` (default), ``arcs``, ``planned``, ``adaptive`` or ``sweep``."""
    physics_hz: int = Field(default=120, strict=True, ge=120, le=MAX_RATE_HZ)
    """Flight-dynamics rate (Hz); JSBSim's models need at least 120 Hz."""
    control_hz: Rate = 40
    """Autopilot / guidance rate (Hz); must divide physics_hz."""
    mount: Mount = Field(default_factory=Mount)
    """Camera mount."""
    camera: Camera = Field(default_factory=Camera)
    """Camera and trigger."""

    @field_validator("mission", mode="before")
    @classmethod
    def _mission_kind(cls, value: Any) -> Any:
        return _default_kind(value, "orbit")

    def issues(self) -> list[Issue]:
        """Cross-field problems of this table (key paths relative to it)."""
        return _rate_issues(self.physics_hz, self.control_hz) + _side_issues(self.mission,
                                                                             self.mount.side)


class Ugv(SpecModel):
    """A ground vehicle (kinematic bicycle) carrying the same camera at a given height."""

    type: Literal["ugv"]
    """Vehicle type."""
    id: Id
    """Unique identifier (also the fusion node's name)."""
    start: UgvStart = Field(default_factory=UgvStart)
    """Initial state."""
    mission: UgvMission = Field(default_factory=CircleMission)
    """Mission: ``kind`` = ``circle`` (default), ``arcs`` or ``adaptive``."""
    max_speed: GroundSpeed = 8.0
    """Speed limit (m/s)."""
    physics_hz: Rate = 40
    """Vehicle model rate (Hz)."""
    control_hz: Rate = 20
    """Path-following rate (Hz); must divide physics_hz."""
    camera_height: float = Field(default=1.5, strict=True, gt=0.0, le=20.0)
    """Height of the camera above the ground (m)."""
    mount: UgvMount = Field(default_factory=UgvMount)
    """Camera mount."""
    camera: UgvCamera = Field(default_factory=UgvCamera)
    """Camera and trigger (default 6 mm lens, 5 Hz)."""

    @field_validator("mission", mode="before")
    @classmethod
    def _mission_kind(cls, value: Any) -> Any:
        return _default_kind(value, "circle")

    def issues(self) -> list[Issue]:
        """Cross-field problems of this table (key paths relative to it)."""
        issues = _rate_issues(self.physics_hz, self.control_hz) + _side_issues(
            self.mission, self.mount.side
        )
        if isinstance(self.mission, ArcsMission):
            if "altitude" in self.mission.model_fields_set:
                issues.append(Issue(("mission", "altitude"), self.mission.altitude,
                                    "no altitude (a UGV drives on the ground)"))
            for i, leg in enumerate(self.mission.legs):
                if leg.altitude is not None:
                    issues.append(
                        Issue(
                            ("mission", "legs", i, "altitude"),
                            leg.altitude,
                            "no altitude (a UGV leg is on the ground)",
                        )
                    )
        speeds = [(("mission", "speed"), self.mission.speed),
                  (("start", "speed"), self.start.speed)]
        if isinstance(self.mission, ArcsMission):
            speeds += [(("mission", "legs", i, "speed"), leg.speed)
                       for i, leg in enumerate(self.mission.legs)]
        for rel, speed in speeds:
            if speed is not None and speed > self.max_speed:
                issues.append(
                    Issue(rel, speed, f"a speed <= max_speed = {self.max_speed:g} m/s")
                )
        return issues

    @property
    def camera_position_body(self) -> tuple[float, float, float]:
        """Camera position (m) in the body frame (x fwd, y right, z down) from the ground point."""
        x, y, z = self.mount.lever_arm
        return (x, y, z - self.camera_height)


Vehicle = Annotated[Uav | Ugv, Field(discriminator="type")]
