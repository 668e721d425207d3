"""Coverage and entropy of a scenario's missions, predicted before flight.

Coverage of an object is the fraction of its upper-hemisphere mesh nodes (elevation >= 0)
whose posterior sigma is at most 10 % of the object's mean true area over that hemisphere --
the nodes :mod:`sim.evaluate` scores.  Entropy is the Gaussian entropy of the profile with the
planner's weak prior (:func:`fusion.planning.entropy`).

:func:`predict_missions` flies every vehicle's mission on paper, with the same machinery the
adaptive mission uses in the run (:class:`sim.planner.PlanningModel`):

* ``orbit``, ``planned`` (UAV) and ``circle`` (UGV): the one orbit, lap after lap, after the
  transit from the start position;
* ``sweep``: its orbits in order, ``laps_each`` laps each, repeated;
* ``adaptive``: the greedy decisions, each vehicle deciding at the end of its chosen lap (or
  every ``decide_every_s``) on the predicted shared profiles (perfect DDF), with the orbits the
  other vehicles have announced and not finished counted as pseudo-information when
  ``coordinate`` is set.  Vehicles deciding at the same time decide in node-id order, each
  counting those before it: what the run's announce-and-revise rule (:mod:`sim.adaptive`)
  reaches once the higher-priority intentions have arrived (a link's latency later).

Predicted observations are added to predicted profiles (:class:`fusion.AngularProfile`, zero
measurements: only the information matters) and the sigma maps are recovered from them.  The
views are those the planner predicts (:meth:`sim.planner.PlanningModel.views`): in view of the
camera, at the trigger rate, and inside the area calibration's domain (a view the run would
flag ``outside_model`` is never fused there, and not counted here).  The transit itself is
assumed to add no observation (in the runs measured, 1 % of a UAV's fused observations and
5 % of a UGV's fall in a transit).
"""

from __future__ import annotations

import heapq
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from fusion import AngularProfile
from fusion.planning import PredictedViews, planning_factor, with_views
from sim.errors import SimError
from sim.plan import RunPlan, VehiclePlan
from sim.planner import Decision, PlanningModel, PlanVehicle
from vehicles.candidates import OrbitCandidate
from vehicles.paths import ArcLeg

__all__ = [
    "MissionPrediction",
    "band_overlap",
    "coverage_fraction",
    "plot_sigma_maps",
    "predict_missions",
    "run_band_overlap",
]


def coverage_fraction(sigma: np.ndarray, elevation: np.ndarray, threshold: float) -> float:
    """Fraction of upper-hemisphere nodes (elevation >= 0) with ``sigma <= threshold``.

    Parameters
    ----------
    sigma : (N,) float
        Marginal sigma of each node.
    elevation : (N,) float
        Node elevations (rad).
    threshold : float
        Sigma at or below which a node is covered.
    """
    upper = np.asarray(elevation) >= 0
    return float(np.mean(np.asarray(sigma)[upper] <= threshold))


@dataclass
class Segment:
    """One orbit flown (or predicted) by one vehicle."""

    vehicle: str
    t_start: float
    t_end: float
    candidate: OrbitCandidate
    views: dict[str, PredictedViews]
    decision: Decision | None = None
    start_bearing: float = 0.0

    @property
    def n_views(self) -> int:
        """Predicted observations (all objects)."""
        return sum(len(v) for v in self.views.values())


