"""Lateral guidance: vector-field path following over the ground with a bank feed-forward.

On an arc leg (an orbit of radius ``R`` about a ground point) the commanded ground course is
the circular vector field of Nelson et al. (2007),
``chi_c = bearing + lambda (pi/2 + atan(k_orbit (d - R) / R))``, and on a straight leg
``chi_c = chi_path - chi_inf (2/pi) atan(k_line e)``. The bank command is the coordinated-turn
feed-forward ``tan(phi_ff) = Vg^2 / (g R cos(chi - psi))`` from the *ground* speed (so the
aircraft flies a circle over the ground, not in the air mass) plus a course-error term.
Far from the circle the vector field points at it, so the orbit is captured from any start.
"""

from __future__ import annotations

import math

from vehicles.errors import VehicleValueError
from vehicles.frames import wrap_pi
from vehicles.paths import ArcLeg, LegPath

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

    def bank_command(self, e: float, n: float, vn: float, ve: float, psi: float) -> float:
        """Bank command (rad, positive right) from ENU position and ground velocity."""
        _s, xt, crs, leg = self.path.update(e, n)
        vg = math.hypot(vn, ve)
        chi = math.atan2(ve, vn)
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
        return ff + self.course_gain * max(vg, 1.0) / G0 * err


def orbit_guidance(
    center, radius: float, direction: str, altitude: float, airspeed: float, **kwargs
) -> PathGuidance:
    """Guidance for an endless orbit of ``radius`` m about ``center`` (ENU east, north)."""
    from vehicles.paths import circle

    return PathGuidance(circle(center, radius, direction), altitude, airspeed, **kwargs)
