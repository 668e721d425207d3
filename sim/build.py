"""Turn a validated :class:`~sim.scenario.Scenario` into live components.

* :func:`build_field` -- the world's objects (declared ones plus the clutter generator) as a
  :class:`sim.world.Field`, with integer ids for the renderer and the fusion nodes.
* :func:`build_vehicle` -- a :class:`vehicles.uav.UAV` or :class:`vehicles.ugv.UGV` with its
  guidance, wind and turbulence.
* :func:`build_mount` / :func:`build_camera` -- the camera mount and the camera model.

Ids: scenario ids are strings; the renderer and the DDF wire format use integers.
:class:`IdMap` holds the mapping (objects from 10 up in file order, clutter from 1000, vehicles
from 1 in file order).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sensors.camera import CameraModel, load_calibration
from sim.errors import ScenarioError
from sim.scenario import Scenario
from sim.scenario_vehicles import ArcLeg as ArcLegSpec
from sim.scenario_vehicles import ArcsMission, CircleMission, OrbitMission, PlannedMission
from sim.scenario_vehicles import StraightLeg as StraightLegSpec
from sim.scenario_world import DEFAULT_SIZES
from sim.scenario_world import WorldObject as ObjectSpec
from sim.world import (
    Dam,
    FenceLine,
    Field,
    Ground,
    ObjectKind,
    PatternedCylinder,
    Road,
    Shed,
    Tree,
    UtilityVehicle,
    WaterTank,
    WhiteSquare,
    WorldObject,
)
from vehicles.frames import LocalFrame
from vehicles.mounts import CameraMount, Pinhole
from vehicles.paths import ArcLeg, LegPath, StraightLeg, circle

FIRST_OBJECT_ID = 10
FIRST_CLUTTER_ID = 1000


@dataclass(frozen=True)
class IdMap:
    """String ids of the scenario <-> integer ids of the renderer and the DDF."""

    objects: dict[str, int]
    vehicles: dict[str, int]


def _kind(spec_kind: str, dims: dict[str, float], seed: int, where: str) -> ObjectKind:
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
    objs: list[WorldObject] = []
    ids: dict[str, int] = {}
    for k, spec in enumerate(world.objects):
        oid = FIRST_OBJECT_ID + k
        ids[spec.id] = oid
        kind = _kind(spec.kind, spec.dims, seed=oid, where=f"world.objects[{k}]")
        objs.append(WorldObject(oid, kind, positions[spec.id], spec.yaw_rad, spec.id))
    rng = np.random.default_rng(scenario.clutter_seed)
    cl = world.clutter
    hx, hy = world.half_extent
    xr = cl.x_range or (-hx, hx)
    yr = cl.y_range or (-hy, hy)
    placed = [(np.asarray(positions[s.id][:2]), s.footprint_radius) for s in world.objects]
    keep = [np.asarray(positions[s.id][:2]) for s in world.objects
            if s.kind in ("square", "cylinder", "vehicle")]
    next_id = FIRST_CLUTTER_ID
    for kind_name, count in cl.counts.model_dump().items():
        for j in range(count):
            dims = {k: v * (1 + cl.size_jitter * rng.uniform(-1, 1))
                    for k, v in DEFAULT_SIZES[kind_name].items()}
            radius = ObjectSpec(kind=kind_name, id="x", size=dims).footprint_radius
            for _attempt in range(200):
                p = np.array([rng.uniform(*xr), rng.uniform(*yr)])
                ok = all(np.linalg.norm(p - q) >= cl.min_spacing + r + radius for q, r in placed)
                ok = ok and all(np.linalg.norm(p - q) >= cl.keep_clear for q in keep)
                if ok:
                    break
            else:
                raise ScenarioError(
                    f"world.clutter.counts.{kind_name}: could not place object {j + 1} of "
                    f"{count} with min_spacing {cl.min_spacing} m and keep_clear "
                    f"{cl.keep_clear} m in x {list(xr)}, y {list(yr)}; lower the count or spacing"
                )
            name = f"clutter_{kind_name}_{j}"
            yaw = float(rng.uniform(0, 2 * math.pi))
            seed = next_id
            if kind_name == "vehicle":
                dims = dict(DEFAULT_SIZES["vehicle"])
            kind = _kind(kind_name, dims, seed=seed, where=f"world.clutter ({name})")
            objs.append(WorldObject(next_id, kind, (float(p[0]), float(p[1]), 0.0), yaw, name))
            ids[name] = next_id
            placed.append((p, radius))
            next_id += 1
    vehicle_ids = {vid: i + 1 for i, vid in enumerate(scenario.vehicle_ids)}
    ground = Ground(extent=2.0 * max(hx, hy) + 2000.0)
    return Field(tuple(objs), ground=ground, ground_id=1), IdMap(ids, vehicle_ids)


def local_frame(scenario: Scenario) -> LocalFrame:
    """The ENU frame at the scenario's geodetic origin."""
    o = scenario.origin
    return LocalFrame.from_degrees(o.lat, o.lon, o.alt)


