"""Building blocks shared by the scenario models (:mod:`sim.scenario`).

Every scenario model derives from :class:`SpecModel`: frozen, unknown keys refused (pydantic's
plain ``extra="forbid"``; the error formatting in :mod:`sim.scenario.problems` adds a "did you
mean"), non-finite numbers refused, and numbers, booleans and strings validated strictly
(``"5"`` is not a number, ``true`` is not an integer). Values are stored as the file writes them
(degrees where a key ends in ``_deg``); properties give SI radians.

Cross-field checks run after validation: each model's :meth:`SpecModel.issues` returns its
problems as :class:`Issue` (key path relative to the model), and
:func:`sim.scenario.checks.cross_field_problems` walks the validated scenario, collecting them
all with their full key paths (``vehicles[0].mission.target``).
"""

from __future__ import annotations

import difflib
import math
import re
from collections.abc import Sequence
from dataclasses import dataclass
from datetime import UTC, datetime
from typing import Annotated, Any, Literal

from pydantic import (
    AfterValidator,
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Field,
    Strict,
    StringConstraints,
    WithJsonSchema,
)
from pydantic_core import PydanticCustomError


class _Missing:
    """Type of :data:`MISSING` (one instance; pickles as the module constant)."""

    def __repr__(self) -> str:
        return "MISSING"

    def __reduce__(self) -> str:
        return "MISSING"


#: Stands for "no value" in an :class:`Issue` (a key that should have been given).
MISSING: Any = _Missing()


@dataclass(frozen=True)
class Issue:
    """One cross-field problem found by a model validator.

    Parameters
    ----------
    rel : tuple of str or int
        Key path of the offending value relative to the model that found it.
    value : Any
        The value received, or ``MISSING``.
    expected : str
        What was expected, phrased to follow "expected" or as a full sentence.
    """

    rel: tuple[str | int, ...]
    value: Any
    expected: str


def suggest(word: str, choices: Sequence[str]) -> str | None:
    """Return the closest of ``choices`` to ``word`` (difflib), or None when none is close."""
    close = difflib.get_close_matches(word, list(choices), n=1, cutoff=0.6)
    return close[0] if close else None


class SpecModel(BaseModel):
    """Base of every scenario model: frozen, strict, finite, unknown keys refused (plain
    ``extra="forbid"``; :mod:`sim.scenario.problems` adds the "did you mean")."""

    model_config = ConfigDict(
        extra="forbid",
        frozen=True,
        allow_inf_nan=False,
        use_attribute_docstrings=True,
        validate_default=True,
    )

    def issues(self) -> list[Issue]:
        """Cross-field problems of this table, key paths relative to it (none by default).

        Run after validation by :func:`sim.scenario.checks.cross_field_problems` on every table
        of a scenario; a model with relations between its keys overrides this.
        """
        return []


# ---------------------------------------------------------------------------- scalar types

Float = Annotated[float, Strict()]
PosFloat = Annotated[float, Strict(), Field(gt=0)]
NonNegFloat = Annotated[float, Strict(), Field(ge=0)]
Fraction = Annotated[float, Strict(), Field(ge=0, le=1)]
Int = Annotated[int, Strict()]
PosInt = Annotated[int, Strict(), Field(gt=0)]
NonNegInt = Annotated[int, Strict(), Field(ge=0)]
Bool = Annotated[bool, Strict()]
Str = Annotated[str, Strict(), StringConstraints(min_length=1, max_length=4096)]
#: Longest run name (a file-name component).
MAX_NAME = 64
#: A run name: it names the run directory, so a file-name slug (letters, digits, ``_ . -``,
#: starting with a letter or digit: no ``/``, no ``..``, no hidden names).
Slug = Annotated[
    str, Strict(), StringConstraints(pattern=r"^[A-Za-z0-9][A-Za-z0-9_.\-]*$", max_length=MAX_NAME)
]


def slugify(text: str) -> str:
    """A :data:`Slug` made of ``text`` (a file stem): other characters become ``-``."""
    slug = re.sub(r"[^A-Za-z0-9_.\-]+", "-", text).lstrip("-_.")[:MAX_NAME]
    return slug or "scenario"


