"""Scenario files: the validated description of one simulation run.

A scenario is a TOML file (format documented in the README, JSON Schema from ``angprof schema``)
loaded by :func:`load_scenario` into a frozen :class:`Scenario`. The models store what the file
says (degrees where a key ends in ``_deg``); properties give SI values in radians.

Every problem is reported as a :class:`ScenarioValidationError` (a
:class:`sim.errors.ScenarioError`) whose message names the file, the key path
(``vehicles[0].mission.radius``), the value received and what was expected; unknown keys get
a "did you mean". All problems of a file are reported at once.

Orbit feasibility needs the orbit planner, which the runner owns: it passes a checker to
:func:`check_orbits` (or ``load_scenario(path, orbit_checker=...)``) and infeasible orbits come
back as the same kind of error.
"""

from __future__ import annotations

import functools
import json
import math
import re
import tomllib
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any, get_args, get_origin

from pydantic import BaseModel, Field, PrivateAttr, ValidationError, model_validator

from sim.errors import ScenarioError
from sim.scenario_adaptive import AdaptiveMission
from sim.scenario_base import (
    ISSUES,
    MISSING,
    UNKNOWN_KEY,
    Epoch,
    Issue,
    NonNegInt,
    PosFloat,
    SpecModel,
    Str,
    raise_issues,
    suggest,
)
from sim.scenario_settings import Environment, Fusion, Network, Outputs, ResolvedLink
from sim.scenario_vehicles import ArcLeg, ArcsMission, Uav, Ugv, Vehicle
from sim.scenario_world import CLUTTER_ID_PREFIX, PROFILED_KINDS, World, WorldObject

#: Version of the scenario format described by this module.
FORMAT_VERSION = 1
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

    name: Str = "scenario"
    """Name of the scenario (the loader uses the file's stem when it is left out)."""
    description: str = Field(default="", strict=True)
    """Free text."""
    origin: Origin = Field(default_factory=Origin)
    """Geodetic origin of the ENU frame."""
    epoch: Epoch = datetime(2006, 3, 15, 1, 0, 0, tzinfo=UTC)
    """UTC date-time of simulation time 0 (ISO 8601 with an offset, or a TOML date-time)."""
    duration: PosFloat = 60.0
    """Simulated duration (s)."""
    seed: NonNegInt = 0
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

    def object(self, object_id: str) -> WorldObject:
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
        data = _merge(self.to_dict(), updates)
        out = validate_scenario(data, source="<overrides>")
        out._source = self._source
        return out

    # ------------------------------------------------------------------ validation

    @model_validator(mode="after")
    def _check(self) -> Scenario:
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
        raise_issues(issues)
        return self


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
    if net.links is None:
        return []
    issues: list[Issue] = []
    pairs: dict[frozenset, int] = {}
    parent = {v: v for v in vehicle_ids}
    adjacency: dict[str, list[str]] = {v: [] for v in vehicle_ids}

    def root(v: str) -> str:
        while parent[v] != v:
            v = parent[v]
        return v

    for i, link in enumerate(net.links):
        a, b = link.between
        rel = ("network", "links", i, "between")
        bad = [x for x in (a, b) if x not in vehicle_ids]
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
        ra, rb = root(a), root(b)
        if ra == rb:
            cycle = [*_path(adjacency, a, b), a]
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
        parent[ra] = rb
        adjacency[a].append(b)
        adjacency[b].append(a)
    return issues


def _path(adjacency: Mapping[str, list[str]], start: str, goal: str) -> list[str]:
    """Nodes on the tree path from ``start`` to ``goal`` (breadth first)."""
    prev: dict[str, str | None] = {start: None}
    queue = [start]
    while queue:
        node = queue.pop(0)
        if node == goal:
            break
        for nxt in adjacency[node]:
            if nxt not in prev:
                prev[nxt] = node
                queue.append(nxt)
    out: list[str] = []
    node: str | None = goal
    while node is not None:
        out.append(node)
        node = prev.get(node)
    return out[::-1]


def _merge(base: dict[str, Any], updates: Mapping[str, Any]) -> dict[str, Any]:
    out = dict(base)
    for key, value in updates.items():
        if isinstance(value, Mapping) and isinstance(out.get(key), Mapping):
            out[key] = _merge(dict(out[key]), value)
        else:
            out[key] = value
    return out


# ---------------------------------------------------------------------------- errors


_MISSING = MISSING


