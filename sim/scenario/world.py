"""Scenario models of the world: the field's size, its objects and the clutter generator.

Frames: positions are ENU metres at the scenario origin; an object's ``yaw_deg`` turns its own
x axis counter-clockwise from east (about ENU up), so the object frame of DESIGN.md is the ENU
frame rotated by ``yaw_rad`` and moved to the object's position.
"""

from __future__ import annotations

import math
from typing import Annotated, Literal, get_args

from pydantic import Field, Strict

from sensors.segment import default_rules
from sim.scenario.base import (
    MAX_COORD_M,
    AngleDeg,
    Id,
    Issue,
    Point3,
    Seed,
    SpecModel,
    Vec2,
)

ObjectKindName = Literal[
    "square", "cylinder", "vehicle", "tree", "shed", "tank", "fence", "road", "dam"
]
#: Every object kind, in documentation order.
OBJECT_KINDS: tuple[str, ...] = get_args(ObjectKindName)
#: Kinds profiled by default when ``fusion.objects`` is not given: the kinds the camera's
#: segmentation detects (``sensors.segment.default_rules``).
PROFILED_KINDS: tuple[str, ...] = tuple(r.kind for r in default_rules())
#: Default dimensions (m) of each kind; ``size`` may override only the keys listed for its kind.
DEFAULT_SIZES: dict[str, dict[str, float]] = {
    "square": {"side": 1.0},
    "cylinder": {"diameter": 1.5, "height": 2.5},
    "vehicle": {"length": 5.0, "width": 1.9, "height": 1.8},
    "tree": {"diameter": 6.0, "height": 8.0},
    "shed": {"length": 12.0, "width": 8.0, "height": 4.0},
    "tank": {"diameter": 4.0, "height": 3.0},
    "fence": {"length": 100.0, "height": 1.2},
    "road": {"length": 200.0, "width": 6.0},
    "dam": {"length": 40.0, "width": 25.0},
}
#: Prefix of the ids the clutter generator gives its objects; refused for declared objects.
CLUTTER_ID_PREFIX = "clutter_"
#: Largest horizontal dimension and height of an object (m), most clutter objects of one kind.
MAX_DIMENSION_M = 2000.0
MAX_HEIGHT_M = 100.0
MAX_CLUTTER_COUNT = 500
Dimension = Annotated[float, Strict(), Field(gt=0.0, le=MAX_DIMENSION_M)]
Height = Annotated[float, Strict(), Field(gt=0.0, le=MAX_HEIGHT_M)]
Count = Annotated[int, Strict(), Field(ge=0, le=MAX_CLUTTER_COUNT)]
Extent = Annotated[float, Strict(), Field(gt=0.0, le=2 * MAX_COORD_M)]


class Size(SpecModel):
    """Dimension overrides (m); which keys apply depends on the object's kind."""

    side: Dimension | None = None
    """Side of a square."""
    length: Dimension | None = None
    """Length along the object's x axis (vehicle, shed, fence, road, dam)."""
    width: Dimension | None = None
    """Width along the object's y axis (vehicle, shed, road, dam)."""
    height: Height | None = None
    """Height (cylinder, vehicle, tree, shed, tank, fence)."""
    diameter: Dimension | None = None
    """Diameter (cylinder, tree crown, tank)."""

    def given(self) -> dict[str, float]:
        """The keys the file set, as a dict."""
        return {k: v for k, v in self.model_dump().items() if v is not None}


