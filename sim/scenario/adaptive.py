"""Scenario models of the information-driven missions: ``adaptive`` and ``sweep``.

``adaptive`` (UAV or UGV): at each decision point (the end of the chosen lap, or every
``decide_every_s``) the vehicle chooses its next orbit among the candidates of
:mod:`vehicles.candidates` -- every profiled object (or ``targets``) as the centre, every radius
of ``radii`` (and so the matched height and elevation band), both senses -- by the expected
information gain per second of its own node's fused profiles (:mod:`fusion.planning`).  With
``coordinate`` it broadcasts its choice over the network model and counts the announced
choices of the others as pseudo-information.

``sweep`` (UAV): the pre-planned baseline -- matched orbits about one centre at stepped radii
(so stepped altitudes and elevations), ``laps_each`` laps each, in order, repeated.
"""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import Field, Strict

from sim.scenario.base import Airspeed, Bool, Id, Issue, Laps, Radius, SpecModel, Vec2

#: Re-planning interval (s): at most an hour.
DecideEvery = Annotated[float, Strict(), Field(gt=0.0, le=3600.0)]
#: Planning prior sigma, relative to the nominal area.
PriorSigmaRel = Annotated[float, Strict(), Field(gt=0.0, le=100.0)]
#: Climb / descent rate (m/s).
ClimbRate = Annotated[float, Strict(), Field(gt=0.0, le=50.0)]


def _distinct(values, key: str) -> list[Issue]:
    issues = []
    seen = set()
    for i, v in enumerate(values or ()):
        if v in seen:
            issues.append(Issue((key, i), v, "each value listed once"))
        seen.add(v)
    return issues


class AdaptiveMission(SpecModel):
    """Choose the next orbit at each decision point by expected information gain per second."""

    kind: Literal["adaptive"]
    """Mission kind."""
    targets: tuple[Id, ...] | None = None
    """Candidate orbit centres (object ids); None: every profiled object."""
    radii: tuple[Radius, ...] | None = Field(default=None, min_length=1)
    """Candidate ground radii (m); None: 12 radii from the smallest matched orbit to 4x it
    (UAV), or 8 ... 30 m (UGV)."""
    speed: Airspeed | None = None
    """Airspeed (UAV) or ground speed (UGV), m/s; None: 30 (UAV), 3 (UGV)."""
    decide_every_s: DecideEvery | None = None
    """Re-plan every this many seconds; None: at the end of each chosen lap."""
    coordinate: Bool = True
    """Broadcast the chosen orbit and count the others' announced orbits as pseudo-information."""
    prior_sigma_rel: PriorSigmaRel = 1.0
    """Weak planning prior sigma per node, relative to the object's nominal mean area."""
    climb_rate: ClimbRate = 3.0
    """Climb / descent rate assumed for the transit cost (m/s)."""

    def issues(self) -> list[Issue]:
        """Cross-field problems of this table (key paths relative to it)."""
        return _distinct(self.targets, "targets") + _distinct(self.radii, "radii")


class SweepMission(SpecModel):
    """Pre-planned matched orbits about one centre at stepped radii (and altitudes)."""

    kind: Literal["sweep"]
    """Mission kind."""
    target: Id | None = None
    """Id of the world object at the centre; or give ``center``."""
    center: Vec2 | None = None
    """ENU centre ``[x, y]`` (m); with neither: the origin."""
    radii: tuple[Radius, ...] = Field(min_length=1)
    """Ground radii (m) flown in order; the planner matches each one's altitude."""
    laps_each: Laps = 1.0
    """Laps flown on each radius."""
    speed: Airspeed = 30.0
    """Airspeed (m/s)."""
    direction: Literal["cw", "ccw"] = "cw"
    """Turn direction seen from above."""

    def issues(self) -> list[Issue]:
        """Cross-field problems of this table (key paths relative to it)."""
        issues = _distinct(self.radii, "radii")
        if self.target is not None and self.center is not None:
            issues.append(Issue(("center",), list(self.center),
                                "either 'target' or 'center', not both"))
        return issues