@dataclass
class MissionPrediction:
    """What :func:`predict_missions` predicts."""

    duration: float
    profiles: dict[str, AngularProfile]
    sigma: dict[str, np.ndarray]
    coverage: dict[str, float]
    entropy: dict[str, float]
    segments: list[Segment] = field(default_factory=list)
    entropy_t: list[tuple[float, dict[str, float]]] = field(default_factory=list)

    @property
    def coverage_sum(self) -> float:
        """Coverage summed over the profiled objects."""
        return float(sum(self.coverage.values()))

    def band_overlap(self) -> float | None:
        """Fraction of the flight time two UAVs spend in overlapping elevation bands.

        None with fewer than two UAVs.  Bands are the planner's predicted elevation bands of the
        orbits flown (the transit excluded); the time is the time both are on an orbit.
        """
        return band_overlap([(s.vehicle, s.t_start + s.candidate.transit_s, s.t_end,
                              s.candidate) for s in self.segments])

    def to_dict(self) -> dict:
        """JSON-ready summary."""
        return {
            "duration_s": self.duration,
            "coverage": self.coverage,
            "coverage_sum": self.coverage_sum,
            "entropy_nats": self.entropy,
            "band_overlap": self.band_overlap(),
            "segments": [
                {"vehicle": s.vehicle, "t_start": s.t_start, "t_end": s.t_end,
                 "orbit": s.candidate.to_dict(), "views": s.n_views,
                 "predicted_gain": None if s.decision is None else s.decision.predicted_gain,
                 "candidates": None if s.decision is None else len(s.decision.candidates)}
                for s in self.segments
            ],
        }


def band_overlap(orbits: list[tuple[str, float, float, OrbitCandidate]]) -> float | None:
    """Fraction of the time two UAVs both fly an orbit that they spend in overlapping bands.

    Parameters
    ----------
    orbits : list of (vehicle, t_on, t_end, candidate)
        Each orbit flown, from the end of its transit (``t_on``) to the next decision.

    Returns
    -------
    float or None
        Time both UAVs are on orbits about the same centre object with overlapping elevation
        bands, over the time both are on an orbit; None with fewer than two UAVs.
    """
    uavs = sorted({o[0] for o in orbits if o[3].vehicle == "uav"})
    if len(uavs) < 2:
        return None
    a, b = ([o for o in orbits if o[0] == u] for u in uavs[:2])
    both = over = 0.0
    for _, lo_a, hi_a, ca in a:
        for _, lo_b, hi_b, cb in b:
            lo, hi = max(lo_a, lo_b), min(hi_a, hi_b)
            if hi <= lo:
                continue
            both += hi - lo
            if _bands_overlap(ca, cb):
                over += hi - lo
    return over / both if both > 0 else 0.0


def run_band_overlap(model: PlanningModel, decisions: list[Mapping]) -> float | None:
    """:func:`band_overlap` of a run's decision log (``summary.json`` ``decisions``).

    Each logged UAV orbit is rebuilt with the planner (:meth:`PlanningModel.orbit`, matched
    to its radius, so with the planner's elevation band; the logged height when the matched
    one differs by more than 1 m) and counted from the end of its transit to its ``t_end``.
    """
    orbits = []
    for i, row in enumerate(decisions):
        o = row.get("orbit") or {}
        name = row.get("vehicle")
        if o.get("vehicle") != "uav" or name not in model.vehicles:
            continue
        if row.get("t_end") is None:
            raise SimError(f"decisions[{i}]: no t_end (an unfinished run?)")
        pv = model.vehicles[name]
        cand = model.orbit(pv, o["center"], o["radius"], None, o.get("target", ""))
        if abs(cand.height - o["height"]) > 1.0:
            cand = model.orbit(pv, o["center"], o["radius"], o["height"], o.get("target", ""))
        t_on = float(row["t"]) + float(o.get("transit_s", 0.0))
        orbits.append((name, t_on, float(row["t_end"]), cand))
    return band_overlap(orbits)


def _band(c: OrbitCandidate) -> tuple[float, float]:
    if c.plan is not None:
        return c.plan.elevation_band
    return (c.elevation - math.radians(1.0), c.elevation + math.radians(1.0))


def _bands_overlap(a: OrbitCandidate, b: OrbitCandidate) -> bool:
    """Same object centre and overlapping elevation bands."""
    if a.target != b.target:
        return False
    (a0, a1), (b0, b1) = _band(a), _band(b)
    return a0 <= b1 and b0 <= a1


class _Fixed:
    """A pre-planned schedule of orbits (each with a number of laps), repeated; one orbit:
    lap after lap."""

    def __init__(self, model: PlanningModel, pv: PlanVehicle, orbits: list[tuple[tuple, float,
                 float | None, str]], laps_each: float) -> None:
        self.model, self.pv, self.orbits, self.laps_each = model, pv, orbits, laps_each
        self.i = 0

    def next(self, t, position, profiles, intentions, remaining):
        center, radius, height, target = self.orbits[self.i % len(self.orbits)]
        self.i += 1
        cand = self.model.orbit(self.pv, center, radius, height, target, position)
        return cand, min(cand.transit_s + self.laps_each * cand.lap_s, remaining), None