class ObjectSpec(SpecModel):
    """One declared object of the field."""

    kind: ObjectKindName
    """Object kind."""
    id: Id
    """Unique identifier (shared namespace with vehicle ids)."""
    position: Point3 = (0.0, 0.0, 0.0)
    """ENU position of the object's base centre (m); ``[x, y]`` means on the ground. With
    ``relative_to`` it is an offset from that object's position."""
    relative_to: Id | None = None
    """Id of another object whose position ``position`` is an offset from."""
    yaw_deg: AngleDeg = 0.0
    """Rotation of the object's x axis, counter-clockwise from east (deg)."""
    size: Size = Field(default_factory=Size)
    """Dimension overrides; defaults per kind in ``DEFAULT_SIZES``."""

    def issues(self) -> list[Issue]:
        """Cross-field problems of this table (key paths relative to it)."""
        issues = []
        allowed = DEFAULT_SIZES[self.kind]
        for key, value in self.size.given().items():
            if key not in allowed:
                issues.append(
                    Issue(
                        ("size", key),
                        value,
                        f"a dimension of a '{self.kind}', one of {sorted(allowed)}",
                    )
                )
        if self.id.startswith(CLUTTER_ID_PREFIX):
            issues.append(
                Issue(
                    ("id",),
                    self.id,
                    f"an id not starting '{CLUTTER_ID_PREFIX}' (reserved for clutter)",
                )
            )
        if self.relative_to == self.id:
            issues.append(
                Issue(("relative_to",), self.relative_to, "another object's id, not its own")
            )
        return issues

    @property
    def yaw_rad(self) -> float:
        """Yaw in radians (counter-clockwise from east)."""
        return math.radians(self.yaw_deg)

    @property
    def dims(self) -> dict[str, float]:
        """Every dimension of the object (m): the kind's defaults with the overrides applied."""
        return {**DEFAULT_SIZES[self.kind], **self.size.given()}

    @property
    def footprint_radius(self) -> float:
        """Radius (m) of a circle around the base centre that holds the object's footprint."""
        d = self.dims
        if "side" in d:
            return d["side"] / math.sqrt(2.0)
        if "length" in d:
            return 0.5 * math.hypot(d["length"], d.get("width", 0.0))
        return 0.5 * d["diameter"]


class ClutterCounts(SpecModel):
    """How many objects of each kind the clutter generator places."""

    square: Count = 0
    cylinder: Count = 0
    vehicle: Count = 0
    tree: Count = 0
    shed: Count = 0
    tank: Count = 0
    fence: Count = 0
    road: Count = 0
    dam: Count = 0

    @property
    def total(self) -> int:
        """Total number of clutter objects."""
        return sum(self.model_dump().values())


class Clutter(SpecModel):
    """Random clutter: counts per kind, placed uniformly in an area with a minimum spacing.

    The generator (``sim.world.build_field``) draws from
    ``numpy.random.default_rng([scenario.seed, seed_offset])`` and names its objects
    ``clutter_<kind>_<n>``.
    """

    counts: ClutterCounts = Field(default_factory=ClutterCounts)
    """Number of objects per kind (default none)."""
    x_range: Vec2 | None = None
    """East extent ``[min, max]`` (m) of the area; None: the whole world."""
    y_range: Vec2 | None = None
    """North extent ``[min, max]`` (m) of the area; None: the whole world."""
    min_spacing: float = Field(default=15.0, strict=True, ge=0.0, le=1000.0)
    """Minimum gap (m) between the footprint circles of a clutter object and any other."""
    keep_clear: float = Field(default=40.0, strict=True, ge=0.0, le=MAX_COORD_M)
    """No clutter centre within this distance (m) of a declared square, cylinder or vehicle."""
    size_jitter: float = Field(default=0.2, strict=True, ge=0.0, lt=1.0)
    """Relative random variation of each clutter object's dimensions."""
    seed_offset: Seed = 1
    """Added to the scenario seed (as a second seed word) for the clutter generator."""

    def issues(self) -> list[Issue]:
        """Cross-field problems of this table (key paths relative to it)."""
        issues = []
        for key in ("x_range", "y_range"):
            rng = getattr(self, key)
            if rng is not None and not rng[0] < rng[1]:
                issues.append(Issue((key,), list(rng), "[min, max] with min < max"))
        return issues


