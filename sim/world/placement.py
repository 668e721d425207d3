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


#: Random spots tried for a clutter object before its spot is drawn from the free area.
CLUTTER_TRIES = 200
#: Grid step (m) on which the free area is found when the random tries all miss.
FREE_AREA_STEP = 1.0
#: Whole new layouts (generators ``default_rng([*clutter_seed, k])``, k = 1, 2, ...) tried when
#: an object finds no free spot at all (the ones placed before it left no room).
CLUTTER_RESTARTS = 8


class _NoRoom(Exception):
    """No free spot for object ``j`` (0-based) of ``kind``."""

    def __init__(self, kind: str, j: int) -> None:
        super().__init__(kind, j)
        self.kind, self.j = kind, j


def _free_spot(rng: np.random.Generator, xr, yr, pp: np.ndarray, gap: np.ndarray,
               keep: np.ndarray, keep_clear: float) -> np.ndarray | None:
    """A spot drawn uniformly from the free area (every ``gap`` to the placed centres ``pp``
    and ``keep_clear`` to ``keep`` respected), found on a ``FREE_AREA_STEP`` grid; None if the
    grid has no free point."""
    step = FREE_AREA_STEP
    xs = np.arange(xr[0], xr[1] + 0.5 * step, step)
    ys = np.arange(yr[0], yr[1] + 0.5 * step, step)
    gx, gy = np.meshgrid(xs, ys, indexing="ij")
    pts = np.column_stack([gx.ravel(), gy.ravel()])
    free = np.ones(len(pts), dtype=bool)
    for c, g in zip(pp, gap, strict=True):
        free &= np.hypot(pts[:, 0] - c[0], pts[:, 1] - c[1]) >= g
    for c in keep:
        free &= np.hypot(pts[:, 0] - c[0], pts[:, 1] - c[1]) >= keep_clear
    idx = np.flatnonzero(free)
    if len(idx) == 0:
        return None
    return pts[idx[int(rng.integers(len(idx)))]]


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


def place_clutter(scenario: Scenario, rng: np.random.Generator, placed_p: list,
                  placed_r: list, keep: np.ndarray) -> list[ClutterItem]:
    """One clutter layout, in the counts' order, around the declared objects (footprint
    centres ``placed_p`` (n, 2) and radii ``placed_r`` (n,); profiled centres ``keep`` (k, 2)).

    Each object takes the first of ``CLUTTER_TRIES`` uniform spots in the clutter ranges that is
    ``min_spacing`` clear of every object's footprint circle and ``keep_clear`` from each
    profiled object; when all miss, a spot drawn uniformly from the free area that is left.

    Raises
    ------
    _NoRoom
        No free spot is left for an object.
    """
    world = scenario.world
    cl = world.clutter
    hx, hy = world.half_extent
    xr = cl.x_range or (-hx, hx)
    yr = cl.y_range or (-hy, hy)
    placed_p, placed_r = list(placed_p), list(placed_r)
    out = []
    for kind_name, count in cl.counts.model_dump().items():
        for j in range(count):
            dims = {k: v * (1 + cl.size_jitter * rng.uniform(-1, 1))
                    for k, v in DEFAULT_SIZES[kind_name].items()}
            radius = ObjectSpec(kind=kind_name, id="x", size=dims).footprint_radius
            pp = np.array(placed_p, dtype=float).reshape(-1, 2)
            gap = cl.min_spacing + np.array(placed_r, dtype=float) + radius
            for _attempt in range(CLUTTER_TRIES):
                p = np.array([rng.uniform(*xr), rng.uniform(*yr)])
                ok = bool(np.all(np.hypot(*(pp - p).T) >= gap))
                ok = ok and bool(np.all(np.hypot(*(keep - p).T) >= cl.keep_clear))
                if ok:
                    break
            else:
                p = _free_spot(rng, xr, yr, pp, gap, keep, cl.keep_clear)
                if p is None:
                    raise _NoRoom(kind_name, j)
            placed_p.append((float(p[0]), float(p[1])))
            placed_r.append(radius)
            yaw = float(rng.uniform(0, 2 * math.pi))
            out.append(ClutterItem(kind_name, j, (float(p[0]), float(p[1])), dims, radius, yaw))
    return out


def clutter_layout(scenario: Scenario) -> list[ClutterItem]:
    """The scenario's clutter, placed by :func:`place_clutter` with the Generator
    ``default_rng(clutter_seed)``; if some object finds no free spot left, the whole layout is
    drawn again with the derived generators ``default_rng([*clutter_seed, k])``, k = 1 ..
    ``CLUTTER_RESTARTS``, and the first complete one is kept. A function of the scenario alone.

    Raises
    ------
    ScenarioValidationError
        No layout places every clutter object (``world.clutter.counts.<kind>`` named).
    """
    world = scenario.world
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
    hx, hy = world.half_extent
    xr = cl.x_range or (-hx, hx)
    yr = cl.y_range or (-hy, hy)
    count = getattr(cl.counts, failed.kind)
    raise ScenarioValidationError(
        str(scenario.source or "<scenario>"),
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
