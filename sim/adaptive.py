"""Missions that re-plan in flight: ``adaptive`` (information-driven) and ``sweep``.

:class:`MissionController` runs beside one simulated vehicle.  At each decision point -- the
end of the chosen lap (transit + one lap, as planned), or every ``decide_every_s`` -- it
hands the vehicle a new path mid-flight (:meth:`vehicles.uav.UAV.set_guidance`,
:meth:`vehicles.ugv.UGV.set_path`):

* ``sweep``: the next orbit of the pre-planned list;
* ``adaptive``: the orbit :meth:`sim.planner.PlanningModel.decide` chooses on the vehicle's
  *own node's* fused profiles (which hold the others' information through DDF), plus the
  intentions the other vehicles have announced and that have reached it.  There is no central
  planner.

Intentions (:class:`IntentionBus`) travel over the run's links with each link's latency,
jitter, loss and outages (the same :class:`fusion.ddf.LinkModel` as the DDF messages), relayed
hop by hop along the topology; an intention expires at the end of the announced orbit.  A
vehicle re-sends its current intention every network period (``network.period_s``, as the DDF
messages) until it expires, so that one lost message delays it by a period instead of
dropping it; each copy is relayed at most once by each node, and is delivered only where that
intention has not arrived yet.

Simultaneous decisions (announce and revise, priority by node id).  Two vehicles that decide
before either has heard the other (at t = 0, or within a link's latency, or when an intention
was lost) would both choose the best orbit for the same profiles.  Each intention therefore
carries the sequence numbers of the intentions its decision counted (``known``).  When a
vehicle receives an intention that

* comes from a vehicle of higher priority (lower node id), and
* was decided without the receiver's current intention (``known`` lacks its sequence number),
  and
* is not among those its own current decision counted,

it decides again at once from where it is, with that intention as pseudo-information.  If the
choice is another orbit it flies there and announces it (a ``revise`` decision in the log);
otherwise it keeps its orbit.  A vehicle never revises for a lower-priority one, so the
revisions end (the highest-priority vehicle never revises; each other revises at most once per
intention of each vehicle above it).  Only received intentions trigger a revision: while the
links drop the higher-priority intention (and its re-sent copies), both keep their (possibly
equal) choices.  There is no central planner: the rule uses only what reached the vehicle.

Each decision is logged (time, candidates, chosen orbit, predicted gain, and at the next
decision the realised gain: ``1/2 log(|Y_next| / |Y_now|)`` of the node's fused profiles with
the planner's weak prior, which counts everything the node learnt meanwhile, its own
observations and those arriving by DDF); the entropy of each profile is sampled every
``entropy_every_s``.
"""

from __future__ import annotations

import heapq
import math
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from fusion import AngularProfile
from fusion.ddf import FusionNode, Topology
from fusion.ddf.network import LinkModel
from fusion.planning import PredictedViews, planning_factor
from sim.plan import RunPlan, VehiclePlan
from sim.planner import Decision, PlanningModel
from vehicles.guidance import PathGuidance
from vehicles.paths import circle
from vehicles.uav import UAV
from vehicles.ugv import UGV

__all__ = ["IntentionBus", "MissionController", "controllers_for"]

#: Period of the entropy-versus-time samples (s).
ENTROPY_EVERY_S = 10.0


@dataclass
class _Intention:
    origin: str
    seq: int
    t_sent: float
    expires: float
    views: dict[str, PredictedViews]
    orbit: dict[str, Any]
    known: dict[str, int] = field(default_factory=dict)
    copy: int = 0


