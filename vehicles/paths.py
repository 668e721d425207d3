"""Ground paths the vehicles follow: a circle about a point, and chains of straight and arc legs.

All coordinates are local ENU metres (east, north). Courses are measured from north clockwise
(rad), like aircraft headings. ``direction`` is ``"cw"`` or ``"ccw"`` seen from above.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

from vehicles.errors import VehicleValueError

_TWO_PI = 2.0 * math.pi


def _check_dir(direction: str) -> float:
    if direction == "cw":
        return 1.0
    if direction == "ccw":
        return -1.0
    raise VehicleValueError(f"direction must be 'cw' or 'ccw', got {direction!r}")


def _check_profile(kind: str, altitude: float | None, speed: float | None) -> None:
    if altitude is not None and not math.isfinite(altitude):
        raise VehicleValueError(f"{kind} altitude must be finite (m) or None, got {altitude!r}")
    if speed is not None and not (math.isfinite(speed) and speed >= 0):
        raise VehicleValueError(f"{kind} speed must be >= 0 m/s or None, got {speed!r}")


@dataclass(frozen=True)
class StraightLeg:
    """Straight leg from ``start`` to ``end`` (ENU east, north; m).

    ``start = None`` starts the leg where the vehicle is when it begins it (where the previous
    leg ended); :class:`LegPath` fills it in then. ``altitude`` (ENU z, m) and ``speed`` (m/s)
    are the values to fly on this leg; None: the guidance's defaults.
    """

    start: tuple[float, float] | None
    end: tuple[float, float]
    altitude: float | None = None
    speed: float | None = None

    def __post_init__(self) -> None:
        _check_profile("StraightLeg", self.altitude, self.speed)
        if self.start is not None and math.dist(self.start, self.end) < 1e-6:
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
    from the centre, or None: the arc starts where the vehicle joins the circle (see
    :class:`LegPath`); ``sweep`` (rad, > 0) the angle flown; ``direction`` ``"cw"`` or
    ``"ccw"``. ``sweep = inf`` makes a full, endless circle. ``altitude`` (ENU z, m) and
    ``speed`` (m/s) are the values to fly on this leg; None: the guidance's defaults.
    """

    center: tuple[float, float]
    radius: float
    direction: str = "cw"
    start_bearing: float | None = 0.0
    sweep: float = math.inf
    altitude: float | None = None
    speed: float | None = None

    def __post_init__(self) -> None:
        _check_dir(self.direction)
        _check_profile("ArcLeg", self.altitude, self.speed)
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


#: A vehicle has joined an arc whose start is "where it joins" (``start_bearing = None``) once it
#: is within ``JOIN_FRACTION`` of the radius of the circle (at least ``JOIN_MIN_M``) with its
#: course within ``JOIN_COURSE`` of the circle's.
JOIN_FRACTION = 0.1
JOIN_MIN_M = 1.0
JOIN_COURSE = math.radians(45.0)


def _wrap(a: float) -> float:
    return (a + math.pi) % _TWO_PI - math.pi


