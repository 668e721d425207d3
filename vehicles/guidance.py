"""Lateral guidance: vector-field path following over the ground with a bank feed-forward.

On an arc leg (an orbit of radius ``R`` about a ground point) the commanded ground course is
the circular vector field of Nelson et al. (2007),
``chi_c = bearing + lambda (pi/2 + atan(k_orbit (d - R) / R))``, and on a straight leg
``chi_c = chi_path - chi_inf (2/pi) atan(k_line e)``. The bank command is the coordinated-turn
feed-forward ``tan(phi_ff) = Vg^2 / (g R cos(chi - psi))`` from the *ground* speed (so the
aircraft flies a circle over the ground, not in the air mass) plus a course-error term.
Far from the circle the vector field points at it, so the orbit is captured from any start.

Altitude and airspeed: each leg may carry its own (``ArcLeg.altitude`` / ``speed``, likewise
``StraightLeg``); a leg without them is flown at the guidance's ``altitude`` and ``airspeed``.
The change between legs is one a fixed-wing aircraft can follow, and is made where it costs
the least: arcs (the passes the camera is for) are flown at their values throughout, the
transitions are flown on straights. A leg begins at the values the previous one ended with
and the commands move to its own together, linearly, at most at ``climb_rate`` (m/s) and
``accel`` (m/s^2) and, where climbing and speeding up (or descending and slowing down) at
once, within the specific-energy rate of the climb alone (the power that climbs also
accelerates; an autopilot with pitch on altitude and throttle on speed cannot do both at full
rate); a straight followed by an arc ramps ahead of its end, over the time that change needs at
its airspeed, so the arc starts at its altitude and speed. Between two arcs the change is made
at the start of the second. The autopilot is given the rate the altitude command moves at
(climb-rate damping on the climb-rate error, flight-path angle fed forward).
"""

from __future__ import annotations

import math

from vehicles.errors import VehicleValueError
from vehicles.frames import wrap_pi
from vehicles.paths import ArcLeg, LegPath, StraightLeg

G0 = 9.80665