@dataclass(frozen=True)
class Problem:
    """One problem in a scenario file.

    Parameters
    ----------
    path : str
        Key path, e.g. ``vehicles[0].mission.radius``; empty for the whole file.
    value : Any
        The value received (``Problem.MISSING`` when the key is absent).
    expected : str
        What was expected (or what is wrong).
    """

    path: str
    value: Any
    expected: str

    MISSING = _MISSING

    def __str__(self) -> str:
        where = self.path or "(top level)"
        if self.value is _MISSING:
            return f"{where}: {self.expected}" if self.path else self.expected
        return f"{where} = {_show(self.value)}: {self.expected}"


class ScenarioValidationError(ScenarioError):
    """A scenario is invalid: ``source`` names the file, ``problems`` lists every problem."""

    def __init__(self, source: str, problems: Sequence[Problem]) -> None:
        self.source = source
        self.problems = tuple(problems)
        if len(self.problems) == 1:
            text = f"{source}: {self.problems[0]}"
        else:
            lines = "\n".join(f"  - {p}" for p in self.problems)
            text = f"{source}: {len(self.problems)} problems:\n{lines}"
        super().__init__(text)

    def __reduce__(self) -> tuple:
        return (type(self), (self.source, self.problems))


def _show(value: Any) -> str:
    if isinstance(value, str):
        text = repr(value)
    elif isinstance(value, bool):
        text = "true" if value else "false"
    elif isinstance(value, datetime):
        text = value.isoformat()
    elif isinstance(value, float) and not math.isfinite(value):
        text = "nan" if math.isnan(value) else ("inf" if value > 0 else "-inf")
    elif isinstance(value, list | tuple):
        text = "[" + ", ".join(_show(v) for v in value) + "]"
    elif isinstance(value, Mapping):
        text = "{" + ", ".join(f"{k} = {_show(v)}" for k, v in value.items()) + "}"
    else:
        text = repr(value)
    return text if len(text) <= 80 else text[:77] + "..."


def _format_path(parts: Sequence[str | int]) -> str:
    out = ""
    for part in parts:
        if isinstance(part, int):
            out += f"[{part}]"
        else:
            key = part if re.fullmatch(r"[A-Za-z0-9_\-]+", part) else json.dumps(part)
            out += f".{key}" if out else key
    return out


def _walk(loc: Sequence[str | int], data: Any, keep_last: bool) -> tuple[list[str | int], Any]:
    """Follow a pydantic ``loc`` through the input, dropping union tags that are not keys."""
    parts: list[str | int] = []
    cur = data
    for n, el in enumerate(loc):
        if isinstance(el, int) and isinstance(cur, list | tuple) and 0 <= el < len(cur):
            parts.append(el)
            cur = cur[el]
        elif isinstance(el, str) and isinstance(cur, Mapping) and el in cur:
            parts.append(el)
            cur = cur[el]
        elif keep_last and n == len(loc) - 1:
            parts.append(el)
            cur = _MISSING
        # else: a discriminated-union tag (e.g. 'uav', 'orbit'): not part of the file's path
    return parts, cur


_TYPE_WORDS = {
    "float_type": "a number",
    "float_parsing": "a number",
    "int_type": "an integer",
    "int_parsing": "an integer",
    "int_from_float": "an integer",
    "bool_type": "true or false",
    "bool_parsing": "true or false",
    "string_type": "a string",
    "tuple_type": "an array",
    "list_type": "an array",
    "model_type": "a table",
    "model_attributes_type": "a table",
    "dict_type": "a table",
    "finite_number": "a finite number (nan and inf are refused)",
    "string_too_short": "a non-empty string",
    "datetime_type": "an ISO 8601 UTC date-time such as 2006-03-15T01:00:00Z",
    "datetime_parsing": "an ISO 8601 UTC date-time such as 2006-03-15T01:00:00Z",
    "datetime_from_date_parsing": "an ISO 8601 UTC date-time such as 2006-03-15T01:00:00Z",
}
_BOUNDS = {"greater_than": ("gt", ">"), "greater_than_equal": ("ge", ">="),
           "less_than": ("lt", "<"), "less_than_equal": ("le", "<=")}  # fmt: skip


