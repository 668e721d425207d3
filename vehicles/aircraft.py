"""Aircraft models: where they are found and the per-aircraft autopilot configuration.

``delta_pusher`` (the default) is authored in this project under ``assets/aircraft/``; any
aircraft shipped with the PyPI ``jsbsim`` package (e.g. ``c172p``) can be chosen by name.
"""

from __future__ import annotations

import difflib
import math
import os
from dataclasses import dataclass, field
from pathlib import Path

from vehicles.errors import VehicleValueError

#: Project aircraft directory (``assets/aircraft`` at the repository root).
PROJECT_AIRCRAFT_DIR = Path(__file__).resolve().parents[1] / "assets" / "aircraft"

DEFAULT_AIRCRAFT = "delta_pusher"


@dataclass(frozen=True)
class AutopilotGains:
    """Gains of the Python autopilot (angles rad, speeds m/s, commands normalised -1..1).

    ``*_sign`` map the autopilot's conventions (positive elevator = nose up, positive aileron =
    roll right, positive rudder = yaw right) to the model's ``fcs/*-cmd-norm`` signs.
    """

    roll_kp: float = 0.6
    roll_ki: float = 0.1
    roll_kd: float = 0.06
    pitch_kp: float = 1.2
    pitch_ki: float = 0.6
    pitch_kd: float = 0.15
    alt_kp: float = 0.012
    alt_ki: float = 0.0015
    alt_kd: float = 0.025
    speed_kp: float = 0.06
    speed_ki: float = 0.03
    beta_k: float = 1.0
    yaw_damp: float = 0.3
    max_pitch: float = math.radians(15.0)
    max_aileron: float = 1.0
    max_elevator: float = 1.0
    max_rudder: float = 1.0
    elevator_sign: float = -1.0
    aileron_sign: float = 1.0
    rudder_sign: float = 1.0


@dataclass(frozen=True)
class AircraftLimits:
    """Safe-flight limits of an aircraft.

    Parameters
    ----------
    max_bank : float
        Maximum bank (rad).
    stall_speed : float
        1-g stall speed (m/s, true airspeed at the flying altitude).
    stall_margin : float
        Required ratio of airspeed to the stall speed at the flown load factor.
    max_load_factor : float
        Maximum normal load factor (g).
    min_alt, max_alt : float
        Height limits above the ground (m).
    """

    max_bank: float = math.radians(45.0)
    stall_speed: float = 20.0
    stall_margin: float = 1.3
    max_load_factor: float = 2.0
    min_alt: float = 40.0
    max_alt: float = 600.0

    def __post_init__(self) -> None:
        if not 0 < self.max_bank < math.pi / 2:
            raise VehicleValueError(f"max_bank must be in (0, pi/2) rad, got {self.max_bank!r}")
        if not self.stall_speed > 0:
            raise VehicleValueError(f"stall_speed must be > 0 m/s, got {self.stall_speed!r}")
        if not self.stall_margin >= 1:
            raise VehicleValueError(f"stall_margin must be >= 1, got {self.stall_margin!r}")
        if not self.max_load_factor > 1:
            raise VehicleValueError(f"max_load_factor must be > 1 g, got {self.max_load_factor!r}")
        if not 0 <= self.min_alt < self.max_alt:
            raise VehicleValueError(
                f"need 0 <= min_alt < max_alt, got min_alt={self.min_alt}, max_alt={self.max_alt}"
            )


@dataclass(frozen=True)
class AircraftConfig:
    """How to fly one JSBSim model: gains, limits, nominal airspeed, electric-prop spin-up."""

    name: str
    gains: AutopilotGains = field(default_factory=AutopilotGains)
    limits: AircraftLimits = field(default_factory=AircraftLimits)
    cruise_speed: float = 35.0
    trim_throttle: float = 0.45
    trim_alpha: float = math.radians(4.0)
    piston: bool = False


CONFIGS: dict[str, AircraftConfig] = {
    "delta_pusher": AircraftConfig("delta_pusher"),
    "c172p": AircraftConfig(
        "c172p",
        gains=AutopilotGains(
            roll_kp=1.5,
            roll_ki=0.2,
            roll_kd=0.3,
            pitch_kp=3.0,
            pitch_ki=1.0,
            pitch_kd=0.8,
            alt_kp=0.008,
            alt_ki=0.0008,
            alt_kd=0.02,
            speed_kp=0.08,
            speed_ki=0.02,
            beta_k=2.0,
            yaw_damp=1.0,
            max_pitch=math.radians(12.0),
            elevator_sign=-1.0,
            aileron_sign=1.0,
            rudder_sign=-1.0,
        ),
        limits=AircraftLimits(stall_speed=24.0, max_bank=math.radians(45.0), max_alt=3000.0),
        cruise_speed=50.0,
        trim_throttle=0.7,
        trim_alpha=math.radians(2.0),
        piston=True,
    ),
}


def shipped_aircraft() -> list[str]:
    """Names of the aircraft shipped with the installed jsbsim package."""
    import jsbsim

    root = Path(jsbsim.get_default_root_dir()) / "aircraft"
    return sorted(p.name for p in root.iterdir() if (p / f"{p.name}.xml").is_file())


def project_aircraft(aircraft_dir: str | os.PathLike | None = None) -> list[str]:
    """Names of the aircraft in the project's ``assets/aircraft`` (or ``aircraft_dir``)."""
    d = Path(aircraft_dir) if aircraft_dir is not None else PROJECT_AIRCRAFT_DIR
    if not d.is_dir():
        return []
    return sorted(p.name for p in d.iterdir() if (p / f"{p.name}.xml").is_file())


def resolve_aircraft(name: str, aircraft_dir: str | os.PathLike | None = None) -> Path:
    """Directory holding the aircraft directory ``name``; raises with a suggestion if unknown."""
    own = project_aircraft(aircraft_dir)
    if name in own:
        return Path(aircraft_dir) if aircraft_dir is not None else PROJECT_AIRCRAFT_DIR
    import jsbsim

    shipped = shipped_aircraft()
    if name in shipped:
        return Path(jsbsim.get_default_root_dir()) / "aircraft"
    close = difflib.get_close_matches(name, own + shipped, n=3)
    hint = f"; did you mean {', '.join(repr(c) for c in close)}?" if close else ""
    raise VehicleValueError(
        f"aircraft {name!r} not found in the project ({', '.join(own) or 'none'}) nor among "
        f"the {len(shipped)} aircraft shipped with jsbsim{hint}"
    )


def config_for(name: str) -> AircraftConfig:
    """Autopilot configuration for ``name``; unknown models get the c172p-like generic one."""
    if name in CONFIGS:
        return CONFIGS[name]
    base = CONFIGS["c172p"]
    return AircraftConfig(
        name,
        base.gains,
        base.limits,
        base.cruise_speed,
        base.trim_throttle,
        base.trim_alpha,
        piston=True,
    )
