"""Scenario models of the environment, the fusion, the DDF network and the outputs."""

from __future__ import annotations

import math
from typing import Annotated, Literal

from pydantic import (
    Field,
    Strict,
    ValidationError,
    ValidatorFunctionWrapHandler,
    field_validator,
)
from pydantic_core import PydanticCustomError

from sim.scenario.base import (
    AngleDeg,
    Bool,
    Fraction,
    Id,
    Issue,
    SpecModel,
    Str,
)

#: Shortest interval (s) between a node's sends on a link.
MIN_PERIOD_S = 0.05
#: Latency (s): at most a minute.
Latency = Annotated[float, Strict(), Field(ge=0.0, le=60.0)]
#: Standard deviation of a latency (s).
Jitter = Annotated[float, Strict(), Field(ge=0.0, le=10.0)]
#: Interval between sends (s).
Period = Annotated[float, Strict(), Field(ge=MIN_PERIOD_S, le=3600.0)]

Turbulence = Literal["none", "light", "moderate", "severe"]

#: The consistency variance the nodes use during a run with ``fusion.rc = "auto"``, and the
#: centre of the search (12 decades around it) at its end.
RC_AUTO_START = 0.05


def wind_velocity_enu(speed: float, direction_from_deg: float) -> tuple[float, float, float]:
    """ENU air-mass velocity (m/s) of a wind of ``speed`` blowing FROM the compass direction
    ``direction_from_deg`` (deg, clockwise from north): the air moves the opposite way."""
    rad = math.radians(direction_from_deg)
    return (-speed * math.sin(rad), -speed * math.cos(rad), 0.0)


class Wind(SpecModel):
    """Steady wind."""

    speed: float = Field(default=0.0, strict=True, ge=0.0, le=20.0)
    """Wind speed (m/s), at most 20 (a gale: no small UAV flies in more)."""
    direction_from_deg: AngleDeg = 0.0
    """Compass direction the wind blows from (deg, clockwise from north)."""

    @property
    def velocity_enu(self) -> tuple[float, float, float]:
        """Air-mass velocity in ENU (m/s): where the air moves to."""
        return wind_velocity_enu(self.speed, self.direction_from_deg)


class Sun(SpecModel):
    """Directional sunlight."""

    azimuth_deg: AngleDeg = 0.0
    """Compass azimuth of the sun (deg, clockwise from north; noon sun north in the south)."""
    elevation_deg: float = Field(default=50.0, strict=True, gt=0.0, le=90.0)
    """Elevation of the sun above the horizon (deg)."""
    intensity: float = Field(default=1.0, strict=True, ge=0.0, le=10.0)
    """Relative intensity of the direct light."""

    @property
    def direction_enu(self) -> tuple[float, float, float]:
        """Unit vector from the scene toward the sun, ENU."""
        az, el = math.radians(self.azimuth_deg), math.radians(self.elevation_deg)
        return (math.cos(el) * math.sin(az), math.cos(el) * math.cos(az), math.sin(el))


class Environment(SpecModel):
    """Wind, turbulence and light."""

    wind: Wind = Field(default_factory=Wind)
    """Steady wind."""
    turbulence: Turbulence = "none"
    """JSBSim turbulence severity."""
    sun: Sun = Field(default_factory=Sun)
    """Sun direction and intensity."""
    ambient: Fraction = 0.3
    """Ambient light level relative to the sun (0 to 1)."""