class World(SpecModel):
    """The field: a flat square area centred on the origin, its objects and clutter."""

    size: tuple[Extent, Extent] = (1000.0, 1000.0)
    """East and north extent (m) of the field, centred on the origin (at most 2 MAX_COORD_M)."""
    objects: tuple[ObjectSpec, ...] = ()
    """Declared objects."""
    clutter: Clutter = Field(default_factory=Clutter)
    """Clutter generator (default: no clutter)."""

    @property
    def half_extent(self) -> tuple[float, float]:
        """Half the east and north extents (m)."""
        return 0.5 * self.size[0], 0.5 * self.size[1]

    def object(self, object_id: str) -> ObjectSpec:
        """The declared object with this id.

        Raises
        ------
        KeyError
            No object has that id.
        """
        for obj in self.objects:
            if obj.id == object_id:
                return obj
        raise KeyError(
            f"no world object with id {object_id!r}; have {[o.id for o in self.objects]}"
        )

    def positions(self) -> dict[str, tuple[float, float, float]]:
        """ENU position (m) of every declared object, ``relative_to`` resolved.

        An unresolvable reference (unknown id or a cycle) is left out; validation refuses such
        a world, so a validated world resolves completely.
        """
        by_id = {o.id: o for o in self.objects}
        out: dict[str, tuple[float, float, float]] = {}

        def resolve(oid: str, seen: tuple[str, ...]) -> tuple[float, float, float] | None:
            if oid in out:
                return out[oid]
            obj = by_id.get(oid)
            if obj is None or oid in seen:
                return None
            if obj.relative_to is None:
                pos = obj.position
            else:
                base = resolve(obj.relative_to, (*seen, oid))
                if base is None:
                    return None
                pos = (
                    base[0] + obj.position[0],
                    base[1] + obj.position[1],
                    base[2] + obj.position[2],
                )
            out[oid] = (float(pos[0]), float(pos[1]), float(pos[2]))
            return out[oid]

        for obj in self.objects:
            resolve(obj.id, ())
        return {o.id: out[o.id] for o in self.objects if o.id in out}

    def issues(self) -> list[Issue]:
        """Cross-field problems of this table (key paths relative to it)."""
        issues: list[Issue] = []
        seen: dict[str, int] = {}
        for i, obj in enumerate(self.objects):
            if obj.id in seen:
                issues.append(
                    Issue(
                        ("objects", i, "id"),
                        obj.id,
                        f"a unique id; objects[{seen[obj.id]}] has it too",
                    )
                )
            else:
                seen[obj.id] = i
        ids = [o.id for o in self.objects]
        for i, obj in enumerate(self.objects):
            if (
                obj.relative_to is not None
                and obj.relative_to != obj.id
                and obj.relative_to not in seen
            ):
                issues.append(
                    Issue(
                        ("objects", i, "relative_to"),
                        obj.relative_to,
                        f"the id of a world object, one of {ids}",
                    )
                )
        positions = self.positions()
        hx, hy = self.half_extent
        for i, obj in enumerate(self.objects):
            pos = positions.get(obj.id)
            if pos is None:
                if obj.relative_to in seen:
                    issues.append(
                        Issue(
                            ("objects", i, "relative_to"),
                            obj.relative_to,
                            "no cycle of relative_to references",
                        )
                    )
                continue
            if not (-hx <= pos[0] <= hx and -hy <= pos[1] <= hy):
                issues.append(
                    Issue(
                        ("objects", i, "position"),
                        list(obj.position),
                        f"a position inside the world (x in [{-hx:g}, {hx:g}], "
                        f"y in [{-hy:g}, {hy:g}] m, world.size = {list(self.size)}); resolved: "
                        f"[{pos[0]:g}, {pos[1]:g}, {pos[2]:g}]",
                    )
                )
        for key, half in (("x_range", hx), ("y_range", hy)):
            rng = getattr(self.clutter, key)
            if rng is not None and (rng[0] < -half or rng[1] > half):
                issues.append(
                    Issue(
                        ("clutter", key),
                        list(rng),
                        f"a range inside the world, within [{-half:g}, {half:g}] m",
                    )
                )
        return issues
