"""JSBSim fixed-wing UAV with the Python autopilot and path guidance.

Stepping interface (common to :class:`UAV` and :class:`vehicles.ugv.UGV`)
-----------------------------------------------------------------------
``physics_dt``
    The FDM step (s); 1/120 s by default (JSBSim at 120 Hz).
``control_dt``
    The autopilot/guidance step (s), a whole multiple of ``physics_dt`` (1/40 s by default).
``step(dt=None)``
    Advance the simulation by ``dt`` seconds (default ``control_dt``); ``dt`` must be a whole
    multiple of ``physics_dt``. The autopilot runs every ``control_dt`` of simulated time.
    Returns nothing; read :attr:`state` afterwards.
``state``
    A frozen :class:`vehicles.state.VehicleState` at the current time ``t``.
``t``
    Current simulation time (s), starting at 0.

Wind is the air-mass velocity in ENU (m/s; ``(5, 0, 0)`` is a wind blowing *towards* the east)
and JSBSim's turbulence (:class:`Turbulence`), both set by the caller, at construction or later.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass

import numpy as np

from vehicles.aircraft import DEFAULT_AIRCRAFT, AircraftConfig, config_for, resolve_aircraft
from vehicles.autopilot import Autopilot
from vehicles.errors import VehicleError, VehicleValueError
from vehicles.frames import LocalFrame, euler_to_quaternion_enu
from vehicles.guidance import PathGuidance
from vehicles.state import VehicleState

FT = 0.3048
_TURB_TYPES = {"none": 0, "standard": 1, "culp": 2, "milspec": 3, "tustin": 4}


@dataclass(frozen=True)
class Turbulence:
    """JSBSim turbulence settings (MIL-F-8785C Dryden or Tustin forms).

    Parameters
    ----------
    kind : str
        ``"milspec"`` (Dryden), ``"tustin"`` or ``"none"``.
    wind_20ft : float
        Wind speed 20 ft above ground (m/s) that sets the low-altitude intensity
        (MIL-F-8785C: light 7.7 m/s (15 kt), moderate 15.4, severe 23).
    severity : int
        JSBSim probability-of-exceedance index 0..7 for high altitude (1 light, 3 moderate).
    seed : int
        JSBSim's random seed (draw it from the component's numpy Generator).
    """

    kind: str = "milspec"
    wind_20ft: float = 7.7
    severity: int = 1
    seed: int = 1

    def __post_init__(self) -> None:
        if self.kind not in _TURB_TYPES:
            raise VehicleValueError(
                f"Turbulence.kind must be one of {sorted(_TURB_TYPES)}, got {self.kind!r}"
            )
        if not (math.isfinite(self.wind_20ft) and self.wind_20ft >= 0):
            raise VehicleValueError(
                f"Turbulence.wind_20ft must be >= 0 m/s, got {self.wind_20ft!r}"
            )
        if self.severity not in range(8):
            raise VehicleValueError(f"Turbulence.severity must be 0..7, got {self.severity!r}")

    @classmethod
    def light(cls, rng: np.random.Generator) -> Turbulence:
        """Light Dryden turbulence with a seed drawn from ``rng``."""
        return cls("milspec", 7.7, 1, int(rng.integers(1, 2**31 - 1)))


def _Collector(jsbsim):  # builds a class deriving from jsbsim's logger lazily
    class Collector(jsbsim.FGLogger):
        """Keeps WARN-and-above JSBSim messages, drops the rest (banner, info)."""

        def __init__(self) -> None:
            super().__init__()
            self.level = 0
            self.records: list[str] = []

        def set_level(self, level) -> None:
            self.level = level

        def file_location(self, filename, line) -> None:
            pass

        def message(self, message) -> None:
            if self.level >= jsbsim.LogLevel.WARN and message.strip():
                self.records.append(message.strip())

        def format(self, format) -> None:
            pass

        def flush(self) -> None:
            pass

    return Collector()


_READ = {
    "lat": "position/lat-geod-rad",
    "lon": "position/long-gc-rad",
    "alt": "position/geod-alt-ft",
    "vn": "velocities/v-north-fps",
    "ve": "velocities/v-east-fps",
    "vd": "velocities/v-down-fps",
    "phi": "attitude/phi-rad",
    "theta": "attitude/theta-rad",
    "psi": "attitude/psi-rad",
    "p": "velocities/p-rad_sec",
    "q": "velocities/q-rad_sec",
    "r": "velocities/r-rad_sec",
    "vt": "velocities/vt-fps",
    "beta": "aero/beta-rad",
    "alpha": "aero/alpha-rad",
    "nz": "accelerations/Nz",
    "t": "simulation/sim-time-sec",
}
_WRITE = (
    "fcs/aileron-cmd-norm",
    "fcs/elevator-cmd-norm",
    "fcs/rudder-cmd-norm",
    "fcs/throttle-cmd-norm",
)


class UAV:
    """A JSBSim fixed-wing UAV flying :class:`~vehicles.guidance.PathGuidance`.

    Parameters
    ----------
    frame : LocalFrame
        Local ENU frame (its origin is the scenario origin).
    start : (3,) float
        Start position in ENU (m); ``start[2]`` is the height above the origin.
    heading : float
        Start heading (rad from north, clockwise).
    guidance : PathGuidance, optional
        Path to fly; without one the UAV holds wings level at the start height and cruise speed.
    aircraft : str
        Model name: ``"delta_pusher"`` (project default) or any jsbsim-shipped model.
    airspeed : float, optional
        Start airspeed (m/s); default the guidance's, else the aircraft's cruise speed.
    physics_hz, control_hz : float
        FDM and autopilot rates; ``physics_hz`` must be a whole multiple of ``control_hz``.
    wind_enu : (3,) float
        Steady air-mass velocity (m/s).
    turbulence : Turbulence, optional
    aircraft_dir : path, optional
        Directory of project aircraft (default ``assets/aircraft``).
    config : AircraftConfig, optional
        Override the autopilot gains / limits for the model.
    """

    def __init__(
        self,
        frame: LocalFrame,
        start=(0.0, 0.0, 150.0),
        heading: float = 0.0,
        guidance: PathGuidance | None = None,
        aircraft: str = DEFAULT_AIRCRAFT,
        airspeed: float | None = None,
        physics_hz: float = 120.0,
        control_hz: float = 40.0,
        wind_enu=(0.0, 0.0, 0.0),
        turbulence: Turbulence | None = None,
        aircraft_dir: str | os.PathLike | None = None,
        config: AircraftConfig | None = None,
    ) -> None:
        import jsbsim

        if not isinstance(frame, LocalFrame):
            raise VehicleValueError(f"frame must be a LocalFrame, got {type(frame).__name__}")
        start = np.asarray(start, dtype=float)
        if start.shape != (3,) or not np.all(np.isfinite(start)):
            raise VehicleValueError(f"start must be a finite (3,) ENU position, got {start!r}")
        if not (physics_hz >= 120.0 and math.isfinite(physics_hz)):
            raise VehicleValueError(f"physics_hz must be >= 120 Hz, got {physics_hz!r}")
        ratio = physics_hz / control_hz if control_hz > 0 else math.nan
        if not (math.isfinite(ratio) and ratio >= 1 and abs(ratio - round(ratio)) < 1e-9):
            raise VehicleValueError(
                f"physics_hz / control_hz must be a whole number >= 1, got {physics_hz} / "
                f"{control_hz}"
            )
        self.frame = frame
        self.config = config or config_for(aircraft)
        self.aircraft = aircraft
        self.physics_dt = 1.0 / physics_hz
        self.substeps = round(ratio)
        self.control_dt = self.substeps * self.physics_dt
        self.guidance = guidance
        v0 = (
            airspeed
            if airspeed is not None
            else (guidance.airspeed if guidance is not None else self.config.cruise_speed)
        )
        if not (math.isfinite(v0) and v0 > 0):
            raise VehicleValueError(f"airspeed must be > 0 m/s, got {v0!r}")
        self._hold_alt = float(start[2])
        self._hold_speed = float(v0)

        acdir = resolve_aircraft(aircraft, aircraft_dir)
        # JSBSim's banner and load messages go to a logger of our own for the load only (the
        # previous logger is put back); warnings are kept in ``jsbsim_messages``
        log = _Collector(jsbsim)
        previous = jsbsim.get_logger()
        jsbsim.set_logger(log)
        try:
            fdm = jsbsim.FGFDMExec(jsbsim.get_default_root_dir())
            fdm.set_debug_level(0)
            fdm.set_aircraft_path(str(acdir))
            ok = fdm.load_model(aircraft)
        finally:
            jsbsim.set_logger(previous)
        self.jsbsim_messages = tuple(log.records)
        if not ok:
            raise VehicleError(
                f"JSBSim failed to load aircraft {aircraft!r} from {acdir}: "
                + " ".join(self.jsbsim_messages)
            )
        fdm.set_dt(self.physics_dt)
        self.fdm = fdm
        pm = fdm.get_property_manager()
        self._n = {k: pm.get_node(v) for k, v in _READ.items()}
        self._w = [pm.get_node(p) for p in _WRITE]
        names = (
            "lat",
            "lon",
            "alt",
            "vn",
            "ve",
            "vd",
            "phi",
            "theta",
            "psi",
            "p",
            "q",
            "r",
            "vt",
            "beta",
        )
        self._getters = tuple(self._n[k].get_double_value for k in names)
        self._getters_all = self._getters + tuple(
            self._n[k].get_double_value for k in ("nz", "alpha", "t")
        )
        lim = self.config.limits
        self.autopilot = Autopilot(self.config.gains, lim.max_bank, 1.1 * lim.stall_speed)
        self.set_wind(wind_enu)
        self.set_turbulence(turbulence)
        self._start = start
        self._heading = float(heading)
        self.trim_result = self._initialise(start, float(heading), v0)
        self._t0 = fdm.get_sim_time()

    # -- set-up -----------------------------------------------------------------------------
    def set_wind(self, wind_enu) -> None:
        """Set the steady air-mass velocity (ENU, m/s)."""
        w = np.asarray(wind_enu, dtype=float)
        if w.shape != (3,) or not np.all(np.isfinite(w)):
            raise VehicleValueError(f"wind_enu must be a finite (3,) vector in m/s, got {w!r}")
        self.wind_enu = w.copy()
        self.fdm["atmosphere/wind-north-fps"] = w[1] / FT
        self.fdm["atmosphere/wind-east-fps"] = w[0] / FT
        self.fdm["atmosphere/wind-down-fps"] = -w[2] / FT

    def set_turbulence(self, turbulence: Turbulence | None) -> None:
        """Set (or with ``None`` switch off) JSBSim's turbulence."""
        if turbulence is None:
            turbulence = Turbulence("none", 0.0, 0, 1)
        if not isinstance(turbulence, Turbulence):
            raise VehicleValueError(
                f"turbulence must be a Turbulence or None, got {type(turbulence).__name__}"
            )
        self.turbulence = turbulence
        f = self.fdm
        f["atmosphere/randomseed"] = turbulence.seed
        f["atmosphere/turb-type"] = _TURB_TYPES[turbulence.kind]
        f["atmosphere/turbulence/milspec/windspeed_at_20ft_AGL-fps"] = turbulence.wind_20ft / FT
        f["atmosphere/turbulence/milspec/severity"] = turbulence.severity

    def _set_ic(self, start, heading: float, v: float, alpha: float) -> None:
        f = self.fdm
        lat, lon, h = self.frame.enu_to_geodetic(start)
        f["ic/terrain-elevation-ft"] = (self.frame.h0 - 1000.0) / FT
        f["ic/lat-geod-rad"] = float(lat)
        f["ic/long-gc-rad"] = float(lon)
        # ic/geod-alt-ft is read-only: set the height above sea level, then correct it by the
        # (millimetre) difference between JSBSim's sea level and the WGS-84 ellipsoid
        f["ic/h-sl-ft"] = float(h) / FT
        f["ic/h-sl-ft"] = float(h) / FT + (float(h) / FT - f["ic/geod-alt-ft"])
        # attitude, the horizontal wind (JSBSim takes it through magnitude and the direction
        # it blows towards; ic/vw-north-fps etc. do not reach the atmosphere), then the ground
        # velocity = air velocity (level, along the heading) + wind
        f["ic/phi-rad"] = 0.0
        f["ic/theta-rad"] = alpha
        f["ic/psi-true-rad"] = heading
        w = self.wind_enu
        f["ic/vw-mag-fps"] = math.hypot(w[0], w[1]) / FT
        f["ic/vw-dir-deg"] = math.degrees(math.atan2(w[0], w[1]))
        f["ic/vn-fps"] = (v * math.cos(heading) + w[1]) / FT
        f["ic/ve-fps"] = (v * math.sin(heading) + w[0]) / FT
        f["ic/vd-fps"] = -w[2] / FT
        f["ic/p-rad_sec"] = 0.0
        f["ic/q-rad_sec"] = 0.0
        f["ic/r-rad_sec"] = 0.0

    def _run_ic(self) -> None:
        if not self.fdm.run_ic():
            raise VehicleError(f"JSBSim run_ic failed for {self.aircraft!r}")
        self.set_wind(self.wind_enu)

    def _initialise(self, start, heading: float, v: float) -> dict:
        """Spin the propeller up, fly level until steady (the trim), then restart there."""
        cfg = self.config
        f = self.fdm
        self._set_ic(start, heading, v, cfg.trim_alpha)
        self._run_ic()
        if cfg.piston:
            f["propulsion/set-running"] = -1
            f["fcs/mixture-cmd-norm"] = 1.0
        else:
            # constant-power motor: avoid the infinite torque of a propeller at rest
            f["fcs/throttle-cmd-norm"] = 1e-4
            f.run()
        self.autopilot.preload(0.0, cfg.trim_throttle, cfg.trim_alpha)
        # fly wings level, straight, at the target height and speed until steady; restart
        # there and fly again, so that the second pass starts close to the trim
        alt_cmd = float(start[2])
        n = self._n
        for duration in (20.0, 15.0):
            for _ in range(int(duration / self.control_dt)):
                self._control(0.0, alt_cmd, v)
                for _ in range(self.substeps):
                    f.run()
            alpha = n["alpha"].get_double_value()
            theta = n["theta"].get_double_value()
            elev = self.autopilot.pitch.integral
            thr = self.autopilot.speed.integral
            ail = self.autopilot.roll.integral
            self._set_ic(start, heading, v, alpha)
            self._run_ic()
            self.autopilot.preload(elev, thr, theta, ail)
            self._w[0].set_double_value(self.config.gains.aileron_sign * ail)
            self._w[1].set_double_value(self.config.gains.elevator_sign * elev)
            self._w[3].set_double_value(thr)
        res = {
            "alpha": alpha,
            "theta": theta,
            "elevator": self.config.gains.elevator_sign * elev,
            "throttle": thr,
            "aileron": self.config.gains.aileron_sign * ail,
        }
        # the trim's quality: one control step from the restart, accelerations near zero
        for _ in range(self.substeps):
            f.run()
        res["airspeed"] = n["vt"].get_double_value() * FT
        res["q"] = n["q"].get_double_value()
        res["udot"] = f["accelerations/udot-ft_sec2"] * FT
        res["wdot"] = f["accelerations/wdot-ft_sec2"] * FT
        # restart at the start point in that trim
        self._set_ic(start, heading, v, alpha)
        self._run_ic()
        self.autopilot.preload(elev, thr, theta, ail)
        w_ail, el, rud, th = self._w
        el.set_double_value(res["elevator"])
        th.set_double_value(thr)
        w_ail.set_double_value(res["aileron"])
        rud.set_double_value(0.0)
        for name, val in res.items():
            if not math.isfinite(val):
                raise VehicleError(f"trim of {self.aircraft!r} failed: {name} = {val}")
        return res

    # -- stepping ---------------------------------------------------------------------------
    def _control(self, bank_override: float | None, alt_cmd: float, speed_cmd: float) -> None:
        lat, lon, alt, vn, ve, vd, phi, theta, psi, p, q, r, vt, beta = [g() for g in self._getters]
        alt *= FT
        vn *= FT
        ve *= FT
        if bank_override is None:
            _e, _n, u = self.frame.geodetic_to_enu_scalar(lat, lon, alt)
            bank, alt_cmd, speed_cmd, climb = self.guidance.commands(
                _e, _n, vn, ve, psi, self.control_dt, u, vt * FT)
        else:
            u = alt - self.frame.h0
            bank = bank_override
            climb = 0.0
        ail, elev, rud, thr = self.autopilot.update(
            self.control_dt,
            bank,
            alt_cmd,
            speed_cmd,
            phi,
            theta,
            p,
            q,
            r,
            u,
            -vd * FT,
            vt * FT,
            beta,
            climb,
        )
        w = self._w
        w[0].set_double_value(ail)
        w[1].set_double_value(elev)
        w[2].set_double_value(rud)
        w[3].set_double_value(thr)

    def step(self, dt: float | None = None) -> None:
        """Advance by ``dt`` s (default ``control_dt``), a whole multiple of ``physics_dt``."""
        if dt is None:
            n_ctrl, rem = 1, 0
        else:
            k = dt / self.physics_dt
            if not (math.isfinite(k) and k >= 1 and abs(k - round(k)) < 1e-6):
                raise VehicleValueError(
                    f"dt must be a positive whole multiple of physics_dt={self.physics_dt:.6g} s, "
                    f"got {dt!r}"
                )
            k = round(k)
            n_ctrl, rem = divmod(k, self.substeps)
            if rem:
                raise VehicleValueError(
                    f"dt must be a whole multiple of control_dt={self.control_dt:.6g} s, got {dt!r}"
                )
        f = self.fdm
        g = self.guidance
        alt_cmd = g.altitude if g is not None else self._hold_alt
        v_cmd = g.airspeed if g is not None else self._hold_speed
        override = None if g is not None else 0.0
        for _ in range(n_ctrl):
            self._control(override, alt_cmd, v_cmd)
            for _ in range(self.substeps):
                f.run()

    def set_guidance(self, guidance: PathGuidance | None) -> None:
        """Fly ``guidance`` from now on (``None``: hold wings level)."""
        if guidance is not None and not isinstance(guidance, PathGuidance):
            raise VehicleValueError(
                f"guidance must be a PathGuidance or None, got {type(guidance).__name__}"
            )
        self.guidance = guidance

    @property
    def t(self) -> float:
        """Simulation time (s) since the start."""
        return self._n["t"].get_double_value() - self._t0

    @property
    def state(self) -> VehicleState:
        """The current :class:`VehicleState`."""
        lat, lon, alt, vn, ve, vd, phi, theta, psi, p, q, r, vt, _beta, nz, alpha, t = [
            g() for g in self._getters_all
        ]
        alt *= FT
        return VehicleState._fast(
            t - self._t0,
            lat,
            lon,
            alt,
            self.frame.geodetic_to_enu_scalar(lat, lon, alt),
            (ve * FT, vn * FT, -vd * FT),
            euler_to_quaternion_enu(phi, theta, psi),
            (phi, theta, psi),
            (p, q, r),
            vt * FT,
            phi,
            nz,
            alpha,
        )