#: Object / vehicle identifier: a letter, then letters, digits, ``_ . -``.
Id = Annotated[
    str, Strict(), StringConstraints(pattern=r"^[A-Za-z][A-Za-z0-9_.\-]*$", max_length=64)
]
Direction = Literal["cw", "ccw"]
Side = Literal["left", "right"]

#: Largest east / north / up distance (m) from the origin of anything in a scenario.
MAX_COORD_M = 50_000.0
#: Largest distance (m) of a camera from its vehicle's reference point.
MAX_LEVER_ARM_M = 10.0

#: ENU coordinate (m), within +-MAX_COORD_M of the origin.
Coord = Annotated[float, Strict(), Field(ge=-MAX_COORD_M, le=MAX_COORD_M)]
#: An angle in degrees (headings, yaws, azimuths), within one turn either way.
AngleDeg = Annotated[float, Strict(), Field(ge=-360.0, le=360.0)]
#: A lever-arm component (m).
LeverComponent = Annotated[float, Strict(), Field(ge=-MAX_LEVER_ARM_M, le=MAX_LEVER_ARM_M)]
#: A seed word: 0 to 2^32 - 1.
Seed = Annotated[int, Strict(), Field(ge=0, le=2**32 - 1)]

#: Physical bounds of the vehicles' quantities (in the JSON Schema too).
MAX_RADIUS_M = 20_000.0
MAX_ALTITUDE_M = 10_000.0
MAX_AIRSPEED = 150.0
MAX_GROUND_SPEED = 40.0
MAX_LAPS = 10_000

Radius = Annotated[float, Strict(), Field(gt=0.0, le=MAX_RADIUS_M)]
Altitude = Annotated[float, Strict(), Field(gt=0.0, le=MAX_ALTITUDE_M)]
Airspeed = Annotated[float, Strict(), Field(gt=0.0, le=MAX_AIRSPEED)]
GroundSpeed = Annotated[float, Strict(), Field(gt=0.0, le=MAX_GROUND_SPEED)]
Laps = Annotated[float, Strict(), Field(gt=0.0, le=MAX_LAPS)]

Vec2 = tuple[Coord, Coord]
Vec3 = tuple[Coord, Coord, Coord]
LeverArm = tuple[LeverComponent, LeverComponent, LeverComponent]


def _pad_z(value: Any) -> Any:
    """Accept ``[x, y]`` for a point on the ground: append ``z = 0``."""
    if isinstance(value, list | tuple) and len(value) == 2:
        return (*value, 0.0)
    return value


#: ENU point in metres: ``[x, y, z]``, or ``[x, y]`` meaning ``z = 0`` (on the ground).
Point3 = Annotated[
    Vec3,
    BeforeValidator(_pad_z),
    WithJsonSchema(
        {
            "type": "array",
            "items": {"type": "number", "minimum": -MAX_COORD_M, "maximum": MAX_COORD_M},
            "minItems": 2,
            "maxItems": 3,
            "description": "ENU point [x, y, z] in m; [x, y] means z = 0",
        }
    ),
]


def _epoch_before(value: Any) -> Any:
    if isinstance(value, datetime | str):
        return value
    raise PydanticCustomError(
        "epoch_type",
        "expected an ISO 8601 UTC date-time such as 2006-03-15T01:00:00Z",
        {},
    )


def _epoch_after(value: datetime) -> datetime:
    if value.tzinfo is None or value.utcoffset() is None:
        raise PydanticCustomError(
            "epoch_naive",
            "expected a date-time with a UTC offset (e.g. ...T01:00:00Z), not a local time",
            {},
        )
    return value.astimezone(UTC)


#: UTC epoch: a TOML date-time or an ISO 8601 string, with an offset; stored in UTC.
Epoch = Annotated[datetime, BeforeValidator(_epoch_before), AfterValidator(_epoch_after)]


def deg2rad(value: float) -> float:
    """Degrees to radians (a plain float)."""
    return math.radians(value)


def compass_to_enu_yaw(heading_deg: float) -> float:
    """Compass heading (deg, clockwise from north) to ENU yaw (rad, counter-clockwise from east)."""
    return math.atan2(math.cos(math.radians(heading_deg)), math.sin(math.radians(heading_deg)))
