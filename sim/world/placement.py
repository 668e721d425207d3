"""Placing a scenario's objects: the declared ones and the clutter generator's.

* :func:`build_field` -- the world's objects as a :class:`sim.world.Field`, with integer ids
  for the renderer and the fusion nodes; the clutter layout is drawn by rejection (random
  spots, then the free area that is left, then whole new layouts from derived seeds), so a
  layout that fits is found for every seed, the same for the same scenario.

Ids: scenario ids are strings; the renderer and the DDF wire format use integers.
:class:`IdMap` holds the mapping (objects from 10 up in file order, clutter from 1000, vehicles
from 1 in file order).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sim.errors import ScenarioError
from sim.scenario import Problem, Scenario, ScenarioValidationError
from sim.scenario.world import DEFAULT_SIZES, PROFILED_KINDS, ObjectSpec
from sim.world.field import Field, PlacedObject
from sim.world.shapes import (
    Dam,
    FenceLine,
    Ground,
    ObjectShape,
    PatternedCylinder,
    Road,
    Shed,
    Tree,
    UtilityVehicle,
    WaterTank,
    WhiteSquare,
)

FIRST_OBJECT_ID = 10
FIRST_CLUTTER_ID = 1000


@dataclass(frozen=True)
class IdMap:
    """String ids of the scenario <-> integer ids of the renderer and the DDF."""

    objects: dict[str, int]
    vehicles: dict[str, int]


def _shape(spec_kind: str, dims: dict[str, float], seed: int, where: str) -> ObjectShape:
    if spec_kind == "square":
        return WhiteSquare(size=dims["side"])
    if spec_kind == "cylinder":
        return PatternedCylinder(radius=dims["diameter"] / 2, height=dims["height"])
    if spec_kind == "tank":
        return WaterTank(radius=dims["diameter"] / 2, height=dims["height"])
    if spec_kind == "vehicle":
        if dims != DEFAULT_SIZES["vehicle"]:
            raise ScenarioError(
                f"{where}.size: {dims} differs from the authored utility-vehicle mesh "
                f"{DEFAULT_SIZES['vehicle']}; the vehicle's size is fixed"
            )
        return UtilityVehicle()
    if spec_kind == "tree":
        return Tree(height=dims["height"], canopy_radius=dims["diameter"] / 2, seed=seed)
    if spec_kind == "shed":
        return Shed(length=dims["length"], width=dims["width"], wall_height=0.75 * dims["height"],
                    ridge_height=dims["height"])
    if spec_kind == "fence":
        return FenceLine(length=dims["length"], post_height=dims["height"])
    if spec_kind == "road":
        return Road(length=dims["length"], width=dims["width"])
    if spec_kind == "dam":
        return Dam(radius=0.5 * min(dims["length"], dims["width"]))
    raise ScenarioError(f"{where}.kind: unknown object kind {spec_kind!r}")


#: Random spots tried for a clutter object before the layout draws from the free area.
CLUTTER_TRIES = 200
#: Finest grid step (m) of the free-area raster.
FREE_AREA_STEP = 1.0
#: Most cells of the free-area raster (the step grows with the area beyond it).
FREE_AREA_CELLS = 250_000
#: Whole new layouts (generators ``default_rng([*clutter_seed, k])``, k = 1, 2, ...) tried when
#: an object finds no free spot at all (the ones placed before it left no room).
CLUTTER_RESTARTS = 4


class _NoRoom(Exception):
    """No free spot for object ``j`` (0-based) of ``kind``."""

    def __init__(self, kind: str, j: int) -> None:
        super().__init__(kind, j)
        self.kind, self.j = kind, j


class _FreeArea:
    """The free area of a layout on a raster of the clutter ranges: each cell centre's
    clearance ``min_i (|p - c_i| - r_i)`` to the footprint circles placed so far, ``-inf``
    within ``keep_clear`` of a profiled object. A new object of radius ``r`` may stand on a
    cell whose clearance is at least ``min_spacing + r`` (exact at the cell centre).

    ``reach`` (m) bounds ``min_spacing + r`` of every object to come: a placed circle only
    changes the cells within ``r_i + reach`` of its centre.
    """

    def __init__(self, xr, yr, keep: np.ndarray, keep_clear: float, reach: float) -> None:
        w, h = xr[1] - xr[0], yr[1] - yr[0]
        step = max(FREE_AREA_STEP, math.sqrt(max(w, 0.0) * max(h, 0.0) / FREE_AREA_CELLS))
        self.x0, self.y0, self.step, self.reach = xr[0], yr[0], step, reach
        self.xs = xr[0] + step * np.arange(int(w / step + 1e-9) + 1)
        self.ys = yr[0] + step * np.arange(int(h / step + 1e-9) + 1)
        self.clear = np.full((len(self.xs), len(self.ys)), np.inf)
        for c in keep:
            near = np.hypot(self.xs[:, None] - c[0], self.ys[None, :] - c[1]) < keep_clear
            self.clear[near] = -np.inf

    def add(self, c, r: float) -> None:
        """Account for a footprint circle of radius ``r`` (m) at ``c`` (2,)."""
        span = r + self.reach
        i0 = max(math.floor((c[0] - span - self.x0) / self.step), 0)
        i1 = min(math.ceil((c[0] + span - self.x0) / self.step) + 1, len(self.xs))
        j0 = max(math.floor((c[1] - span - self.y0) / self.step), 0)
        j1 = min(math.ceil((c[1] + span - self.y0) / self.step) + 1, len(self.ys))
        if i0 >= i1 or j0 >= j1:
            return
        d = np.hypot(self.xs[i0:i1, None] - c[0], self.ys[None, j0:j1] - c[1]) - r
        sub = self.clear[i0:i1, j0:j1]
        np.minimum(sub, d, out=sub)

    def spot(self, rng: np.random.Generator, need: float) -> np.ndarray | None:
        """A cell centre drawn uniformly from those with clearance >= ``need``, or None."""
        idx = np.flatnonzero(self.clear >= need)
        if len(idx) == 0:
            return None
        i, j = divmod(int(idx[int(rng.integers(len(idx)))]), len(self.ys))
        return np.array([self.xs[i], self.ys[j]])


@dataclass(frozen=True)
class ClutterItem:
    """One placed clutter object: ``j``-th of its ``kind``, footprint centre ``xy`` (ENU m),
    ``dims`` (the kind's size keys, m, jittered), footprint ``radius`` (m), ``yaw`` (rad)."""

    kind: str
    j: int
    xy: tuple[float, float]
    dims: dict[str, float]
    radius: float
    yaw: float


def _radius_bounds(kind: str, jitter: float) -> tuple[float, float]:
    """Smallest and largest footprint radius (m) of a clutter object of ``kind``."""
    lo, hi = ({k: v * f for k, v in DEFAULT_SIZES[kind].items()} for f in (1 - jitter, 1 + jitter))
    return (ObjectSpec(kind=kind, id="x", size=lo).footprint_radius,
            ObjectSpec(kind=kind, id="x", size=hi).footprint_radius)


def _ranges(scenario: Scenario) -> tuple[tuple[float, float], tuple[float, float]]:
    world = scenario.world
    hx, hy = world.half_extent
    return (tuple(world.clutter.x_range or (-hx, hx)), tuple(world.clutter.y_range or (-hy, hy)))


def place_clutter(scenario: Scenario, rng: np.random.Generator, placed_p: list,
                  placed_r: list, keep: np.ndarray) -> list[ClutterItem]:
    """One clutter layout, in the counts' order, around the declared objects (footprint
    centres ``placed_p`` (n, 2) and radii ``placed_r`` (n,); profiled centres ``keep`` (k, 2)).

    Each object takes the first of ``CLUTTER_TRIES`` uniform spots in the clutter ranges that is
    ``min_spacing`` clear of every object's footprint circle and ``keep_clear`` from each
    profiled object. Once an object's tries all miss, it and every later object of the layout
    take a spot drawn uniformly from the free area that is left (:class:`_FreeArea`).

    Raises
    ------
    _NoRoom
        No free spot is left for an object.
    """
    cl = scenario.world.clutter
    xr, yr = _ranges(scenario)
    counts = {k: v for k, v in cl.counts.model_dump().items() if v}
    reach = cl.min_spacing + max((_radius_bounds(k, cl.size_jitter)[1] for k in counts),
                                 default=0.0)
    placed_p, placed_r = list(placed_p), list(placed_r)
    free: _FreeArea | None = None
    out = []
    for kind_name, count in counts.items():
        for j in range(count):
            dims = {k: v * (1 + cl.size_jitter * rng.uniform(-1, 1))
                    for k, v in DEFAULT_SIZES[kind_name].items()}
            radius = ObjectSpec(kind=kind_name, id="x", size=dims).footprint_radius
            p = None
            if free is None:
                pp = np.array(placed_p, dtype=float).reshape(-1, 2)
                gap = cl.min_spacing + np.array(placed_r, dtype=float) + radius
                for _attempt in range(CLUTTER_TRIES):
                    q = np.array([rng.uniform(*xr), rng.uniform(*yr)])
                    if (np.all(np.hypot(*(pp - q).T) >= gap)
                            and np.all(np.hypot(*(keep - q).T) >= cl.keep_clear)):
                        p = q
                        break
                else:
                    free = _FreeArea(xr, yr, keep, cl.keep_clear, reach)
                    for c, r in zip(placed_p, placed_r, strict=True):
                        free.add(c, r)
            if p is None:
                p = free.spot(rng, cl.min_spacing + radius)
                if p is None:
                    raise _NoRoom(kind_name, j)
            placed_p.append((float(p[0]), float(p[1])))
            placed_r.append(radius)
            if free is not None:
                free.add(placed_p[-1], radius)
            yaw = float(rng.uniform(0, 2 * math.pi))
            out.append(ClutterItem(kind_name, j, (float(p[0]), float(p[1])), dims, radius, yaw))
    return out


def _crowding(scenario: Scenario) -> Problem | None:
    """A clutter table no layout can hold, by area: the circles of radius ``r + min_spacing /
    2`` about the clutter footprints (radius ``r`` at its smallest) must not overlap and lie
    within the ranges grown by the largest of them; the first count that overflows that area
    is named."""
    cl = scenario.world.clutter
    xr, yr = _ranges(scenario)
    counts = {k: v for k, v in cl.counts.model_dump().items() if v}
    if not counts:
        return None
    half = 0.5 * cl.min_spacing
    grow = half + max(_radius_bounds(k, cl.size_jitter)[1] for k in counts)
    room = (xr[1] - xr[0] + 2 * grow) * (yr[1] - yr[0] + 2 * grow)
    need = 0.0
    for kind, count in counts.items():
        need += count * math.pi * (_radius_bounds(kind, cl.size_jitter)[0] + half) ** 2
        if need > room:
            return Problem(f"world.clutter.counts.{kind}", count,
                           f"more clutter than the area holds: the footprints with half the "
                           f"min_spacing {cl.min_spacing:g} m around them cover at least "
                           f"{need:.0f} m^2, the clutter area x {list(xr)}, y {list(yr)} "
                           f"(grown by {grow:.1f} m) {room:.0f} m^2; lower the count or spacing")
    return None


def clutter_layout(scenario: Scenario) -> list[ClutterItem]:
    """The scenario's clutter, placed by :func:`place_clutter` with the Generator
    ``default_rng(clutter_seed)``; if some object finds no free spot left, the whole layout is
    drawn again with the derived generators ``default_rng([*clutter_seed, k])``, k = 1 ..
    ``CLUTTER_RESTARTS``, and the first complete one is kept. A function of the scenario alone.
    A table whose footprints cannot fit the area at all is refused before any layout.

    Raises
    ------
    ScenarioValidationError
        No layout places every clutter object (``world.clutter.counts.<kind>`` named).
    """
    world = scenario.world
    source = str(scenario.source or "<scenario>")
    crowded = _crowding(scenario)
    if crowded is not None:
        raise ScenarioValidationError(source, [crowded])
    positions = scenario.object_positions()
    cl = world.clutter
    placed_p = [positions[s.id][:2] for s in world.objects]
    placed_r = [s.footprint_radius for s in world.objects]
    keep = np.array([positions[s.id][:2] for s in world.objects if s.kind in PROFILED_KINDS],
                    dtype=float).reshape(-1, 2)
    seed = list(scenario.clutter_seed)
    for restart in range(CLUTTER_RESTARTS + 1):
        rng = np.random.default_rng(seed if restart == 0 else [*seed, restart])
        try:
            return place_clutter(scenario, rng, placed_p, placed_r, keep)
        except _NoRoom as exc:
            failed = exc
    xr, yr = _ranges(scenario)
    count = getattr(cl.counts, failed.kind)
    raise ScenarioValidationError(
        source,
        [Problem(f"world.clutter.counts.{failed.kind}", count,
                 f"could not place object {failed.j + 1} of {count} with min_spacing "
                 f"{cl.min_spacing} m and keep_clear {cl.keep_clear} m in x {list(xr)}, "
                 f"y {list(yr)}: no free spot left in {CLUTTER_RESTARTS + 1} layouts; "
                 "lower the count or spacing")])


def build_field(scenario: Scenario) -> tuple[Field, IdMap]:
    """The field: declared objects, then the clutter of :func:`clutter_layout`.

    Returns
    -------
    field : Field
    ids : IdMap

    Raises
    ------
    ScenarioValidationError
        No clutter layout fits (``world.clutter.counts.<kind>`` named).
    """
    world = scenario.world
    positions = scenario.object_positions()
    objs: list[PlacedObject] = []
    ids: dict[str, int] = {}
    for k, spec in enumerate(world.objects):
        oid = FIRST_OBJECT_ID + k
        ids[spec.id] = oid
        shape = _shape(spec.kind, spec.dims, seed=oid, where=f"world.objects[{k}]")
        objs.append(PlacedObject(oid, shape, positions[spec.id], spec.yaw_rad, spec.id))
    next_id = FIRST_CLUTTER_ID
    for item in clutter_layout(scenario):
        name = f"clutter_{item.kind}_{item.j}"
        dims = dict(DEFAULT_SIZES["vehicle"]) if item.kind == "vehicle" else item.dims
        shape = _shape(item.kind, dims, seed=next_id, where=f"world.clutter ({name})")
        objs.append(PlacedObject(next_id, shape, (*item.xy, 0.0), item.yaw, name))
        ids[name] = next_id
        next_id += 1
    vehicle_ids = {vid: i + 1 for i, vid in enumerate(scenario.vehicle_ids)}
    hx, hy = world.half_extent
    ground = Ground(extent=2.0 * max(hx, hy) + 2000.0)
    return Field(tuple(objs), ground=ground, ground_id=1), IdMap(ids, vehicle_ids)