class _Adaptive:
    def __init__(self, model: PlanningModel, pv: PlanVehicle) -> None:
        self.model, self.pv = model, pv

    def next(self, t, position, profiles, intentions, remaining):
        d = self.model.decide(self.pv, position, t, profiles,
                              intentions if self.pv.coordinate else ())
        c = d.chosen
        span = c.cost_s if self.pv.decide_every_s is None else self.pv.decide_every_s
        return c, min(span, remaining), d


def _schedule(model: PlanningModel, vp: VehiclePlan, pv: PlanVehicle):
    m = vp.mission
    if m.adaptive is not None:
        return _Adaptive(model, pv)
    if m.sweep:
        return _Fixed(model, pv, [(leg.center, leg.radius, alt, "") for leg, alt, _ in m.sweep],
                      m.sweep[0][2])
    leg = m.legs[0]
    if len(m.legs) != 1 or not isinstance(leg, ArcLeg) or math.isfinite(leg.sweep):
        what = f"{m.kind!r} mission" + (" with laps" if m.cycles is not None else "")
        raise SimError(f"vehicle {vp.name!r}: plan-coverage cannot predict a {what} (orbit, "
                       "planned and circle missions without laps, sweep and adaptive missions "
                       "are predicted)")
    return _Fixed(model, pv, [(leg.center, leg.radius, m.altitude, "")], 1.0)


def _end_position(seg: Segment, flown: float) -> np.ndarray:
    """Where a vehicle is after ``flown`` s of a segment (on its circle)."""
    c = seg.candidate
    on = max(flown - c.transit_s, 0.0)
    lam = 1.0 if c.direction == "cw" else -1.0
    b = seg.start_bearing + lam * 2 * math.pi * on / c.lap_s
    z = c.height
    return np.array([c.center[0] + c.radius * math.sin(b), c.center[1] + c.radius * math.cos(b),
                     z])


def predict_missions(plan: RunPlan, duration: float | None = None,
                     model: PlanningModel | None = None,
                     entropy_every_s: float = 10.0) -> MissionPrediction:
    """Predict coverage and entropy of a run's missions before flight.

    Parameters
    ----------
    plan : RunPlan
        The resolved run (``sim.plan.plan_run(scenario)``).
    duration : float, optional
        Flight time (default the scenario's).
    model : PlanningModel, optional
        Reuse a planning model.
    entropy_every_s : float
        Period of the predicted entropy-versus-time samples (s).

    Returns
    -------
    MissionPrediction
    """
    duration = float(plan.duration if duration is None else duration)
    model = model or PlanningModel(plan)
    shared = model.new_profiles()
    sched = {vp.name: _schedule(model, vp, model.vehicles[vp.name]) for vp in plan.vehicles}
    pos = {vp.name: np.asarray(vp.start_enu, dtype=float) for vp in plan.vehicles}
    queue = [(0.0, i, n) for i, n in enumerate(sched)]
    heapq.heapify(queue)
    active: dict[str, Segment] = {}
    segments: list[Segment] = []
    pending: list[Segment] = []  # flown or announced, fused into `shared` at their end
    ent_t: list[tuple[float, dict[str, float]]] = [(0.0, model.entropies(shared))]
    next_ent = entropy_every_s

    def fuse_until(t: float) -> None:
        nonlocal next_ent
        pending.sort(key=lambda s: s.t_end)
        while pending and pending[0].t_end <= t + 1e-9:
            seg = pending.pop(0)
            while next_ent < seg.t_end:
                ent_t.append((next_ent, model.entropies(shared)))
                next_ent += entropy_every_s
            for name, v in seg.views.items():
                shared[name] = with_views(shared[name], [v])

    while queue:
        t, i, name = heapq.heappop(queue)
        if t >= duration - 1e-9:
            continue
        fuse_until(t)
        pv = model.vehicles[name]
        others = [s.views for n, s in active.items() if n != name and s.t_end > t]
        cand, span, dec = sched[name].next(t, pos[name], shared, others, duration - t)
        start_b = math.atan2(pos[name][0] - cand.center[0], pos[name][1] - cand.center[1])
        flight = max(span - cand.transit_s, 0.0)
        views: dict[str, PredictedViews] = {}
        if flight > 0:
            views = model.views(pv, cand, start_b, duration=flight)
        seg = Segment(name, t, t + span, cand, views, dec, start_b)
        segments.append(seg)
        pending.append(seg)
        active[name] = seg
        pos[name] = _end_position(seg, span)
        heapq.heappush(queue, (t + max(span, 1e-3), i, name))
    fuse_until(math.inf)
    while next_ent <= duration + 1e-9:
        ent_t.append((next_ent, model.entropies(shared)))
        next_ent += entropy_every_s
    sigma, cov = {}, {}
    el = model.mesh.elevation
    for name, prof in shared.items():
        f = planning_factor(prof, model.prior_var(name))
        sigma[name] = np.sqrt(f.marginal_variances())
        cov[name] = coverage_fraction(sigma[name], el, model.coverage_threshold(name))
    return MissionPrediction(duration, shared, sigma, cov, model.entropies(shared), segments,
                             ent_t)


