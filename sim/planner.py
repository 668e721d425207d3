"""The onboard orbit planner of a scenario's vehicle: candidates, predicted views, decisions.

This wires :mod:`vehicles.candidates` (where a vehicle can fly and what its camera would see)
to :mod:`fusion.planning` (what that would teach the profiles).  One :class:`PlanningModel`
per run (or per ``plan-coverage`` call) holds what every vehicle knows of the field: the
profiled objects' poses and kinds, the mesh and the consistency model.  Each vehicle decides
alone (:meth:`PlanningModel.decide`) on its own node's fused profiles, plus the announced
intentions of the others as pseudo-information; there is no central planner.

Predicted observation variance
------------------------------
Each predicted view gets the variance of the camera's calibrated area model
(:meth:`sensors.obsmodel.AreaModel.predicted_variance`), with the pixel area of the object
kind's nominal silhouette area at that direction and range, and a boundary length
``P_px = k sqrt(A_px)``: ``k = 4`` (a square blob; a circle gives 3.5, an elongated blob more)
for rendered sensing, and for ``sensing = "analytic"`` the analytic sensor's own boundary
(``sensors.analytic.PERIMETER_FACTOR`` x a disc's, ``k = 4.25``).  A view
whose predicted blob falls outside the calibration's domain
(:meth:`sensors.obsmodel.AreaModel.predicted_in_domain`: too few pixels or too thin, as a far
flat square) is dropped: the run flags such an observation ``outside_model`` and never fuses it.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from threadpoolctl import threadpool_limits

from fusion import AngularProfile
from fusion.planning import GainEvaluator, PredictedViews, best_rate, entropy, with_views
from sensors.obsmodel import AreaModel, relative_exposure
from sensors.trigger import frame_exposure_s
from sim.calibrate import area_model_for
from sim.errors import SimError
from sim.evaluate import DEFAULT_SIGMA_REL_MAX
from sim.mission import pinhole_of
from sim.plan import RunPlan, VehiclePlan
from sim.world import PlacedObject
from vehicles.aircraft import AircraftLimits, config_for
from vehicles.candidates import (
    OrbitCandidate,
    orbit_candidate,
    plan_radii,
    predict_lap,
    predict_laps,
    uav_candidates,
    ugv_candidates,
)
from vehicles.errors import InfeasibleOrbitError
from vehicles.mounts import CameraMount, Pinhole
from vehicles.orbit import plan_orbit

#: Boundary length of a predicted blob, in units of the square root of its pixel area.
PERIMETER_SHAPE = 4.0
#: Azimuth x elevation cells of the nominal-area lookup table (2 degrees).
AREA_TABLE_AZ, AREA_TABLE_EL = 180, 90
#: Default candidate radii of a UGV (m).
UGV_RADII = (8.0, 12.0, 16.0, 20.0, 25.0, 30.0)
#: Default number of UAV candidate radii, from the smallest matched orbit to ``UAV_SPAN`` x it.
UAV_RADII_N = 12
UAV_SPAN = 4.0


def perimeter_shape(sensing: str) -> float:
    """Boundary length of a predicted blob over the square root of its pixel area, for a
    run's sensing mode (module notes)."""
    if sensing == "analytic":
        from sensors.analytic import PERIMETER_FACTOR

        return PERIMETER_FACTOR * 2.0 * math.sqrt(math.pi)
    return PERIMETER_SHAPE


@dataclass(frozen=True)
class PlanVehicle:
    """What the planner knows of one vehicle (SI units)."""

    name: str
    kind: str
    mount: CameraMount
    camera: Pinhole
    rate_hz: float
    speed: float
    wind: tuple[float, float]
    limits: AircraftLimits | None
    radii: tuple[float, ...]
    targets: tuple[str, ...]
    direction: str
    climb_rate: float = 3.0
    camera_height: float = 0.0
    decide_every_s: float | None = None
    coordinate: bool = True
    prior_sigma_rel: float = 1.0
    area_model: AreaModel | None = None
    exposure: float = 1.0
    """Relative exposure of the camera (:func:`sensors.obsmodel.relative_exposure`)."""
    light: float = 1.0
    """The scene's light on level ground (:attr:`sensors.render.Lighting.level_light`)."""


@dataclass(frozen=True)
class Decision:
    """One decision of one vehicle.

    Attributes
    ----------
    t : float
        Simulation time (s).
    vehicle : str
    candidates : tuple of OrbitCandidate
    gains : (m,) float
        Expected gain of each candidate (nats, summed over objects).
    rates : (m,) float
        Gain per second.
    best : int
    views : dict
        Object -> predicted views of the chosen candidate.
    rejected : int
        Infeasible combinations.
    decision_s : float
        CPU time of the decision (s).
    """

    t: float
    vehicle: str
    candidates: tuple[OrbitCandidate, ...]
    gains: np.ndarray
    rates: np.ndarray
    best: int
    views: dict[str, PredictedViews]
    rejected: int
    decision_s: float

    @property
    def chosen(self) -> OrbitCandidate:
        """The chosen candidate."""
        return self.candidates[self.best]

    @property
    def predicted_gain(self) -> float:
        """Expected gain of the chosen candidate (nats)."""
        return float(self.gains[self.best])