class PathGuidance:
    """Vector-field guidance along a :class:`~vehicles.paths.LegPath` (an orbit is one arc).

    Parameters
    ----------
    path : LegPath
    altitude : float
        Commanded height above the origin's ellipsoid height (ENU z, m).
    airspeed : float
        Commanded true airspeed (m/s).
    k_orbit : float
        Vector-field gain on arcs (1).
    k_line : float
        Vector-field gain on straights (1/m).
    chi_inf : float
        Approach angle far from a straight (rad).
    course_gain : float
        Bank per unit course error is ``course_gain * Vg / g`` (1/s).
    climb_rate : float
        Climb or descent rate (m/s) of the altitude change between legs.
    accel : float
        Airspeed change rate (m/s^2) between legs.
    """

    def __init__(
        self,
        path: LegPath,
        altitude: float,
        airspeed: float,
        k_orbit: float = 2.5,
        k_line: float = 0.02,
        chi_inf: float = math.radians(60.0),
        course_gain: float = 0.6,
        climb_rate: float = 2.0,
        accel: float = 0.4,
    ) -> None:
        if not isinstance(path, LegPath):
            raise VehicleValueError(f"path must be a LegPath, got {type(path).__name__}")
        if not (math.isfinite(airspeed) and airspeed > 0):
            raise VehicleValueError(f"airspeed must be > 0 m/s, got {airspeed!r}")
        if not math.isfinite(altitude):
            raise VehicleValueError(f"altitude must be finite, got {altitude!r}")
        self.path = path
        self.altitude = float(altitude)
        self.airspeed = float(airspeed)
        self.k_orbit = float(k_orbit)
        self.k_line = float(k_line)
        self.chi_inf = float(chi_inf)
        self.course_gain = float(course_gain)
        for name, v in (("climb_rate", climb_rate), ("accel", accel)):
            if not (math.isfinite(v) and v > 0):
                raise VehicleValueError(f"{name} must be > 0, got {v!r}")
        self.climb_rate = float(climb_rate)
        self.accel = float(accel)
        legs = path.legs + ((path.final,) if path.final is not None else ())
        #: every leg flies the defaults: the commands are constant
        self.constant = all(leg.altitude in (None, self.altitude)
                            and leg.speed in (None, self.airspeed) for leg in legs)
        self._ref: tuple[float, float] | None = None

    def leg_values(self, leg) -> tuple[float, float]:
        """``(altitude, airspeed)`` commanded on ``leg`` (its own, else the defaults)."""
        return (self.altitude if leg.altitude is None else leg.altitude,
                self.airspeed if leg.speed is None else leg.speed)

    def ramp_time(self, dh: float, dv: float, v: float) -> float:
        """Seconds to change the altitude by ``dh`` (m) and the airspeed by ``dv`` (m/s) about
        the airspeed ``v`` (m/s), both together: each at most at its rate (``climb_rate``,
        ``accel``) and, when both add energy or both remove it, within one specific-energy
        rate budget ``g dh/T + v dv/T <= g climb_rate`` (the climb's power also pays for the
        speed; a descent's drag also for the slow-down)."""
        t = max(abs(dh) / self.climb_rate, abs(dv) / self.accel)
        if dh * dv > 0.0:
            t = max(t, (G0 * abs(dh) + v * abs(dv)) / (G0 * self.climb_rate))
        return t

    def profile(self, s: float, leg) -> tuple[float, float]:
        """``(altitude, airspeed)`` the commands move to at progress ``s`` (m) on ``leg`` (the
        current one): the leg's own values; on a straight followed by an arc, a linear ramp to
        the arc's over the :meth:`ramp_time` before the straight's end (at its airspeed)."""
        h1, v1 = self.leg_values(leg)
        if not isinstance(leg, StraightLeg):
            return h1, v1
        nxt = self.path.next_leg()
        if not isinstance(nxt, ArcLeg):
            return h1, v1
        h2, v2 = self.leg_values(nxt)
        t = self.ramp_time(h2 - h1, v2 - v1, max(v1, v2))
        if t <= 0.0:
            return h1, v1
        left_s = max(leg.length - s, 0.0) / max(v1, 1.0)  # s to the leg's end at its airspeed
        f = min(1.0, left_s / t)
        return h2 + f * (h1 - h2), v2 + f * (v1 - v2)

    def commands(self, e: float, n: float, vn: float, ve: float, psi: float, dt: float,
                 altitude: float | None = None,
                 airspeed: float | None = None) -> tuple[float, float, float, float]:
        """``(bank, altitude, airspeed, climb)`` commands of one control step of ``dt`` s (bank
        rad positive right, altitude ENU z m, true airspeed m/s, the rate the altitude command
        moves at m/s) from the ENU position (m), the ground velocity (m/s) and the heading
        (rad). The commands move to the :meth:`profile` no faster than :meth:`ramp_time`
        allows. The vehicle's ``altitude`` (m) and ``airspeed`` (m/s), when given, start the
        commands at the first call."""
        bank, s, leg = self._bank(e, n, vn, ve, psi)
        if self.constant:
            return bank, self.altitude, self.airspeed, 0.0
        h, v = self.profile(s, leg)
        if self._ref is None and altitude is not None and airspeed is not None:
            self._ref = (float(altitude), float(airspeed))
        if self._ref is None:
            self._ref = (h, v)
            return bank, h, v, 0.0
        h0, v0 = self._ref
        t = self.ramp_time(h - h0, v - v0, max(v, v0))
        if t > dt:
            f = dt / t
            h, v = h0 + f * (h - h0), v0 + f * (v - v0)
        self._ref = (h, v)
        return bank, h, v, (h - h0) / dt

    def bank_command(self, e: float, n: float, vn: float, ve: float, psi: float) -> float:
        """Bank command (rad, positive right) from ENU position and ground velocity."""
        return self._bank(e, n, vn, ve, psi)[0]

    def _bank(self, e: float, n: float, vn: float, ve: float, psi: float):
        chi = math.atan2(ve, vn)
        s, xt, crs, leg = self.path.update(e, n, chi)
        vg = math.hypot(vn, ve)
        ff = 0.0
        if isinstance(leg, ArcLeg):
            lam = leg.sign
            de, dn = e - leg.center[0], n - leg.center[1]
            d = math.hypot(de, dn)
            bearing = math.atan2(de, dn)
            chi_c = bearing + lam * (
                0.5 * math.pi + math.atan(self.k_orbit * (d - leg.radius) / leg.radius)
            )
            # feed-forward only close to the circle (weight 1 within R/4, 0 beyond 3R/4)
            w = min(1.0, max(0.0, 1.5 - 2.0 * abs(d - leg.radius) / leg.radius))
            if w > 0.0:
                c = max(math.cos(chi - psi), 0.5)
                ff = w * lam * math.atan(vg * vg / (G0 * leg.radius * c))
        else:
            chi_c = crs - self.chi_inf * (2.0 / math.pi) * math.atan(self.k_line * xt)
        err = wrap_pi(chi_c - chi)
        return ff + self.course_gain * max(vg, 1.0) / G0 * err, s, leg


def orbit_guidance(
    center, radius: float, direction: str, altitude: float, airspeed: float, **kwargs
) -> PathGuidance:
    """Guidance for an endless orbit of ``radius`` m about ``center`` (ENU east, north)."""
    from vehicles.paths import circle

    return PathGuidance(circle(center, radius, direction), altitude, airspeed, **kwargs)
