"""The onboard orbit planner of a scenario's vehicle: candidates, predicted views, decisions.

This wires :mod:`vehicles.candidates` (where a vehicle can fly and what its camera would see)
to :mod:`fusion.planning` (what that would teach the profiles).  One :class:`PlanningModel`
per run (or per ``plan-coverage`` call) holds what every vehicle knows of the field: the
profiled objects' poses and kinds, the mesh and the consistency model.  Each vehicle decides
alone (:meth:`PlanningModel.decide`) on its own node's fused profiles, plus the announced
intentions of the others as pseudo-information; there is no central planner.

Predicted observation variance
------------------------------
Each predicted view gets the variance of the observation model of :mod:`sensors.observe`,
``area_variance_px(A_px, P_px) * (range / f_px)^4``, with the pixel area ``A_px`` of the
object kind's nominal silhouette area at that direction and range, and a boundary length
``P_px = 4 sqrt(A_px)`` (a square blob; a circle gives 3.5, an elongated blob more).
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from fusion import AngularProfile, Mesh, icosphere, ring
from fusion.planning import GainEvaluator, PredictedViews, best_rate, entropy, with_views
from sensors.observe import area_variance_px
from sim.build import build_camera, build_field, build_mount, pinhole_of
from sim.errors import SimError
from sim.evaluate import DEFAULT_SIGMA_REL_MAX
from sim.scenario import Scenario
from sim.scenario_adaptive import AdaptiveMission
from sim.scenario_vehicles import Uav
from sim.world import WorldObject
from vehicles.aircraft import AircraftLimits, config_for
from vehicles.candidates import (
    OrbitCandidate,
    orbit_candidate,
    predict_lap,
    uav_candidates,
    ugv_candidates,
)
from vehicles.errors import InfeasibleOrbitError
from vehicles.mounts import CameraMount, Pinhole
from vehicles.orbit import plan_orbit

#: Boundary length of a predicted blob, in units of the square root of its pixel area.
PERIMETER_SHAPE = 4.0
#: Default candidate radii of a UGV (m).
UGV_RADII = (8.0, 12.0, 16.0, 20.0, 25.0, 30.0)
#: Default number of UAV candidate radii, from the smallest matched orbit to ``UAV_SPAN`` x it.
UAV_RADII_N = 12
UAV_SPAN = 4.0


def predicted_variance(area_m2: np.ndarray, range_m: np.ndarray, f_px: float) -> np.ndarray:
    """Observation-model variance (m^4) of areas seen at ranges through a focal length (px)."""
    a = np.asarray(area_m2, dtype=float)
    r = np.asarray(range_m, dtype=float)
    scale = (r / f_px) ** 2
    a_px = np.maximum(a / scale, 1.0)
    return area_variance_px(a_px, PERIMETER_SHAPE * np.sqrt(a_px)) * scale * scale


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


def profile_mesh(scenario: Scenario) -> Mesh:
    """The scenario's profile mesh."""
    fz = scenario.fusion
    return icosphere(fz.level) if fz.mesh == "icosphere" else ring(fz.ring_nodes)