def build_mount(spec, ground: bool = False, camera_height: float = 0.0) -> CameraMount:
    """The lateral camera mount of a vehicle spec (UGV: lever arm raised to the camera height)."""
    arm = np.asarray(spec.lever_arm, dtype=float)
    if ground:
        arm = arm + np.array([0.0, 0.0, -camera_height])
    return CameraMount.lateral(spec.side, spec.depression_rad, arm)


def build_camera(spec, scenario: Scenario) -> CameraModel:
    """The camera model of a vehicle's camera spec (a calibration file replaces intrinsics)."""
    if spec.calibration is not None:
        path = scenario.resolve_path(spec.calibration)
        return load_calibration(path, expected_size=(spec.width, spec.height),
                                pixel_size_m=spec.pixel_size_um * 1e-6)
    return CameraModel.from_physical(
        focal_length_m=spec.focal_length_mm * 1e-3,
        pixel_size_m=spec.pixel_size_um * 1e-6,
        width=spec.width,
        height=spec.height,
        dist=tuple(spec.distortion),
    )


def pinhole_of(camera: CameraModel) -> Pinhole:
    """The vehicles package's geometric pinhole of a camera model (no distortion)."""
    K = camera.K
    return Pinhole(fx=float(K[0, 0]), fy=float(K[1, 1]), cx=float(K[0, 2]), cy=float(K[1, 2]),
                   width=camera.width, height=camera.height)


def mission_path(scenario: Scenario, mission, default_altitude: float | None = None) -> tuple[
        LegPath, float | None, float]:
    """The ground path of a mission, with its altitude (UAV) and speed.

    Returns
    -------
    path : LegPath
    altitude : float or None
        Height above the origin for a UAV mission.
    speed : float
    """
    if isinstance(mission, OrbitMission | CircleMission):
        c = scenario.center_of(mission)
        alt = getattr(mission, "altitude", None)
        return circle(c, mission.radius, mission.direction), alt, mission.speed
    if isinstance(mission, ArcsMission):
        legs = []
        pos = None
        for leg in mission.legs:
            if isinstance(leg, ArcLegSpec):
                c = scenario.center_of(leg)
                start = pos
                if start is None:
                    start_angle = 0.0
                else:
                    start_angle = math.atan2(start[0] - c[0], start[1] - c[1])
                arc = ArcLeg(center=c, radius=leg.radius, direction=leg.direction,
                             start_bearing=start_angle, sweep=leg.sweep_rad)
                legs.append(arc)
                pos = arc.end_point()
            elif isinstance(leg, StraightLegSpec):
                start = pos if pos is not None else (0.0, 0.0)
                legs.append(StraightLeg(start=tuple(start), end=tuple(leg.to)))
                pos = tuple(leg.to)
        return LegPath(legs, loop=True), getattr(mission, "altitude", default_altitude), \
            mission.speed
    if isinstance(mission, PlannedMission):
        raise ScenarioError("planned missions are resolved by the runner's orbit planner first")
    raise ScenarioError(f"unknown mission kind {type(mission).__name__}")