class LegPath:
    """A chain of legs flown in order, then again (``cycles`` times, or for ever).

    A ``LegPath`` holds the progress along it (``index`` of the current leg, ``passes``
    completed, ``done``), so each vehicle needs its own instance. A leg whose start is left
    open is completed when the vehicle begins it: a :class:`StraightLeg` with ``start = None``
    starts where the vehicle is (where the previous leg ended); an :class:`ArcLeg` with
    ``start_bearing = None`` starts where the vehicle joins its circle (within
    ``JOIN_FRACTION`` of the radius, course within ``JOIN_COURSE`` of the circle's), so its
    whole ``sweep`` is flown on the circle; before that its progress is 0.

    Parameters
    ----------
    legs : sequence of StraightLeg or ArcLeg
    loop : bool
        Start again at the first leg after the last (otherwise one pass).
    cycles : int, optional
        Number of passes through the legs (``loop`` must be True); None: for ever when
        ``loop``, else one.
    final : StraightLeg or ArcLeg, optional
        Flown after the last pass (e.g. a loiter circle); None: hold the last leg (keep
        following it).
    """

    def __init__(self, legs, loop: bool = True, cycles: int | None = None,
                 final: StraightLeg | ArcLeg | None = None) -> None:
        legs = list(legs)
        if not legs:
            raise VehicleValueError("LegPath needs at least one leg, got none")
        for i, leg in enumerate(legs):
            if not isinstance(leg, StraightLeg | ArcLeg):
                raise VehicleValueError(
                    f"LegPath legs[{i}] must be a StraightLeg or ArcLeg, got {type(leg).__name__}"
                )
        if cycles is not None and not (isinstance(cycles, int) and not isinstance(cycles, bool)
                                       and cycles >= 1 and loop):
            raise VehicleValueError(f"LegPath cycles must be an int >= 1 (with loop = True) or "
                                    f"None, got {cycles!r} (loop = {loop!r})")
        if final is not None and not isinstance(final, StraightLeg | ArcLeg):
            raise VehicleValueError(
                f"LegPath final must be a StraightLeg, an ArcLeg or None, got "
                f"{type(final).__name__}")
        self.legs = tuple(legs)
        self.loop = bool(loop)
        self.cycles = cycles if loop else 1
        self.final = final
        self.index = 0
        self.passes = 0
        self.done = False
        self._leg: StraightLeg | ArcLeg | None = None  # the current leg as flown
        self._last: StraightLeg | ArcLeg | None = None  # the leg of the last update
        self._arc_s: float | None = None  # progress (m) on the current arc, unwrapped

    def _template(self) -> StraightLeg | ArcLeg:
        """The current leg as written (``final`` once done)."""
        if self.done and self.final is not None:
            return self.final
        return self.legs[self.index]

    @staticmethod
    def _begin(leg: StraightLeg | ArcLeg, e: float, n: float) -> StraightLeg | ArcLeg:
        """``leg`` with an open start filled in from the point ``(e, n)``."""
        if isinstance(leg, StraightLeg):
            if leg.start is not None:
                return leg
            if math.dist((e, n), leg.end) < 1e-6:  # already there: a 1 mm leg, done at once
                return replace(leg, start=(leg.end[0], leg.end[1] - 1e-3))
            return replace(leg, start=(e, n))
        if leg.start_bearing is not None:
            return leg
        return replace(leg, start_bearing=math.atan2(e - leg.center[0], n - leg.center[1]))

    def _current(self, e: float, n: float, course: float | None) -> StraightLeg | ArcLeg:
        if self._leg is not None:
            return self._leg
        tmpl = self._template()
        leg = self._begin(tmpl, e, n)
        if isinstance(tmpl, ArcLeg) and tmpl.start_bearing is None:
            d = math.hypot(e - tmpl.center[0], n - tmpl.center[1])
            near = abs(d - tmpl.radius) <= max(JOIN_FRACTION * tmpl.radius, JOIN_MIN_M)
            if not near or (course is not None and abs(_wrap(
                    course - leg.start_bearing - tmpl.sign * 0.5 * math.pi)) > JOIN_COURSE):
                return leg  # not joined yet: progress 0 from where it is
        self._leg = leg
        return leg

    def _advance(self) -> None:
        if self.index + 1 < len(self.legs):
            self.index += 1
        else:
            self.passes += 1
            if self.loop and (self.cycles is None or self.passes < self.cycles):
                self.index = 0
            else:
                self.done = True
                if self.final is None:
                    return  # hold the last leg as flown
        self._leg = None
        self._arc_s = None

    def update(self, e: float, n: float,
               course: float | None = None) -> tuple[float, float, float, object]:
        """Move to the next leg once the current one is completed (at most one leg per call,
        since a vehicle moves continuously); return ``(s, cross_track, course, leg)`` with the
        leg as flown (its open start filled in). ``course`` (rad from north, the vehicle's
        course over the ground), when given, is required to agree with a circle for the
        vehicle to join it."""
        leg = self._current(e, n, course)
        s, xt, crs, _k = leg.project(e, n)
        s = self._unwrap(leg, s)
        if s >= leg.length and not self.done:
            self._advance()
            leg = self._current(e, n, course)
            s, xt, crs, _k = leg.project(e, n)
            s = self._unwrap(leg, s)
        self._last = leg
        return s, xt, crs, leg

    def _unwrap(self, leg: StraightLeg | ArcLeg, s: float) -> float:
        """Progress on a finite arc counted continuously from the first projection (an arc
        may sweep more than one turn); anything else as projected."""
        if not isinstance(leg, ArcLeg) or not math.isfinite(leg.sweep) or self._leg is None:
            return s
        if self._arc_s is None:
            self._arc_s = s
        else:
            self._arc_s += _wrap((s - self._arc_s) / leg.radius) * leg.radius
        return self._arc_s

    def upcoming(self):
        """The legs (as written) after the current one, in the order they will be flown; ends
        with ``final`` (an endless path ends never: the iterator is infinite)."""
        if self.done:
            return
        i, passes = self.index, self.passes
        while True:
            if i + 1 < len(self.legs):
                i += 1
            else:
                passes += 1
                if self.loop and (self.cycles is None or passes < self.cycles):
                    i = 0
                else:
                    if self.final is not None:
                        yield self.final
                    return
            yield self.legs[i]

    def next_leg(self) -> StraightLeg | ArcLeg | None:
        """The leg (as written) flown after the current one; None when there is none."""
        return next(self.upcoming(), None)

    def lookahead(self, s: float, distance: float) -> tuple[float, float]:
        """Point ``distance`` m further along the path from progress ``s`` on the current leg
        (after ``update``); open starts of later legs are taken from the end of the leg before."""
        leg = self._last if self._last is not None else self._begin(self._template(), 0.0, 0.0)
        s2 = s + distance
        later = self.upcoming()
        for _ in range(len(self.legs) + 2):
            if s2 <= leg.length:
                break
            nxt = next(later, None)
            if nxt is None:
                break  # hold the last leg: extend it
            s2 -= leg.length
            leg = self._begin(nxt, *leg.point_at(leg.length))
        return leg.point_at(max(s2, 0.0))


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