def plot_sigma_maps(model: PlanningModel, sigma: Mapping[str, np.ndarray], path: str | Path,
                    title: str = "") -> Path:
    """PNG of the predicted sigma over azimuth x elevation, one panel per object.

    The colour scale of each panel runs to 3x the coverage threshold; the white contour is the
    threshold (inside it: covered).
    """
    from fusion.plots import _plt, grid_directions, interpolate, save_figure

    plt = _plt()
    names = list(sigma)
    az, el, d = grid_directions(180, 90)
    ncol = min(3, len(names))
    nrow = math.ceil(len(names) / ncol)
    fig, axes = plt.subplots(nrow, ncol, figsize=(4.6 * ncol, 2.8 * nrow + 0.5), squeeze=False)
    probe = model.new_profiles()
    for k, name in enumerate(names):
        ax = axes[k // ncol][k % ncol]
        thr = model.coverage_threshold(name)
        s = interpolate(probe[name], np.asarray(sigma[name]), d)
        im = ax.imshow(s, origin="lower", extent=(0, 360, -90, 90), aspect="auto",
                       cmap="magma", vmin=0.0, vmax=3 * thr)
        ax.contour(np.degrees(az), np.degrees(el), s, levels=[thr], colors="white",
                   linewidths=0.8)
        cov = coverage_fraction(sigma[name], model.mesh.elevation, thr)
        ax.set_title(f"{name}: sigma (m^2), coverage {cov:.2f}", fontsize=9)
        ax.set_xlabel("azimuth (deg)")
        ax.set_ylabel("elevation (deg)")
        fig.colorbar(im, ax=ax, shrink=0.85)
    for k in range(len(names), nrow * ncol):
        axes[k // ncol][k % ncol].axis("off")
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return save_figure(fig, path, dpi=90)


def plot_entropy(series: Mapping[str, list[tuple[float, dict[str, float]]]], path: str | Path,
                 title: str = "") -> Path:
    """PNG of entropy against time per object, one line style per series (e.g. mission)."""
    from fusion.plots import _plt, save_figure

    plt = _plt()
    fig, ax = plt.subplots(figsize=(7.5, 4.2))
    styles = ["-", "--", ":", "-."]
    colours = {}
    for k, (label, pts) in enumerate(series.items()):
        if not pts:
            continue
        t = [p[0] for p in pts]
        for name in pts[0][1]:
            c = colours.setdefault(name, f"C{len(colours)}")
            ax.plot(t, [p[1][name] for p in pts], styles[k % len(styles)], color=c,
                    label=f"{name} ({label})")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("entropy (nats, weak prior)")
    ax.legend(fontsize=7, ncol=2)
    if title:
        ax.set_title(title)
    fig.tight_layout()
    return save_figure(fig, path, dpi=90)