def _problems(exc: ValidationError, data: Any) -> list[Problem]:
    out: list[Problem] = []
    short: dict[str, int] = {}  # arrays missing items: path -> items needed
    arrays: dict[str, Any] = {}
    errors = exc.errors(include_url=False)
    for err in errors:
        kind, loc, ctx = err["type"], err["loc"], err.get("ctx") or {}
        if kind == "too_short" and any(
            len(e["loc"]) > len(loc) and e["loc"][: len(loc)] == loc for e in errors
        ):
            continue  # pydantic counts only the valid items: the item errors say it all
        if kind == UNKNOWN_KEY:
            parts, value = _walk(loc, data, keep_last=True)
            hint = suggest(str(ctx["key"]), ctx["allowed"])
            elsewhere = _key_elsewhere(str(ctx["key"])) if not hint else None
            if hint:
                text = f"unknown key; did you mean '{hint}'?"
            elif elsewhere:
                text = f"unknown key here; did you mean '{elsewhere}'?"
            else:
                text = f"unknown key; expected one of {ctx['allowed']}"
            out.append(Problem(_format_path(parts), value, text))
            continue
        if kind == ISSUES:
            parts, _ = _walk(loc, data, keep_last=False)
            for issue in ctx["issues"]:
                out.append(
                    Problem(
                        _format_path([*parts, *issue.rel]),
                        issue.value,
                        f"expected {issue.expected}",
                    )
                )
            continue
        if kind in ("union_tag_invalid", "union_tag_not_found"):
            parts, _ = _walk(loc, data, keep_last=False)
            key = str(ctx.get("discriminator", "'kind'")).strip("'")
            if kind == "union_tag_invalid":
                tags = re.findall(r"'([^']*)'", str(ctx.get("expected_tags", "")))
                hint = suggest(str(ctx.get("tag")), tags)
                text = f"expected one of {tags}" + (f" (did you mean '{hint}'?)" if hint else "")
                out.append(Problem(_format_path([*parts, key]), ctx.get("tag"), text))
            else:
                out.append(
                    Problem(
                        _format_path([*parts, key]),
                        _MISSING,
                        f"missing required key '{key}' (the table's kind)",
                    )
                )
            continue
        parts, value = _walk(loc, data, keep_last=True)
        if kind == "missing":
            if parts and isinstance(parts[-1], int):
                short[_format_path(parts[:-1])] = max(
                    short.get(_format_path(parts[:-1]), 0), parts[-1] + 1
                )
                arrays[_format_path(parts[:-1])] = _walk(loc[:-1], data, keep_last=False)[1]
            else:
                out.append(Problem(_format_path(parts), _MISSING, "missing required key"))
            continue
        out.append(Problem(_format_path(parts), err.get("input", value), _expected(kind, ctx, err)))
    for path, need in short.items():
        got = arrays[path]
        out.append(Problem(path, got, f"expected {need} items, got {len(got)}"))
    return out


def _key_paths(model: type[BaseModel], prefix: str, out: dict[str, str], depth: int = 0) -> None:
    """Every key of the scenario tree under ``model``: key name -> first path using it."""
    for name, info in model.model_fields.items():
        path = f"{prefix}.{name}" if prefix else name
        out.setdefault(name, path)
        if depth < 6:
            for sub in _models_in(info.annotation):
                _key_paths(sub, path + ("[]" if _is_array(info.annotation) else ""), out, depth + 1)


def _models_in(annotation: Any) -> list[type[BaseModel]]:
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return [annotation]
    return [m for arg in get_args(annotation) for m in _models_in(arg)]


def _is_array(annotation: Any) -> bool:
    return get_origin(annotation) is tuple or any(
        _is_array(a) for a in get_args(annotation) if get_origin(a) is not None
    )


@functools.cache
def _all_keys() -> dict[str, str]:
    out: dict[str, str] = {}
    _key_paths(Scenario, "", out)
    return out


def _key_elsewhere(key: str) -> str | None:
    """Where a key that is unknown at its level exists in the scenario tree (close spelling)."""
    keys = _all_keys()
    hint = suggest(key, list(keys))
    return keys[hint] if hint else None


def _expected(kind: str, ctx: Mapping[str, Any], err: Mapping[str, Any]) -> str:
    if kind in _TYPE_WORDS:
        return f"expected {_TYPE_WORDS[kind]}"
    if kind in _BOUNDS:
        key, sym = _BOUNDS[kind]
        return f"expected a number {sym} {ctx[key]}"
    if kind == "literal_error":
        options = re.findall(r"'([^']*)'", str(ctx.get("expected", "")))
        text = f"expected {ctx.get('expected')}"
        value = err.get("input")
        hint = suggest(value, options) if isinstance(value, str) and options else None
        return text + (f" (did you mean '{hint}'?)" if hint else "")
    if kind == "too_short":
        return f"expected at least {ctx.get('min_length')} item(s), got {ctx.get('actual_length')}"
    if kind == "too_long":
        return f"expected at most {ctx.get('max_length')} item(s), got {ctx.get('actual_length')}"
    if kind == "string_pattern_mismatch":
        return "expected an id: a letter, then letters, digits, '_', '.' or '-'"
    if kind == "string_too_long":
        return f"expected at most {ctx.get('max_length')} characters"
    msg = str(err.get("msg", kind))
    msg = msg.removeprefix("Value error, ")
    if msg.startswith("Input should be "):
        return "expected " + msg.removeprefix("Input should be ")
    return msg