class IntentionBus:
    """Announced orbits, flooded along the DDF topology over the links' models.

    Parameters
    ----------
    plan : RunPlan
        Links, topology and vehicles.
    rng : numpy.random.Generator
        Loss and jitter draws.
    """

    def __init__(self, plan: RunPlan, rng: np.random.Generator) -> None:
        self.rng = rng
        self.name_of = {v.node_id: v.name for v in plan.vehicles}
        self.id_of = {v.name: v.node_id for v in plan.vehicles}
        self.models: dict[tuple[int, int], LinkModel] = {}
        for ln in plan.links:
            self.models[(ln.a, ln.b)] = self.models[(ln.b, ln.a)] = ln.model
        self.topology: Topology = plan.topology
        self._queue: list[tuple[float, int, int, int, _Intention]] = []
        self._n = 0
        self.inbox: dict[str, dict[str, _Intention]] = {v.name: {} for v in plan.vehicles}
        #: (origin, seq, copy) each node has relayed (a copy crosses a node once, cycles too)
        self._relayed: dict[str, set[tuple[str, int, int]]] = {v.name: set()
                                                               for v in plan.vehicles}
        #: the latest intention of each vehicle (what :meth:`resend` sends again)
        self._own: dict[str, _Intention] = {}
        self.sent = self.delivered = self.lost = 0

    def _neighbours(self, node: int) -> list[int]:
        return sorted(b for (a, b) in self.models if a == node)

    def _send(self, src: int, dst: int, t: float, it: _Intention) -> None:
        m = self.models[(src, dst)]
        self.sent += 1
        if m.down(t) or self.rng.uniform() < m.loss:
            self.lost += 1
            return
        arrive = t + m.latency_s + (self.rng.uniform(0.0, m.jitter_s) if m.jitter_s else 0.0)
        if m.down(arrive):
            self.lost += 1
            return
        self._n += 1
        heapq.heappush(self._queue, (arrive, self._n, src, dst, it))

    def announce(self, vehicle: str, t: float, views: dict[str, PredictedViews],
                 expires: float, orbit: dict[str, Any], seq: int,
                 known: Mapping[str, int] | None = None) -> None:
        """Broadcast a vehicle's chosen orbit to its neighbours (relayed onwards on arrival).

        ``known``: origin -> sequence number of the others' intentions the decision counted.
        """
        it = _Intention(vehicle, seq, t, expires, views, orbit, dict(known or {}))
        self._own[vehicle] = it
        self._broadcast(it, t)

    def resend(self, vehicle: str, t: float) -> bool:
        """Send a vehicle's latest intention again if it has not expired (False: nothing sent)."""
        it = self._own.get(vehicle)
        if it is None or it.expires <= t:
            return False
        it = replace(it, copy=it.copy + 1)
        self._own[vehicle] = it
        self._broadcast(it, t)
        return True

    def _broadcast(self, it: _Intention, t: float) -> None:
        src = self.id_of[it.origin]
        for dst in self._neighbours(src):
            self._send(src, dst, t, it)

    def run(self, t: float) -> None:
        """Deliver everything due by ``t``; each receiver relays a new intention onwards."""
        while self._queue and self._queue[0][0] <= t:
            arrive, _, src, dst, it = heapq.heappop(self._queue)
            name = self.name_of[dst]
            key = (it.origin, it.seq, it.copy)
            if name == it.origin or key in self._relayed[name]:
                continue
            self._relayed[name].add(key)
            box = self.inbox[name]
            old = box.get(it.origin)
            if old is None or old.seq < it.seq:
                box[it.origin] = it
                self.delivered += 1
            for nxt in self._neighbours(dst):
                if nxt != src:
                    self._send(dst, nxt, arrive, it)

    def current(self, vehicle: str, t: float) -> list[_Intention]:
        """The unexpired intentions of the others that have reached ``vehicle`` by ``t``."""
        return [it for it in self.inbox[vehicle].values() if it.expires > t]


@dataclass
class _Log:
    decisions: list[dict[str, Any]] = field(default_factory=list)
    entropy: list[tuple[float, dict[str, float]]] = field(default_factory=list)