class PlanningModel:
    """A run's field, objects and vehicles as the onboard planners see them.

    Parameters
    ----------
    plan : RunPlan
        The resolved run (field, mesh, fusion settings, vehicles and their missions).
    """

    def __init__(self, plan: RunPlan) -> None:
        if not isinstance(plan, RunPlan):
            raise SimError(f"PlanningModel: expected a sim.plan.RunPlan, got {type(plan).__name__}")
        self.plan = plan
        self.mesh = plan.mesh
        self.objects: dict[str, PlacedObject] = {
            name: plan.field.by_id(oid) for oid, name in plan.profiled.items()
        }
        self.object_ids = {name: oid for oid, name in plan.profiled.items()}
        #: boundary of a predicted blob over sqrt(pixel area), for the run's sensing
        self.perimeter_shape = perimeter_shape(plan.sensing)
        upper = self.mesh.elevation >= 0
        #: nominal silhouette area of each object at the mesh nodes (m^2), interpolated
        #: barycentrically for the predicted variances
        self.node_area = {n: np.abs(np.asarray(o.shape.true_area(self.mesh.nodes), float))
                          for n, o in self.objects.items()}
        #: mean true area over the upper hemisphere (the coverage and prior scale), m^2
        self.scale = {n: float(np.mean(a[upper])) for n, a in self.node_area.items()}
        self._area_table: dict[str, np.ndarray] | None = None
        self._plans: dict[tuple, dict] = {}  # matched orbits per vehicle settings
        self._centres = np.array([o.centre_enu for o in self.objects.values()]).reshape(-1, 3)
        self.vehicles = {vp.name: self._vehicle(vp) for vp in plan.vehicles}

    # ------------------------------------------------------------------ model
    def new_profiles(self) -> dict[str, AngularProfile]:
        """Empty profiles (consistency prior only) of every profiled object."""
        fz = self.plan.fusion
        return {n: AngularProfile(self.mesh, 1, rc=fz.rc, rc_scaling=fz.rc_scaling,
                                  metadata={"object": n}) for n in self.objects}

    def nominal_area(self, name: str, directions: np.ndarray) -> np.ndarray:
        """Nominal silhouette area (m^2) of an object from directions (m, 3), object frame.

        Looked up on a 2-degree azimuth x elevation table of the node areas interpolated over
        the mesh (built once), nearest cell.
        """
        if self._area_table is None:
            from fusion.plots import grid_directions

            _, _, g = grid_directions(AREA_TABLE_AZ, AREA_TABLE_EL)
            flat = g.reshape(-1, 3)
            if self.mesh.faces is None and self.mesh.kind != "ring":
                tab = {n: a[self.mesh.nearest(flat)] for n, a in self.node_area.items()}
            else:
                idx, w = self.mesh.barycentric(flat)
                tab = {n: (a[idx] * w).sum(axis=1) for n, a in self.node_area.items()}
            self._area_table = {n: t.reshape(g.shape[:2]) for n, t in tab.items()}
        d = np.asarray(directions, dtype=float)
        az = np.mod(np.arctan2(d[:, 1], d[:, 0]), 2 * np.pi)
        el = np.arcsin(np.clip(d[:, 2], -1.0, 1.0))
        i = np.clip(((el + np.pi / 2) / np.pi * AREA_TABLE_EL).astype(int), 0, AREA_TABLE_EL - 1)
        j = np.clip((az / (2 * np.pi) * AREA_TABLE_AZ).astype(int), 0, AREA_TABLE_AZ - 1)
        return self._area_table[name][i, j]

    def prior_var(self, name: str, rel: float = 1.0) -> float:
        """Planning prior variance of an object's node states (m^4)."""
        return (rel * self.scale[name]) ** 2

    def coverage_threshold(self, name: str) -> float:
        """Sigma (m^2) at or below which a node counts as covered."""
        return DEFAULT_SIGMA_REL_MAX * self.scale[name]

    def _vehicle(self, vp: VehiclePlan) -> PlanVehicle:
        is_uav = vp.kind == "uav"
        cam = pinhole_of(vp.camera)
        m = vp.mission
        a = dict(m.adaptive) if m.adaptive is not None else {}
        wind = (float(self.plan.wind_enu[0]), float(self.plan.wind_enu[1]))
        limits = config_for(vp.aircraft).limits if is_uav else None
        if a.get("radii"):
            radii = tuple(float(r) for r in a["radii"])
        elif is_uav:
            try:
                r0 = plan_orbit(m.speed, vp.mount, cam, limits, wind).radius
            except InfeasibleOrbitError as exc:
                raise SimError(f"vehicle {vp.name!r}: no matched orbit to plan from: {exc}") \
                    from exc
            radii = tuple(float(r) for r in np.geomspace(r0, UAV_SPAN * r0, UAV_RADII_N))
        else:
            radii = UGV_RADII
        height = 0.0 if is_uav else -float(vp.mount.lever_arm_body[2])
        return PlanVehicle(
            name=vp.name, kind=vp.kind, mount=vp.mount, camera=cam,
            rate_hz=float(vp.trigger.rate_hz), speed=float(m.speed), wind=wind,
            limits=limits, radii=radii,
            targets=tuple(a.get("targets") or self.objects), direction=vp.mount.orbit_direction,
            climb_rate=float(a.get("climb_rate", 3.0)), camera_height=height,
            decide_every_s=a.get("decide_every_s"), coordinate=bool(a.get("coordinate", False)),
            prior_sigma_rel=float(a.get("prior_sigma_rel", 1.0)),
            area_model=area_model_for(vp.camera),
            exposure=relative_exposure(vp.settings, frame_exposure_s(vp.trigger, vp.settings)),
            light=self.plan.lighting.level_light,
        )

    # ------------------------------------------------------------------ candidates and views
    def candidates(self, pv: PlanVehicle, position) -> tuple[list[OrbitCandidate], list[str]]:
        """Every feasible candidate orbit of a vehicle from ``position`` (ENU)."""
        centres = {t: self._position(t)[:2] for t in pv.targets}
        if pv.kind == "uav":
            ground = {t: float(self._position(t)[2]) for t in pv.targets}
            key = (pv.name, pv.radii, pv.speed, pv.wind)
            if key not in self._plans:
                self._plans[key] = plan_radii(pv.radii, pv.speed, pv.mount, pv.camera,
                                              pv.limits, pv.wind)
            return uav_candidates(centres, position, pv.speed, pv.mount, pv.camera, pv.radii,
                                  pv.limits, pv.wind, climb_rate=pv.climb_rate,
                                  target_height=ground, plans=self._plans[key])
        zc = {t: float(self.objects[t].centre_enu[2]) if t in self.objects else 0.0
              for t in pv.targets}
        return ugv_candidates(centres, position, pv.speed, pv.radii, pv.camera_height,
                              pv.direction, zc)

    def orbit(self, pv: PlanVehicle, center, radius: float, height: float | None,
              target: str = "", position=None) -> OrbitCandidate:
        """The candidate of a fixed mission's orbit (height None: matched by the planner).

        ``height`` is the altitude above the origin (UAV); a UGV drives at its camera height.
        """
        pos = position if position is not None else (center[0], center[1] + radius, 0.0)
        if pv.kind == "ugv":
            c, _ = ugv_candidates({target: center}, pos, pv.speed, [radius], pv.camera_height,
                                  pv.direction, {target: self._centre_z(target)},
                                  min_radius=0.0)
            return c[0]
        plan = None
        zt = self._ground_z(target)
        if height is None:
            try:
                plan = plan_orbit(pv.speed, pv.mount, pv.camera, pv.limits, pv.wind,
                                  radius=radius)
            except InfeasibleOrbitError as exc:
                raise SimError(f"vehicle {pv.name!r}: orbit of radius {radius:g} m: {exc}") \
                    from exc
            height = plan.height + zt
        return orbit_candidate(target, center, radius, height, pv.direction, pv.speed, pos,
                               pv.wind, pv.climb_rate, plan, zt)

    def _position(self, target: str) -> tuple[float, float, float]:
        """Footprint position (ENU) of a declared object."""
        oid = self.plan.ids.objects.get(target)
        if oid is None:
            raise SimError(f"no object {target!r}; the field has {sorted(self.plan.ids.objects)}")
        return tuple(float(x) for x in self.plan.field.by_id(oid).position_enu)

    def _ground_z(self, target: str) -> float:
        return self._position(target)[2] if target else 0.0

    def _centre_z(self, target: str) -> float:
        return float(self.objects[target].centre_enu[2]) if target in self.objects else 0.0

    def views(self, pv: PlanVehicle, cand: OrbitCandidate, start_bearing: float = 0.0,
              duration: float | None = None) -> dict[str, PredictedViews]:
        """Predicted observations of every profiled object on one lap (or ``duration`` s of
        laps) of a candidate."""
        lap = predict_lap(cand, self._centres, pv.mount, pv.camera, pv.rate_hz, pv.wind,
                          start_bearing=start_bearing, duration=duration)
        out = {}
        for j, name in enumerate(self.objects):
            sel = lap.visible[:, j]
            if not sel.any():
                continue
            d, var, keep = self._object_views(pv, name, lap.camera_enu[sel])
            if keep.any():
                out[name] = PredictedViews(d[keep], var[keep])
        return out

    def _object_views(self, pv: PlanVehicle, name: str, cams: np.ndarray
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Directions (m, 3), predicted variances (m,) and in-domain flags (m,) of one object
        from camera positions (m, 3)."""
        obj = self.objects[name]
        d = obj.view_direction(cams)
        off = cams - obj.centre_enu
        rng = np.sqrt(np.einsum("ij,ij->i", off, off))
        area = self.nominal_area(name, d)
        kind = obj.shape.kind
        k = self.perimeter_shape
        return (d, pv.area_model.predicted_variance(kind, area, rng, k, exposure=pv.exposure,
                                                    light=pv.light),
                pv.area_model.predicted_in_domain(kind, area, rng, k))

    def packed_views(self, pv: PlanVehicle, cands: Sequence[OrbitCandidate],
                     bearings: Sequence[float]) -> dict[str, tuple[np.ndarray, ...]]:
        """One lap of predicted views of many candidates, packed per object.

        Returns
        -------
        dict
            Object -> ``(directions (M, 3), variance (M,), counts (m,))``: candidate ``c``'s
            views of the object are the next ``counts[c]`` rows (see
            :meth:`fusion.planning.GainEvaluator.gains_packed`).
        """
        laps = predict_laps(cands, self._centres, pv.mount, pv.camera, pv.rate_hz, pv.wind,
                            start_bearings=bearings)
        owner = np.repeat(np.arange(len(cands)), laps.counts)
        out = {}
        for j, name in enumerate(self.objects):
            sel = laps.visible[:, j]
            d, var, keep = self._object_views(pv, name, laps.camera_enu[sel])
            out[name] = (d[keep], var[keep], np.bincount(owner[sel][keep], minlength=len(cands)))
        return out

    # ------------------------------------------------------------------ decisions
    def decide(
        self,
        pv: PlanVehicle,
        position,
        t: float,
        profiles: Mapping[str, AngularProfile],
        intentions: Sequence[Mapping[str, PredictedViews]] = (),
    ) -> Decision:
        """Choose the next orbit by expected gain per second (one vehicle, its own profiles).

        Parameters
        ----------
        pv : PlanVehicle
        position : (3,) float
            Where the vehicle is now (ENU).
        t : float
            Simulation time.
        profiles : mapping object -> AngularProfile
            The vehicle node's fused profiles (not modified).
        intentions : sequence of mappings object -> PredictedViews
            Announced observations of other vehicles (pseudo-information).

        Returns
        -------
        Decision
        """
        # small arrays throughout: one BLAS thread (a pool's spinning threads cost more CPU
        # than they save here, and the run's other work goes on beside the decision)
        with threadpool_limits(limits=1, user_api="blas"):
            return self._decide(pv, position, t, profiles, intentions)

    def _decide(self, pv, position, t, profiles, intentions) -> Decision:
        c0 = time.process_time()
        cands, rejected = self.candidates(pv, position)
        if not cands:
            raise SimError(f"vehicle {pv.name!r}: no feasible candidate orbit at t = {t:.1f} s "
                           f"({len(rejected)} rejected; first: {rejected[:1]})")
        p = np.asarray(position, dtype=float)
        packed = self.packed_views(pv, cands, [_bearing(c.center, p) for c in cands])
        total = np.zeros(len(cands))
        for name, prof in profiles.items():
            if name not in self.objects:
                continue
            extra = [it[name] for it in intentions if name in it]
            base = with_views(prof, extra) if extra else prof
            ev = GainEvaluator(base, prior_var=self.prior_var(name, pv.prior_sigma_rel))
            total += ev.gains_packed(*packed[name])
        best, rates = best_rate(total, [c.cost_s for c in cands])
        chosen = {}
        for name, (d, var, counts) in packed.items():
            if counts[best]:
                s0 = int(counts[:best].sum())
                chosen[name] = PredictedViews(d[s0 : s0 + counts[best]],
                                              var[s0 : s0 + counts[best]])
        return Decision(t, pv.name, tuple(cands), total, rates, best, chosen,
                        len(rejected), time.process_time() - c0)

    def entropies(self, profiles: Mapping[str, AngularProfile], rel: float = 1.0
                  ) -> dict[str, float]:
        """Planning entropy of each profile (nats, with the weak prior)."""
        return {n: entropy(p, self.prior_var(n, rel)) for n, p in profiles.items()
                if n in self.objects}


def _bearing(center, p: np.ndarray) -> float:
    """Bearing (clockwise from north) of a point seen from a centre."""
    return math.atan2(p[0] - center[0], p[1] - center[1])
