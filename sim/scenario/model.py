"""The :class:`Scenario` model: the top level of a scenario file, with its lookups."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from datetime import UTC, datetime
from pathlib import Path
from typing import Any, Literal

from pydantic import Field, PrivateAttr

from fusion.ddf import Topology
from fusion.ddf.errors import TopologyError
from sim.scenario.adaptive import AdaptiveMission
from sim.scenario.base import (
    Epoch,
    Issue,
    Seed,
    Slug,
    SpecModel,
    suggest,
)
from sim.scenario.settings import Environment, Fusion, Network, Outputs, ResolvedLink
from sim.scenario.vehicles import ArcLeg, ArcsMission, Uav, Ugv, Vehicle
from sim.scenario.world import CLUTTER_ID_PREFIX, PROFILED_KINDS, ObjectSpec, World

#: Version of the scenario format described by this module.
FORMAT_VERSION = 1
#: Longest simulated duration (s).
MAX_DURATION_S = 86_400.0
#: The paper's field trial, run by ``angprof run`` with no argument.
DEFAULT_SCENARIO = "scenarios/paper_field.toml"


class Origin(SpecModel):
    """Geodetic origin of the local ENU frame (WGS-84)."""

    lat: float = Field(default=-34.70, strict=True, ge=-90.0, le=90.0)
    """Latitude (deg, north positive)."""
    lon: float = Field(default=150.00, strict=True, ge=-180.0, le=180.0)
    """Longitude (deg, east positive)."""
    alt: float = Field(default=600.0, strict=True, ge=-500.0, le=9000.0)
    """Height above the WGS-84 ellipsoid (m) of the ground at the origin."""

    @property
    def lat_rad(self) -> float:
        """Latitude in radians."""
        return math.radians(self.lat)

    @property
    def lon_rad(self) -> float:
        """Longitude in radians."""
        return math.radians(self.lon)


class Scenario(SpecModel):
    """One simulation run: where, when, what is in the field, who flies, how they fuse."""

    name: Slug = "scenario"
    """Name of the scenario and of its default run directory: letters, digits, ``_ . -``, at
    most 64 (the loader uses the file's stem, made a slug, when it is left out)."""
    description: str = Field(default="", strict=True, max_length=65536)
    """Free text."""
    origin: Origin = Field(default_factory=Origin)
    """Geodetic origin of the ENU frame."""
    epoch: Epoch = datetime(2006, 3, 15, 1, 0, 0, tzinfo=UTC)
    """UTC date-time of simulation time 0 (ISO 8601 with an offset, or a TOML date-time)."""
    duration: float = Field(default=60.0, strict=True, gt=0.0, le=MAX_DURATION_S)
    """Simulated duration (s), at most a day."""
    seed: Seed = 0
    """Seed of every random generator of the run."""
    world: World = Field(default_factory=World)
    """The field and its objects."""
    vehicles: tuple[Vehicle, ...] = Field(min_length=1)
    """The vehicles (``[[vehicles]]`` tables with ``type = "uav"`` or ``"ugv"``)."""
    environment: Environment = Field(default_factory=Environment)
    """Wind, turbulence, sun."""
    fusion: Fusion = Field(default_factory=Fusion)
    """Angular-profile estimation."""
    network: Network = Field(default_factory=Network)
    """DDF network between the vehicles."""
    outputs: Outputs = Field(default_factory=Outputs)
    sensing: Literal["windows", "full_frame", "analytic"] = "windows"
    """What each camera chain processes of a frame: ``windows`` (render, ISP and segmentation in
    windows around the known objects; the default), ``full_frame`` (whole frames: what sees
    unexpected blobs outside every window) or ``analytic`` (no pixels: areas drawn from the
    observation model around the true projected area, for large sweeps)."""
    """What the run writes."""

    _source: Path | None = PrivateAttr(default=None)

    def __eq__(self, other: object) -> bool:
        """Equal when every value is equal; where the scenario was loaded from does not count."""
        if type(other) is not type(self):
            return NotImplemented
        return self.__dict__ == other.__dict__

    def __hash__(self) -> int:
        return hash(tuple(self.__dict__.values()))

    # ------------------------------------------------------------------ lookups

    @property
    def source(self) -> Path | None:
        """The file the scenario was loaded from, if any."""
        return self._source

    def resolve_path(self, relative: str) -> Path:
        """A path from the file (e.g. a calibration file), relative to the scenario's folder."""
        path = Path(relative)
        if path.is_absolute() or self._source is None:
            return path
        return self._source.parent / path

    @property
    def uavs(self) -> tuple[Uav, ...]:
        """The UAVs, in file order."""
        return tuple(v for v in self.vehicles if isinstance(v, Uav))

    @property
    def ugvs(self) -> tuple[Ugv, ...]:
        """The UGVs, in file order."""
        return tuple(v for v in self.vehicles if isinstance(v, Ugv))

    @property
    def vehicle_ids(self) -> tuple[str, ...]:
        """Vehicle ids in file order."""
        return tuple(v.id for v in self.vehicles)

    def vehicle(self, vehicle_id: str) -> Uav | Ugv:
        """The vehicle with this id (KeyError if none)."""
        for v in self.vehicles:
            if v.id == vehicle_id:
                return v
        raise KeyError(f"no vehicle with id {vehicle_id!r}; have {list(self.vehicle_ids)}")

    def object(self, object_id: str) -> ObjectSpec:
        """The declared world object with this id (KeyError if none)."""
        return self.world.object(object_id)

    def object_positions(self) -> dict[str, tuple[float, float, float]]:
        """ENU position (m) of every declared object, ``relative_to`` resolved."""
        return self.world.positions()

    def center_of(self, item: Any) -> tuple[float, float]:
        """ENU ground point ``(x, y)`` (m) of a mission or leg's ``target`` / ``center``.

        Parameters
        ----------
        item : mission or ArcLeg
            Anything with ``target`` and ``center``; neither set means the origin.
        """
        if item.target is not None:
            x, y, _ = self.object_positions()[item.target]
            return (x, y)
        if item.center is not None:
            return (float(item.center[0]), float(item.center[1]))
        return (0.0, 0.0)

    def profiled_object_ids(self) -> tuple[str, ...]:
        """Objects to profile: ``fusion.objects``, or every square, cylinder and vehicle."""
        if self.fusion.objects is not None:
            return self.fusion.objects
        return tuple(o.id for o in self.world.objects if o.kind in PROFILED_KINDS)

    def network_links(self) -> tuple[ResolvedLink, ...]:
        """Every DDF link with all values filled in (the default: a chain in vehicle order)."""
        net = self.network
        if net.links is None:
            ids = self.vehicle_ids
            pairs = [(ids[i], ids[i + 1], "channel", None, None, None) for i in range(len(ids) - 1)]
        else:
            pairs = [(*ln.between, ln.kind, ln.latency_s, ln.jitter_s, ln.loss) for ln in net.links]
        return tuple(
            ResolvedLink(
                a=a,
                b=b,
                kind=kind,
                latency_s=net.latency_s if lat is None else lat,
                jitter_s=net.jitter_s if jit is None else jit,
                loss=net.loss if loss is None else loss,
                period_s=net.period_s,
            )
            for a, b, kind, lat, jit, loss in pairs
        )

    @property
    def epoch_usec(self) -> int:
        """The epoch as microseconds since 1970-01-01 UTC (MAVLink ``time_usec`` at t = 0)."""
        delta = self.epoch - datetime(1970, 1, 1, tzinfo=UTC)
        return (delta.days * 86400 + delta.seconds) * 1_000_000 + delta.microseconds

    @property
    def clutter_seed(self) -> list[int]:
        """Seed words of the clutter generator: ``[seed, world.clutter.seed_offset]``."""
        return [self.seed, self.world.clutter.seed_offset]

    def to_dict(self) -> dict[str, Any]:
        """Every value, defaults included, as JSON-compatible data (the resolved scenario)."""
        return self.model_dump(mode="json")

    def replaced(self, **updates: Any) -> Scenario:
        """A copy with some values changed and validated again.

        Nested tables are merged: ``replaced(seed=3, outputs={"frames_every": 0})`` keeps every
        other output setting. Raises :class:`ScenarioValidationError` on a bad value.
        """
        from sim.scenario.loading import validate_scenario

        data = _merge(self.to_dict(), updates)
        out = validate_scenario(data, source="<overrides>")
        out._source = self._source
        return out

    # ------------------------------------------------------------------ validation

    def issues(self) -> list[Issue]:
        """Cross-field problems of this table (key paths relative to it)."""
        issues: list[Issue] = []
        object_ids = [o.id for o in self.world.objects]
        first: dict[str, int] = {}
        for i, v in enumerate(self.vehicles):
            if v.id in first:
                issues.append(
                    Issue(
                        ("vehicles", i, "id"),
                        v.id,
                        f"a unique id; vehicles[{first[v.id]}] has it too",
                    )
                )
            elif v.id.startswith(CLUTTER_ID_PREFIX):
                issues.append(
                    Issue(
                        ("vehicles", i, "id"),
                        v.id,
                        f"an id not starting '{CLUTTER_ID_PREFIX}' (reserved for clutter)",
                    )
                )
            elif v.id in object_ids:
                issues.append(
                    Issue(
                        ("vehicles", i, "id"), v.id, "an id no world object uses (ids are shared)"
                    )
                )
            first.setdefault(v.id, i)
        for i, v in enumerate(self.vehicles):
            issues += _target_refs(("vehicles", i, "mission"), v.mission, object_ids)
        if self.fusion.objects is not None:
            for i, oid in enumerate(self.fusion.objects):
                if oid not in object_ids:
                    issues.append(
                        Issue(
                            ("fusion", "objects", i), oid, _one_of(oid, object_ids, "world object")
                        )
                    )
        issues += _network_issues(self.network, list(self.vehicle_ids))
        return issues


def _one_of(value: str, ids: Sequence[str], what: str) -> str:
    hint = suggest(value, ids)
    text = f"the id of a {what}, one of {list(ids)}"
    return f"{text} (did you mean '{hint}'?)" if hint else text


def _target_refs(rel: tuple, mission: Any, object_ids: list[str]) -> list[Issue]:
    items = [(rel, mission)]
    if isinstance(mission, ArcsMission):
        items = [
            ((*rel, "legs", j), leg)
            for j, leg in enumerate(mission.legs)
            if isinstance(leg, ArcLeg)
        ]
    issues = [
        Issue((*r, "target"), m.target, _one_of(m.target, object_ids, "world object"))
        for r, m in items
        if getattr(m, "target", None) is not None and m.target not in object_ids
    ]
    if isinstance(mission, AdaptiveMission):
        issues += [
            Issue((*rel, "targets", j), t, _one_of(t, object_ids, "world object"))
            for j, t in enumerate(mission.targets or ())
            if t not in object_ids
        ]
    return issues


def _network_issues(net: Network, vehicle_ids: list[str]) -> list[Issue]:
    """Link ends exist, no self links, no pair twice; channel links form a tree, as
    :class:`fusion.ddf.Topology` decides (a cycle is named)."""
    if net.links is None:
        return []
    issues: list[Issue] = []
    pairs: dict[frozenset, int] = {}
    index = {v: i for i, v in enumerate(vehicle_ids)}
    tree: list[tuple[int, int]] = []
    for i, link in enumerate(net.links):
        a, b = link.between
        rel = ("network", "links", i, "between")
        bad = [x for x in (a, b) if x not in index]
        for x in bad:
            issues.append(
                Issue(
                    rel,
                    [a, b],
                    f"ids of vehicles; '{x}' is not {_one_of(x, vehicle_ids, 'vehicle')}",
                )
            )
        if bad:
            continue
        if a == b:
            issues.append(
                Issue(rel, [a, b], "two different vehicles (a link to itself is meaningless)")
            )
            continue
        key = frozenset((a, b))
        if key in pairs:
            issues.append(
                Issue(rel, [a, b], f"each pair linked once; links[{pairs[key]}] joins them too")
            )
            continue
        pairs[key] = i
        if link.kind != "channel":
            continue
        edge = (index[a], index[b])
        try:
            Topology(range(len(vehicle_ids)), [*tree, edge])
        except TopologyError as exc:
            cycle = [vehicle_ids[v] for v in exc.cycle]
            issues.append(
                Issue(
                    rel,
                    [a, b],
                    "channel links forming a tree; this one closes the cycle "
                    + " - ".join(cycle)
                    + ' (declare one link of the loop kind = "ci")',
                )
            )
            continue
        tree.append(edge)
    return issues


def _merge(base: dict[str, Any], updates: Mapping[str, Any]) -> dict[str, Any]:
    out = dict(base)
    for key, value in updates.items():
        if isinstance(value, Mapping) and isinstance(out.get(key), Mapping):
            out[key] = _merge(dict(out[key]), value)
        else:
            out[key] = value
    return out