class MissionController:
    """Re-plans one vehicle's mission at its decision points (see the module notes).

    Parameters
    ----------
    model : PlanningModel
    vehicle : VehiclePlan
    sim : UAV or UGV
        The simulated vehicle (its guidance / path is replaced).
    node : FusionNode
        The vehicle's own fusion node.
    bus : IntentionBus
    """

    def __init__(self, model: PlanningModel, vehicle: VehiclePlan, sim: UAV | UGV,
                 node: FusionNode, bus: IntentionBus) -> None:
        self.model = model
        self.vp = vehicle
        self.pv = model.vehicles[vehicle.name]
        self.sim = sim
        self.node = node
        self.bus = bus
        self.kind = "adaptive" if vehicle.mission.adaptive is not None else "sweep"
        self.next_t = 0.0
        self.next_entropy = 0.0
        period = float(model.plan.network_period_s)
        self.resend_every = period if period > 0 else math.inf
        self.next_resend = math.inf
        self.seq = 0
        self.sweep_i = 0 if self.kind == "sweep" else -1
        self.log = _Log()
        self._last: dict[str, Any] | None = None
        self._last_logdet: dict[str, float] | None = None
        self._counted: dict[str, int] = {}  # origin -> seq counted by the current decision
        self._current: dict[str, Any] | None = None  # the orbit flown (to_dict)
        self.revisions = 0

    # ------------------------------------------------------------------ profiles
    def profiles(self) -> dict[str, AngularProfile]:
        """The node's fused profiles of the profiled objects."""
        out = {}
        held = set(self.node.object_ids)
        for name, oid in self.model.object_ids.items():
            if oid in held:
                out[name] = self.node.fused_profile(oid)[0]
            else:
                out[name] = self.model.new_profiles()[name]
        return out

    def _logdets(self, profiles: Mapping[str, AngularProfile]) -> dict[str, float]:
        rel = self.pv.prior_sigma_rel
        return {n: planning_factor(p, self.model.prior_var(n, rel)).logdet()
                for n, p in profiles.items()}

    # ------------------------------------------------------------------ the loop
    def update(self, t: float) -> None:
        """Called every tick after the vehicles stepped: sample entropy, decide when due."""
        if t + 1e-9 >= self.next_entropy:
            ld = self._logdets(self.profiles())
            d = self.model.mesh.N
            ent = {n: 0.5 * (d * math.log(2 * math.pi * math.e) - v) for n, v in ld.items()}
            self.log.entropy.append((t, ent))
            self.next_entropy += ENTROPY_EVERY_S
        if t + 1e-9 >= self.next_resend:
            self.next_resend = t + self.resend_every if self.bus.resend(self.vp.name, t) \
                else math.inf
        if t + 1e-9 < self.next_t:
            if self._must_revise(t):
                self._decide(t, revise=True)
            return
        state = self.sim.state
        pos = np.asarray(state.p_enu, dtype=float)
        if self.kind == "sweep":
            leg, alt, laps = self.vp.mission.sweep[self.sweep_i % len(self.vp.mission.sweep)]
            self.sweep_i += 1
            cand = self.model.orbit(self.pv, leg.center, leg.radius, alt, "", pos)
            self._fly(cand.center, cand.radius, alt)
            self.next_t = t + cand.transit_s + laps * cand.lap_s
            self._record(t, None, cand, 0)
            return
        self._decide(t)

    def _must_revise(self, t: float) -> bool:
        """A received intention of a higher-priority vehicle that was decided without this
        vehicle's current intention and that its current decision did not count (module
        notes)."""
        if self.kind != "adaptive" or not self.pv.coordinate or self._current is None:
            return False
        me, my_id = self.vp.name, self.vp.node_id
        for it in self.bus.current(me, t):
            if (self.bus.id_of[it.origin] < my_id and it.known.get(me) != self.seq
                    and self._counted.get(it.origin) != it.seq):
                return True
        return False

    def _decide(self, t: float, revise: bool = False) -> None:
        """One adaptive decision (``revise``: between scheduled ones; keeps an unchanged
        orbit and its schedule)."""
        pos = np.asarray(self.sim.state.p_enu, dtype=float)
        profiles = self.profiles()
        current = self.bus.current(self.vp.name, t) if self.pv.coordinate else []
        dec = self.model.decide(self.pv, pos, t, profiles, [it.views for it in current])
        self._counted = {it.origin: it.seq for it in current}
        c = dec.chosen
        if revise and _same_orbit(c.to_dict(), self._current):
            return
        span = c.cost_s if self.pv.decide_every_s is None else self.pv.decide_every_s
        self._fly(c.center, c.radius, c.height if self.pv.kind == "uav" else None)
        self._current = c.to_dict()
        self.next_t = t + span
        self.revisions += revise
        if self.pv.coordinate:
            self.seq += 1
            self.bus.announce(self.vp.name, t, dec.views, t + c.cost_s, c.to_dict(), self.seq,
                              self._counted)
            self.next_resend = t + self.resend_every
        self._record(t, dec, c, len(current), profiles, "revise" if revise else "scheduled")

    def _fly(self, center, radius: float, altitude: float | None) -> None:
        path = circle(tuple(center), radius, self.pv.direction)
        if isinstance(self.sim, UAV):
            self.sim.set_guidance(PathGuidance(path, altitude, self.pv.speed))
        else:
            self.sim.set_path(path)

    def _record(self, t: float, dec: Decision | None, cand, n_int: int,
                profiles: Mapping[str, AngularProfile] | None = None,
                reason: str = "scheduled") -> None:
        ld = self._logdets(profiles if profiles is not None else self.profiles())
        if self._last is not None and self._last_logdet is not None:
            self._last["realised_gain"] = float(sum(
                0.5 * (ld[n] - self._last_logdet[n]) for n in ld))
            self._last["t_end"] = t
        row: dict[str, Any] = {
            "t": t, "vehicle": self.vp.name, "kind": self.kind,
            "candidates": 0 if dec is None else len(dec.candidates),
            "rejected": 0 if dec is None else dec.rejected,
            "intentions": n_int, "reason": reason,
            "orbit": cand.to_dict(), "label": cand.label,
            "predicted_gain": None if dec is None else dec.predicted_gain,
            "predicted_rate": None if dec is None else float(dec.rates[dec.best]),
            "realised_gain": None, "t_end": None,
            "decision_cpu_s": None if dec is None else dec.decision_s,
        }
        self.log.decisions.append(row)
        self._last, self._last_logdet = row, ld

    def finish(self, t: float) -> None:
        """Close the last decision's realised gain at the end of the run."""
        if self._last is not None and self._last_logdet is not None:
            ld = self._logdets(self.profiles())
            self._last["realised_gain"] = float(sum(
                0.5 * (ld[n] - self._last_logdet[n]) for n in ld))
            self._last["t_end"] = t


def _same_orbit(a: Mapping[str, Any], b: Mapping[str, Any] | None) -> bool:
    """Same centre object, centre, radius, height and sense (planner candidates' dicts)."""
    if b is None:
        return False
    return (a.get("target") == b.get("target") and a.get("direction") == b.get("direction")
            and all(abs(float(x) - float(y)) <= 1e-6 for x, y in
                    zip([*a["center"], a["radius"], a["height"]],
                        [*b["center"], b["radius"], b["height"]], strict=True)))


def controllers_for(plan: RunPlan, sims: Mapping[str, UAV | UGV],
                    nodes: Mapping[str, FusionNode], rng: np.random.Generator
                    ) -> tuple[list[MissionController], IntentionBus | None]:
    """Controllers of the run's adaptive and sweep missions (none: an empty list)."""
    wanted = [v for v in plan.vehicles
              if (v.mission.adaptive is not None or v.mission.sweep) and v.name in sims]
    if not wanted:
        return [], None
    model = PlanningModel(plan)
    bus = IntentionBus(plan, rng)
    return [MissionController(model, v, sims[v.name], nodes[v.name], bus) for v in wanted], bus