class PlanningModel:
    """A scenario's field, objects and vehicles as the planner sees them.

    Parameters
    ----------
    scenario : Scenario
    mesh : Mesh, optional
        Profile mesh (default: the scenario's).
    """

    def __init__(self, scenario: Scenario, mesh: Mesh | None = None) -> None:
        self.scenario = scenario
        self.field, self.ids = build_field(scenario)
        self.mesh = mesh if mesh is not None else profile_mesh(scenario)
        self.objects: dict[str, WorldObject] = {
            name: self.field.by_id(self.ids.objects[name])
            for name in scenario.profiled_object_ids()
        }
        upper = self.mesh.elevation >= 0
        #: mean true area over the upper hemisphere (the coverage and prior scale), m^2
        self.scale = {
            n: float(np.mean(np.abs(o.kind.true_area(self.mesh.nodes[upper]))))
            for n, o in self.objects.items()
        }
        self._centres = np.array([o.centre_enu for o in self.objects.values()])
        self.vehicles = {spec.id: self._vehicle(spec) for spec in scenario.vehicles}

    # ------------------------------------------------------------------ model
    def new_profiles(self) -> dict[str, AngularProfile]:
        """Empty profiles (consistency prior only) of every profiled object."""
        fz = self.scenario.fusion
        return {n: AngularProfile(self.mesh, 1, rc=fz.rc, rc_scaling=fz.rc_scaling,
                                  metadata={"object": n}) for n in self.objects}

    def prior_var(self, name: str, rel: float = 1.0) -> float:
        """Planning prior variance of an object's node states (m^4)."""
        return (rel * self.scale[name]) ** 2

    def coverage_threshold(self, name: str) -> float:
        """Sigma (m^2) at or below which a node counts as covered."""
        return DEFAULT_SIGMA_REL_MAX * self.scale[name]

    def _vehicle(self, spec) -> PlanVehicle:
        sc = self.scenario
        is_uav = isinstance(spec, Uav)
        cam = pinhole_of(build_camera(spec.camera, sc))
        mount = build_mount(spec.mount, ground=not is_uav,
                            camera_height=0.0 if is_uav else spec.camera_height)
        m = spec.mission
        adaptive = isinstance(m, AdaptiveMission)
        wind = tuple(float(x) for x in sc.environment.wind.velocity_enu[:2])
        speed = getattr(m, "speed", None) or (30.0 if is_uav else 3.0)
        limits = config_for(spec.aircraft).limits if is_uav else None
        radii: tuple[float, ...] = ()
        if adaptive and m.radii is not None:
            radii = tuple(float(r) for r in m.radii)
        elif is_uav:
            try:
                r0 = plan_orbit(speed, mount, cam, limits, wind).radius
            except InfeasibleOrbitError as exc:
                raise SimError(f"vehicle {spec.id!r}: no matched orbit to plan from: {exc}") \
                    from exc
            radii = tuple(float(r) for r in np.geomspace(r0, UAV_SPAN * r0, UAV_RADII_N))
        else:
            radii = UGV_RADII
        targets = tuple(m.targets) if adaptive and m.targets else tuple(self.objects)
        return PlanVehicle(
            name=spec.id, kind="uav" if is_uav else "ugv", mount=mount, camera=cam,
            rate_hz=float(spec.camera.trigger.rate_hz), speed=float(speed), wind=wind,
            limits=limits, radii=radii, targets=targets, direction=mount.orbit_direction,
            climb_rate=float(m.climb_rate) if adaptive else 3.0,
            camera_height=0.0 if is_uav else float(spec.camera_height),
            decide_every_s=m.decide_every_s if adaptive else None,
            coordinate=bool(m.coordinate) if adaptive else False,
            prior_sigma_rel=float(m.prior_sigma_rel) if adaptive else 1.0,
        )

    # ------------------------------------------------------------------ candidates and views
    def candidates(self, pv: PlanVehicle, position) -> tuple[list[OrbitCandidate], list[str]]:
        """Every feasible candidate orbit of a vehicle from ``position`` (ENU)."""
        centres = {t: tuple(self.objects[t].centre_enu[:2]) if t in self.objects
                   else self.scenario.object_positions()[t][:2] for t in pv.targets}
        if pv.kind == "uav":
            ground = {t: float(self.scenario.object_positions()[t][2]) for t in pv.targets}
            return uav_candidates(centres, position, pv.speed, pv.mount, pv.camera, pv.radii,
                                  pv.limits, pv.wind, climb_rate=pv.climb_rate,
                                  target_height=ground)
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

    def _ground_z(self, target: str) -> float:
        pos = self.scenario.object_positions()
        return float(pos[target][2]) if target in pos else 0.0

    def _centre_z(self, target: str) -> float:
        return float(self.objects[target].centre_enu[2]) if target in self.objects else 0.0

    def views(self, pv: PlanVehicle, cand: OrbitCandidate, start_bearing: float = 0.0,
              duration: float | None = None) -> dict[str, PredictedViews]:
        """Predicted observations of every profiled object on one lap (or its first
        ``duration`` s) of a candidate."""
        lap = predict_lap(cand, self._centres, pv.mount, pv.camera, pv.rate_hz, pv.wind,
                          start_bearing=start_bearing)
        keep = np.ones(lap.t.size, bool) if duration is None else lap.t < duration
        out = {}
        for j, (name, obj) in enumerate(self.objects.items()):
            sel = lap.visible[:, j] & keep
            if not sel.any():
                continue
            cams = lap.camera_enu[sel]
            d = obj.view_direction(cams)
            rng = np.linalg.norm(cams - obj.centre_enu, axis=1)
            var = predicted_variance(obj.kind.true_area(d), rng, pv.camera.fx)
            out[name] = PredictedViews(d, var)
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
        c0 = time.process_time()
        cands, rejected = self.candidates(pv, position)
        if not cands:
            raise SimError(f"vehicle {pv.name!r}: no feasible candidate orbit at t = {t:.1f} s "
                           f"({len(rejected)} rejected; first: {rejected[:1]})")
        p = np.asarray(position, dtype=float)
        views = [self.views(pv, c, _bearing(c.center, p)) for c in cands]
        total = np.zeros(len(cands))
        for name, prof in profiles.items():
            if name not in self.objects:
                continue
            extra = [it[name] for it in intentions if name in it]
            base = with_views(prof, extra) if extra else prof
            ev = GainEvaluator(base, prior_var=self.prior_var(name, pv.prior_sigma_rel))
            total += ev.gains([v.get(name) for v in views])
        best, rates = best_rate(total, [c.cost_s for c in cands])
        return Decision(t, pv.name, tuple(cands), total, rates, best, views[best],
                        len(rejected), time.process_time() - c0)

    def entropies(self, profiles: Mapping[str, AngularProfile], rel: float = 1.0
                  ) -> dict[str, float]:
        """Planning entropy of each profile (nats, with the weak prior)."""
        return {n: entropy(p, self.prior_var(n, rel)) for n, p in profiles.items()
                if n in self.objects}


def _bearing(center, p: np.ndarray) -> float:
    """Bearing (clockwise from north) of a point seen from a centre."""
    return math.atan2(p[0] - center[0], p[1] - center[1])


def replace_vehicle(pv: PlanVehicle, **changes) -> PlanVehicle:
    """A copy of a vehicle model with some fields changed."""
    return dataclasses.replace(pv, **changes)