class Fusion(SpecModel):
    """Angular-profile estimation: mesh, consistency model, profiled objects."""

    mesh: Literal["icosphere", "ring"] = "icosphere"
    """Mesh over viewing directions: ``icosphere`` (2D profile) or ``ring`` (azimuth only)."""
    level: int = Field(default=3, strict=True, ge=0, le=7)
    """Icosphere subdivision level (3: 642 nodes, 4: 2562)."""
    ring_nodes: int = Field(default=72, strict=True, ge=3, le=3600)
    """Nodes of a ring mesh."""
    rc: Annotated[float, Strict(), Field(gt=0.0, le=1e6)] | Literal["auto"] = 0.05
    """Consistency-model variance Rc (m^4): per edge, or per radian of edge length when
    ``rc_scaling`` is ``edge_length``. ``"auto"``: learnt from the data at the end of the run
    (type-II maximum likelihood on each object's fused information, :func:`fusion.choose_rc`);
    the nodes run with :data:`RC_AUTO_START` until then."""
    rc_scaling: Literal["none", "edge_length"] = "none"
    """Whether Rc scales with each edge's angular length."""
    trend: Literal["none", "elevation", "projected"] = "none"
    """Fixed effects of the consistency prior, integrated out (:mod:`fusion.trend`):
    ``elevation`` models the profile as ``beta_1 sin e + beta_2 cos e`` plus the consistency
    random walk (the area of a body with vertical sides and a flat top), so it extrapolates that
    trend, not a constant, across unobserved elevations; ``projected`` is the same without the
    random walk's free level (the walk has zero mean, as a projected area has no constant part),
    which keeps the extrapolation stable when one narrow elevation band is observed. Needs the
    icosphere mesh."""
    pass_bias: Literal["none", "calibrated"] = "none"
    """``calibrated``: each vehicle's observations of an object share a relative bias ``u s(A)``,
    one ``u ~ N(0, 1)`` per (object, vehicle) and ``s(A)`` the sd its camera's calibration
    measured over passes at each observation's pixel area (``AreaModel.pass_bias_sd``), carried
    into the end-of-run sigma as a considered, not estimated, bias (:mod:`fusion.consider`,
    :mod:`sim.reference`); ``none``: the observations' errors are independent."""
    direction_bias: Literal["none", "calibrated"] = "none"
    """``calibrated``: the share ``f`` of each observation's variance that its camera's
    calibration found repeated from one direction (``AreaModel.direction_frac``) is a field of
    unit biases over the profile's nodes, one per (object, vehicle, node), each observation's
    ``sqrt(f R_i)`` times its barycentric mix of them, carried into the end-of-run sigma as a
    considered bias (:func:`sim.reference.direction_information`); ``none``: not considered."""
    objects: tuple[Id, ...] | None = None
    """Ids of the objects to profile; None: every square, cylinder and vehicle declared."""
    observation: Literal["barycentric", "nearest"] = "barycentric"
    """How an observation is spread onto the mesh nodes."""

    @field_validator("rc", mode="wrap")
    @classmethod
    def _rc(cls, value: object, handler: ValidatorFunctionWrapHandler) -> float | str:
        try:
            return handler(value)
        except ValidationError:  # one message for the two alternatives
            raise PydanticCustomError("rc", "expected a number > 0 or 'auto'") from None

    def issues(self) -> list[Issue]:
        """Cross-field problems of this table (key paths relative to it)."""
        issues = []
        if self.trend != "none" and self.mesh != "icosphere":
            issues.append(Issue(("trend",), self.trend,
                                "'none' with mesh = 'ring' (a ring has one elevation; the "
                                "elevation trends need mesh = 'icosphere')"))
        if self.objects is not None:
            seen: set[str] = set()
            for i, oid in enumerate(self.objects):
                if oid in seen:
                    issues.append(Issue(("objects", i), oid, "each object listed once"))
                seen.add(oid)
        return issues


class Link(SpecModel):
    """One DDF link between two vehicles' fusion nodes; unset values take the network's."""

    between: tuple[Id, Id]
    """The two vehicle ids ``[a, b]``."""
    kind: Literal["channel", "ci"] = "channel"
    """``channel``: exact channel filter (links of this kind must form a tree); ``ci``:
    covariance intersection (may close a loop)."""
    latency_s: Latency | None = None
    """Mean one-way latency (s)."""
    jitter_s: Jitter | None = None
    """Standard deviation of the latency (s)."""
    loss: Fraction | None = None
    """Probability that a message is lost."""


class ResolvedLink(SpecModel):
    """A link with every value filled in (what the runner wires)."""

    a: Id
    b: Id
    kind: Literal["channel", "ci"]
    latency_s: Latency
    jitter_s: Jitter
    loss: Fraction
    period_s: Period


class Network(SpecModel):
    """The DDF network between the vehicles' fusion nodes."""

    links: tuple[Link, ...] | None = None
    """Links; None: a chain through the vehicles in file order (a tree)."""
    latency_s: Latency = 0.05
    """Default one-way latency (s)."""
    jitter_s: Jitter = 0.01
    """Default latency standard deviation (s)."""
    loss: Fraction = 0.0
    """Default loss probability."""
    period_s: Period = 1.0
    """Interval (s) between a node's sends on each link (at least MIN_PERIOD_S: a node
    sends at most 20 times a second)."""
    key_file: Str | None = None
    """HMAC-SHA256 key file of the DDF links (``fusion.ddf.load_key``: hexadecimal text, at least
    32 bytes; relative to the scenario file). Every message carries a tag made with the key, and
    a message without the right tag is refused before decoding (counted in ``summary.json``
    ``network.auth_refused``); None: no authentication."""


#: A telemetry message rate (Hz).
RateHz = Annotated[float, Strict(), Field(gt=0, le=1000)]


class TelemetryRates(SpecModel):
    """MAVLink telemetry rates (Hz); the defaults are an autopilot's."""

    heartbeat_hz: RateHz = 1.0
    """HEARTBEAT (autopilot and camera), SYSTEM_TIME, HOME_POSITION, GPS_GLOBAL_ORIGIN."""
    attitude_hz: RateHz = 10.0
    """ATTITUDE."""
    position_hz: RateHz = 5.0
    """GLOBAL_POSITION_INT, GPS_RAW_INT, VFR_HUD, WIND (UAV)."""
    local_hz: RateHz | None = None
    """LOCAL_POSITION_NED and ATTITUDE_QUATERNION; unset: with every vehicle state (the
    control rate), so that a replay of the log reproduces the run."""


class Outputs(SpecModel):
    """What the run directory gets."""

    frames_every: int = Field(default=0, strict=True, ge=0, le=1_000_000)
    """Save every k-th frame per camera as PNG (raw Bayer and RGB); 0: none."""
    plots: Bool = True
    """Write the plots (trajectory, mosaic, profile maps)."""
    telemetry: Bool = True
    """Write the MAVLink telemetry log ``telemetry.tlog``."""
    telemetry_rates: TelemetryRates = Field(default_factory=TelemetryRates)
    """Rates of the telemetry messages (the log and the live stream)."""
