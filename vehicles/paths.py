"""Ground paths the vehicles follow: a circle about a point, and chains of straight and arc legs.

All coordinates are local ENU metres (east, north). Courses are measured from north clockwise
(rad), like aircraft headings. ``direction`` is ``"cw"`` or ``"ccw"`` seen from above.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from vehicles.errors import VehicleValueError

_TWO_PI = 2.0 * math.pi


def _check_dir(direction: str) -> float:
    if direction == "cw":
        return 1.0
    if direction == "ccw":
        return -1.0
    raise VehicleValueError(f"direction must be 'cw' or 'ccw', got {direction!r}")


@dataclass(frozen=True)
class StraightLeg:
    """Straight leg from ``start`` to ``end`` (ENU east, north; m)."""

    start: tuple[float, float]
    end: tuple[float, float]

    def __post_init__(self) -> None:
        if math.dist(self.start, self.end) < 1e-6:
            raise VehicleValueError(f"StraightLeg start and end coincide: {self.start}")

    @property
    def length(self) -> float:
        return math.dist(self.start, self.end)

    @property
    def course(self) -> float:
        return math.atan2(self.end[0] - self.start[0], self.end[1] - self.start[1])

    def project(self, e: float, n: float) -> tuple[float, float, float, float]:
        """``(s, cross_track, course, curvature)``: progress along the leg (m), signed offset
        (m, positive right of the leg), path course (rad) and signed curvature (1/m, > 0 right)."""
        L = self.length
        ue, un = (self.end[0] - self.start[0]) / L, (self.end[1] - self.start[1]) / L
        de, dn = e - self.start[0], n - self.start[1]
        s = de * ue + dn * un
        xt = de * un - dn * ue  # right of track positive
        return s, xt, self.course, 0.0

    def point_at(self, s: float) -> tuple[float, float]:
        L = self.length
        f = s / L
        return (
            self.start[0] + f * (self.end[0] - self.start[0]),
            self.start[1] + f * (self.end[1] - self.start[1]),
        )


@dataclass(frozen=True)
class ArcLeg:
    """Arc about ``center`` (ENU east, north; m) of ``radius`` (m).

    ``start_bearing`` is the bearing (rad from north, clockwise) of the arc's first point seen
    from the centre; ``sweep`` (rad, > 0) the angle flown; ``direction`` ``"cw"`` or ``"ccw"``.
    ``sweep = inf`` makes a full, endless circle.
    """

    center: tuple[float, float]
    radius: float
    direction: str = "cw"
    start_bearing: float = 0.0
    sweep: float = math.inf

    def __post_init__(self) -> None:
        _check_dir(self.direction)
        if not (math.isfinite(self.radius) and self.radius > 0):
            raise VehicleValueError(f"ArcLeg radius must be > 0 m, got {self.radius!r}")
        if not self.sweep > 0:
            raise VehicleValueError(f"ArcLeg sweep must be > 0 rad, got {self.sweep!r}")

    @property
    def sign(self) -> float:
        """+1 clockwise, -1 counter-clockwise."""
        return _check_dir(self.direction)

    @property
    def length(self) -> float:
        return self.radius * self.sweep

    def project(self, e: float, n: float) -> tuple[float, float, float, float]:
        """See :meth:`StraightLeg.project`; cross-track is positive outside for cw, inside for ccw
        (i.e. right of the direction of travel)."""
        lam = self.sign
        de, dn = e - self.center[0], n - self.center[1]
        d = math.hypot(de, dn)
        bearing = math.atan2(de, dn)
        ang = lam * (bearing - self.start_bearing) % _TWO_PI
        if math.isfinite(self.sweep) and ang > 0.5 * (self.sweep + _TWO_PI):
            ang -= _TWO_PI  # just before the start
        s = ang * self.radius
        course = bearing + lam * 0.5 * math.pi
        xt = -lam * (d - self.radius)  # right of travel positive (cw: inside is right)
        return s, xt, course, lam / self.radius

    def point_at(self, s: float) -> tuple[float, float]:
        b = self.start_bearing + self.sign * s / self.radius
        return (
            self.center[0] + self.radius * math.sin(b),
            self.center[1] + self.radius * math.cos(b),
        )

    def end_point(self) -> tuple[float, float]:
        return self.point_at(self.length)


class LegPath:
    """A chain of legs flown in order, looping back to the first after the last.

    A ``LegPath`` holds the progress along it (``index`` of the current leg, ``passes``
    completed), so each vehicle needs its own instance.

    Parameters
    ----------
    legs : sequence of StraightLeg or ArcLeg
    loop : bool
        Start again at the first leg after the last (otherwise hold the last leg).
    """

    def __init__(self, legs, loop: bool = True) -> None:
        legs = list(legs)
        if not legs:
            raise VehicleValueError("LegPath needs at least one leg, got none")
        for i, leg in enumerate(legs):
            if not isinstance(leg, StraightLeg | ArcLeg):
                raise VehicleValueError(
                    f"LegPath legs[{i}] must be a StraightLeg or ArcLeg, got {type(leg).__name__}"
                )
        self.legs = tuple(legs)
        self.loop = bool(loop)
        self.index = 0
        self.passes = 0

    def update(self, e: float, n: float) -> tuple[float, float, float, object]:
        """Move to the next leg once the current one is completed (at most one leg per call,
        since a vehicle moves continuously); return ``(s, cross_track, course, leg)``."""
        leg = self.legs[self.index]
        s, xt, crs, _k = leg.project(e, n)
        if s >= leg.length and (self.loop or self.index + 1 < len(self.legs)):
            if self.index + 1 < len(self.legs):
                self.index += 1
            else:
                self.index = 0
                self.passes += 1
            leg = self.legs[self.index]
            s, xt, crs, _k = leg.project(e, n)
        return s, xt, crs, leg

    def lookahead(self, s: float, distance: float) -> tuple[float, float]:
        """Point ``distance`` m further along the path from progress ``s`` on the current leg."""
        i = self.index
        s2 = s + distance
        for _ in range(len(self.legs) + 1):
            leg = self.legs[i]
            if s2 <= leg.length or (not self.loop and i == len(self.legs) - 1):
                return leg.point_at(max(s2, 0.0))
            s2 -= leg.length
            i = (i + 1) % len(self.legs)
        return self.legs[i].point_at(s2)


def circle(center: tuple[float, float], radius: float, direction: str = "cw") -> LegPath:
    """An endless circle about ``center`` (ENU, m) as a one-leg :class:`LegPath`."""
    return LegPath([ArcLeg(tuple(center), float(radius), direction)], loop=True)


def racetrack_passes(
    center: tuple[float, float],
    radius: float,
    direction: str = "cw",
    arc_sweep: float = math.pi,
    straight: float = 300.0,
    axis_bearing: float = 0.0,
) -> LegPath:
    """Banked passes past a target: an arc of ``arc_sweep`` about the target, a straight exit,
    a turn-around arc, a straight back into the next pass (the paper's Fig. 3 "several passes").

    Parameters
    ----------
    center : (2,) float
        Target (ENU east, north; m): the centre of the viewing arc.
    radius : float
        Viewing arc radius (m); the turn-around arc uses the same radius.
    direction : str
        Sense of the viewing arc (``"cw"`` for a right-looking camera).
    arc_sweep : float
        Angle flown around the target per pass (rad, <= pi).
    straight : float
        Length of each straight (m).
    axis_bearing : float
        Bearing (rad) from the target of the middle of the viewing arc.
    """
    lam = _check_dir(direction)
    if not 0 < arc_sweep <= math.pi:
        raise VehicleValueError(f"arc_sweep must be in (0, pi] rad, got {arc_sweep!r}")
    if not straight > 0:
        raise VehicleValueError(f"straight must be > 0 m, got {straight!r}")
    b0 = axis_bearing - lam * 0.5 * arc_sweep
    view = ArcLeg(tuple(center), radius, direction, b0, arc_sweep)
    p1 = view.end_point()
    # exit tangent to the arc end
    crs = b0 + lam * arc_sweep + lam * 0.5 * math.pi
    p2 = (p1[0] + straight * math.sin(crs), p1[1] + straight * math.cos(crs))
    # turn-around: half circle, same sense, centre on the inside of the turn
    cb = crs + lam * 0.5 * math.pi
    c2 = (p2[0] + radius * math.sin(cb), p2[1] + radius * math.cos(cb))
    turn = ArcLeg(c2, radius, direction, cb + math.pi, math.pi)
    p3 = turn.end_point()
    # back towards the start of the viewing arc
    p0 = view.point_at(0.0)
    legs = [view, StraightLeg(p1, p2), turn, StraightLeg(p3, p0)]
    return LegPath(legs, loop=True)