# ---------------------------------------------------------------------------- loading


def validate_scenario(data: Mapping[str, Any], *, source: str = "<scenario>") -> Scenario:
    """Validate already-parsed scenario data (a dict as TOML gives it).

    Parameters
    ----------
    data : mapping
        The scenario's tables and keys.
    source : str
        Name used in error messages (the file's path).

    Raises
    ------
    ScenarioValidationError
        Listing every problem found.
    """
    if not isinstance(data, Mapping):
        raise ScenarioValidationError(
            source, [Problem("", data, "expected a table of scenario keys")]
        )
    try:
        return Scenario.model_validate(dict(data))
    except ValidationError as exc:
        raise ScenarioValidationError(source, _problems(exc, data)) from None


def load_scenario(
    path: str | Path,
    *,
    orbit_checker: OrbitChecker | None = None,
) -> Scenario:
    """Read, parse and validate a scenario TOML file.

    Parameters
    ----------
    path : str or Path
        The TOML file.
    orbit_checker : callable, optional
        Passed to :func:`check_orbits` after validation (the runner gives the orbit planner's).

    Returns
    -------
    Scenario
        Frozen, validated; ``name`` defaults to the file's stem.

    Raises
    ------
    ScenarioValidationError
        The file is missing, unreadable, not TOML, or invalid (every problem listed).
    """
    path = Path(path)
    source = str(path)
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise ScenarioValidationError(
            source, [Problem("", _MISSING, f"cannot read the file ({exc.strerror or exc})")]
        ) from None
    try:
        data = tomllib.loads(raw.decode("utf-8"))
    except UnicodeDecodeError as exc:
        raise ScenarioValidationError(
            source, [Problem("", _MISSING, f"not UTF-8 text (byte {exc.start})")]
        ) from None
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioValidationError(source, [Problem("", _MISSING, _toml_message(exc))]) from None
    data.setdefault("name", path.stem)
    scenario = validate_scenario(data, source=source)
    scenario._source = path
    if orbit_checker is not None:
        check_orbits(scenario, orbit_checker, source=source)
    return scenario


def _toml_message(exc: tomllib.TOMLDecodeError) -> str:
    text = str(exc)
    m = re.search(r"\(at line (\d+), column (\d+)\)", text)
    if m:
        what = text[: m.start()].strip()
        return f"invalid TOML at line {m.group(1)}, column {m.group(2)}: {what}"
    m = re.search(r"\(at end of document\)", text)
    if m:
        return f"invalid TOML at the end of the file: {text[: m.start()].strip()}"
    return f"invalid TOML: {text}"


#: ``checker(scenario, uav) -> reason or None``; may raise ValueError (e.g. the planner's
#: InfeasibleOrbitError) whose message is the reason.
OrbitChecker = Callable[[Scenario, Uav], "str | None"]


def check_orbits(scenario: Scenario, checker: OrbitChecker, *, source: str | None = None) -> None:
    """Ask ``checker`` whether each UAV's mission is flyable; refuse the scenario if not.

    Parameters
    ----------
    scenario : Scenario
        A validated scenario.
    checker : callable
        ``checker(scenario, uav)`` returns None when the mission is feasible, else the reason;
        a ``ValueError`` it raises counts as the reason too.
    source : str, optional
        Name for messages; the scenario's file by default.

    Raises
    ------
    ScenarioValidationError
        One problem per infeasible mission, at ``vehicles[i].mission``.
    """
    problems = []
    for i, vehicle in enumerate(scenario.vehicles):
        if not isinstance(vehicle, Uav):
            continue
        try:
            reason = checker(scenario, vehicle)
        except ValueError as exc:
            reason = str(exc)
        if reason:
            problems.append(
                Problem(
                    f"vehicles[{i}].mission", vehicle.mission.kind, f"infeasible orbit: {reason}"
                )
            )
    if problems:
        name = source or (str(scenario.source) if scenario.source else "<scenario>")
        raise ScenarioValidationError(name, problems)


def scenario_json_schema() -> dict[str, Any]:
    """The JSON Schema (draft 2020-12) of scenario files, as a dict."""
    schema = Scenario.model_json_schema(mode="validation")
    return {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": "angprof scenario",
        "description": (
            f"angprof scenario file, format version {FORMAT_VERSION} (TOML). Units SI; keys "
            "ending in _deg are degrees. See the README, section 'Scenario files'."
        ),
        **{k: v for k, v in schema.items() if k not in ("title", "description")},
    }
