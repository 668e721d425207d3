"""Placing a scenario's objects: the declared ones and the clutter generator's.

* :func:`build_field` -- the world's objects as a :class:`sim.world.Field`, with integer ids
  for the renderer and the fusion nodes.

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


def build_field(scenario: Scenario) -> tuple[Field, IdMap]:
    """The field: declared objects, then the clutter generator's.

    Clutter positions are drawn uniformly in the clutter ranges (default: the whole world),
    rejecting spots closer than ``min_spacing`` to any object and closer than ``keep_clear``
    to a declared profiled object. The generator's Generator is seeded with
    ``scenario.clutter_seed``.

    Returns
    -------
    field : Field
    ids : IdMap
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
    rng = np.random.default_rng(scenario.clutter_seed)
    cl = world.clutter
    hx, hy = world.half_extent
    xr = cl.x_range or (-hx, hx)
    yr = cl.y_range or (-hy, hy)
    placed_p = [positions[s.id][:2] for s in world.objects]
    placed_r = [s.footprint_radius for s in world.objects]
    keep = np.array([positions[s.id][:2] for s in world.objects if s.kind in PROFILED_KINDS],
                    dtype=float).reshape(-1, 2)
    next_id = FIRST_CLUTTER_ID
    for kind_name, count in cl.counts.model_dump().items():
        for j in range(count):
            dims = {k: v * (1 + cl.size_jitter * rng.uniform(-1, 1))
                    for k, v in DEFAULT_SIZES[kind_name].items()}
            radius = ObjectSpec(kind=kind_name, id="x", size=dims).footprint_radius
            pp = np.array(placed_p, dtype=float).reshape(-1, 2)
            gap = cl.min_spacing + np.array(placed_r, dtype=float) + radius
            for _attempt in range(200):
                p = np.array([rng.uniform(*xr), rng.uniform(*yr)])
                ok = bool(np.all(np.hypot(*(pp - p).T) >= gap))
                ok = ok and bool(np.all(np.hypot(*(keep - p).T) >= cl.keep_clear))
                if ok:
                    break
            else:
                raise ScenarioValidationError(
                    str(scenario.source or "<scenario>"),
                    [Problem(f"world.clutter.counts.{kind_name}", count,
                             f"could not place object {j + 1} of {count} with min_spacing "
                             f"{cl.min_spacing} m and keep_clear {cl.keep_clear} m in x "
                             f"{list(xr)}, y {list(yr)}; lower the count or spacing")])
            placed_p.append((float(p[0]), float(p[1])))
            placed_r.append(radius)
            name = f"clutter_{kind_name}_{j}"
            yaw = float(rng.uniform(0, 2 * math.pi))
            seed = next_id
            if kind_name == "vehicle":
                dims = dict(DEFAULT_SIZES["vehicle"])
            shape = _shape(kind_name, dims, seed=seed, where=f"world.clutter ({name})")
            objs.append(PlacedObject(next_id, shape, (float(p[0]), float(p[1]), 0.0), yaw, name))
            ids[name] = next_id
            next_id += 1
    vehicle_ids = {vid: i + 1 for i, vid in enumerate(scenario.vehicle_ids)}
    ground = Ground(extent=2.0 * max(hx, hy) + 2000.0)
    return Field(tuple(objs), ground=ground, ground_id=1), IdMap(ids, vehicle_ids)
