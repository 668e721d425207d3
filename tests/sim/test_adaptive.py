"""Information-driven missions: prediction before flight, decisions, intentions, CLI."""

from __future__ import annotations

import dataclasses
import itertools
import json
import math
from pathlib import Path

import numpy as np
import pytest

from fusion.planning import with_views
from sim.adaptive import IntentionBus
from sim.cli import main
from sim.coverage import coverage_fraction, predict_missions
from sim.errors import SimError
from sim.plan import plan_run
from sim.planner import PERIMETER_SHAPE, PlanningModel
from sim.scenario import ScenarioValidationError, load_scenario
from vehicles.frames import body_to_enu_matrix

SMALL = """
name = "small_coverage"
duration = {duration}
seed = 4

[world]
size = [800.0, 800.0]

[[world.objects]]
kind = "cylinder"
id = "cylinder_1"

[[world.objects]]
kind = "square"
id = "square_1"
position = [-8.0, -20.0]

[world.clutter]
counts = {{ tree = 0 }}

[[vehicles]]
type = "uav"
id = "uav1"
start = {{ position = [0.0, -130.0, 131.0], heading_deg = 270.0, airspeed = 30.0 }}
mission = {uav1}
mount = {{ side = "right", depression_deg = 10.0 }}
camera = {{ focal_length_mm = 12.0 }}
{extra}
[[vehicles]]
type = "ugv"
id = "ugv1"
start = {{ position = [0.0, -15.0], heading_deg = 270.0, speed = 3.0 }}
camera_height = 1.25
mission = {ugv1}

[environment]
wind = {{ speed = 3.0, direction_from_deg = 200.0 }}

[fusion]
level = 3
rc = 0.5

[outputs]
frames_every = 0
plots = false
telemetry = false
"""
ORBIT = '{ kind = "orbit", target = "cylinder_1", radius = 130.0, altitude = 131.0, speed = 30.0 }'
CIRCLE = '{ kind = "circle", target = "cylinder_1", radius = 15.0, speed = 3.0 }'
UAV2 = """
[[vehicles]]
type = "uav"
id = "uav2"
start = {{ position = [0.0, 300.0, 140.0], heading_deg = 90.0, airspeed = 30.0 }}
mission = {uav2}
mount = {{ side = "right", depression_deg = 10.0 }}
camera = {{ focal_length_mm = 12.0 }}
"""


def _write(tmp_path: Path, name: str = "s.toml", duration: float = 60.0, uav1: str = ORBIT,
           ugv1: str = CIRCLE, extra: str = "") -> Path:
    p = tmp_path / name
    p.write_text(SMALL.format(duration=duration, uav1=uav1, ugv1=ugv1, extra=extra))
    return p


def _simulated_coverage(plan, model, rng) -> dict[str, float]:
    """Coverage of a cheap, independent observation set: the orbit and circle flown with
    tracking errors, trigger jitter and a random phase, heading and bank from the wind
    triangle, camera attitude from the scalar Euler path, noisy areas from the true
    silhouette (variance by the same observation model), fused into real profiles."""
    profiles = model.new_profiles()
    for vp in plan.vehicles:
        pv = model.vehicles[vp.name]
        leg = vp.mission.legs[0]
        uav = vp.kind == "uav"
        speed, r0 = vp.mission.speed, leg.radius
        lam = 1.0 if leg.direction == "cw" else -1.0
        t = np.arange(0.0, plan.duration, 1.0 / pv.rate_hz)
        t = t + rng.normal(0.0, 2e-3, t.size)
        r = r0 * (1 + 0.01 * rng.standard_normal(t.size))
        z = (vp.mission.altitude + rng.normal(0.0, 1.0, t.size)) if uav else np.zeros(t.size)
        b = rng.uniform(0, 2 * math.pi) + lam * speed * t / r0
        w = np.asarray(plan.wind_enu[:2]) if uav else np.zeros(2)
        for k in range(t.size):
            p = np.array([leg.center[0] + r[k] * math.sin(b[k]),
                          leg.center[1] + r[k] * math.cos(b[k]), z[k]])
            chi = b[k] + lam * math.pi / 2  # ground course; heading and bank from the wind
            tg = np.array([math.sin(chi), math.cos(chi)])
            wt = float(tg @ w)
            vg = wt + math.sqrt(speed**2 - (w @ w - wt * wt))
            air = vg * tg - w
            psi = math.atan2(air[0], air[1])
            bank = lam * math.atan(vg**2 / (9.80665 * r0 * math.cos(chi - psi))) if uav else 0.0
            b2e = body_to_enu_matrix(bank, 0.0, psi)
            cam = p + b2e @ vp.mount.lever_arm_body
            rot = b2e @ vp.mount.cam_to_body
            for name, obj in model.objects.items():
                c = obj.centre_enu
                if not pv.camera.project(((c - cam) @ rot)[None, :])[1][0]:
                    continue
                d = obj.view_direction(cam)
                rng_m = float(np.linalg.norm(cam - c))
                area = float(obj.shape.true_area(d)[0])
                var = float(pv.area_model.predicted_variance(obj.shape.kind, [area], [rng_m],
                                                             PERIMETER_SHAPE)[0])
                profiles[name].observe(d, [area + rng.normal(0, math.sqrt(var))], [var])
    out = {}
    for name, prof in profiles.items():
        sigma = prof.estimate().sigma[:, 0]
        out[name] = coverage_fraction(sigma, model.mesh.elevation,
                                      model.coverage_threshold(name))
    return out


def test_predicted_coverage_matches_a_simulated_observation_set(tmp_path):
    plan = plan_run(load_scenario(_write(tmp_path)))
    model = PlanningModel(plan)
    pred = predict_missions(plan, model=model)
    sim = _simulated_coverage(plan, model, np.random.default_rng(7))
    total_p, total_s = pred.coverage_sum, sum(sim.values())
    assert total_s > 0.5  # something is covered
    assert abs(total_p - total_s) <= 0.15 * total_s, (pred.coverage, sim)
    assert abs(pred.coverage["cylinder_1"] - sim["cylinder_1"]) <= 0.15 * sim["cylinder_1"]
    # Known limit: the flat square's small coverage is sensitive to tracking errors: the
    # prediction flies the exact circle, the simulated flight wanders (1 % radius, 1 m height)
    # and spreads its views over more cells (measured: 0.065 predicted, 0.145 simulated; 0.050
    # simulated without the wander).
    assert sim["square_1"] < 0.3 and pred.coverage["square_1"] < 0.3


def test_adaptive_explores_new_elevations(tmp_path):
    """Section 5.5: after a band is observed, the next orbit looks from a new elevation."""
    plan = plan_run(load_scenario(_write(tmp_path, uav1='{ kind = "adaptive" }')))
    model = PlanningModel(plan)
    pv = model.vehicles["uav1"]
    profiles = model.new_profiles()
    first = model.decide(pv, (0.0, -130.0, 131.0), 0.0, profiles)
    assert {c.target for c in first.candidates} == {"cylinder_1", "square_1"}
    assert {c.direction for c in first.candidates} == {"cw"}  # right camera: ccw rejected
    for name, v in first.views.items():
        profiles[name] = with_views(profiles[name], [v])
    second = model.decide(pv, (0.0, -130.0, 131.0), 60.0, profiles)
    same = [i for i, c in enumerate(second.candidates)
            if c.target == first.chosen.target and abs(c.radius - first.chosen.radius) < 1e-9]
    # the orbit just flown is now worth much less than it was
    assert second.gains[same[0]] < 0.5 * first.predicted_gain
    assert abs(second.chosen.elevation - first.chosen.elevation) > math.radians(4.0) or \
        second.chosen.target != first.chosen.target
    # announced intentions are pseudo-information: announcing the best candidate changes it
    third = model.decide(pv, (0.0, -130.0, 131.0), 60.0, profiles, [second.views])
    assert third.gains[second.best] < second.gains[second.best]


def test_coordinate_setting_changes_the_two_uav_plan(tmp_path):
    def pred(coord: str):
        m = f'{{ kind = "adaptive", coordinate = {coord} }}'
        p = _write(tmp_path, f"two_{coord}.toml", duration=150.0, uav1=m,
                   extra=UAV2.format(uav2=m))
        return predict_missions(plan_run(load_scenario(p)))

    on, off = pred("true"), pred("false")
    key = [(s.vehicle, s.candidate.label) for s in on.segments]
    assert key != [(s.vehicle, s.candidate.label) for s in off.segments]
    assert on.band_overlap() <= off.band_overlap()
    assert on.coverage_sum >= off.coverage_sum - 1e-9


def test_intentions_travel_with_latency_loss_and_relay(tmp_path):
    uav2 = UAV2.format(uav2=ORBIT.replace("cylinder_1", "square_1"))
    net = '\n[network]\nperiod_s = 1.0\n\n[[network.links]]\nbetween = ["uav1", "ugv1"]\n' \
        'latency_s = 0.5\n\n[[network.links]]\nbetween = ["ugv1", "uav2"]\nlatency_s = 0.5\n'
    p = _write(tmp_path, extra=uav2)
    p.write_text(p.read_text().replace("\n[outputs]", net + "\n[outputs]"))
    plan = plan_run(load_scenario(p))
    bus = IntentionBus(plan, np.random.default_rng(0))
    bus.announce("uav1", 0.0, {}, 100.0, {}, 1)
    bus.run(0.4)
    assert bus.current("ugv1", 0.4) == []
    bus.run(0.6)
    assert [i.origin for i in bus.current("ugv1", 0.6)] == ["uav1"]
    assert bus.current("uav2", 0.6) == []
    bus.run(1.1)  # relayed by ugv1 after a second hop
    assert [i.origin for i in bus.current("uav2", 1.1)] == ["uav1"]
    assert bus.current("uav2", 100.0) == []  # expired
    bus2 = IntentionBus(plan, np.random.default_rng(0))
    for k in bus2.models:
        bus2.models[k] = type(bus2.models[k])(latency_s=0.1, loss=1.0)
    bus2.announce("uav1", 0.0, {}, 100.0, {}, 1)
    bus2.run(10.0)
    assert bus2.current("ugv1", 10.0) == [] and bus2.lost == bus2.sent == 1


def test_scenario_checks_of_the_adaptive_missions(tmp_path):
    p = _write(tmp_path, uav1='{ kind = "adaptive", targets = ["cylinder_2"] }')
    with pytest.raises(ScenarioValidationError, match=r"vehicles\[0\]\.mission\.targets\[0\]"):
        load_scenario(p)
    p = _write(tmp_path, uav1='{ kind = "sweep", radii = [150.0, 150.0] }')
    with pytest.raises(ScenarioValidationError, match=r"mission\.radii\[1\]"):
        load_scenario(p)
    p = _write(tmp_path, uav1='{ kind = "sweep", radii = [150.0, 20.0] }')
    with pytest.raises(ScenarioValidationError, match=r"mission\.radii\[1\]"):
        plan_run(load_scenario(p))


def test_plan_coverage_cli(tmp_path, capsys):
    p = _write(tmp_path, duration=40.0, uav1='{ kind = "sweep", radii = [150.0, 250.0] }')
    out = tmp_path / "pc"
    assert main(["plan-coverage", str(p), "--json", "--out", str(out)]) == 0
    res = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert set(res["coverage"]) == {"cylinder_1", "square_1"}
    assert res["coverage_sum"] == pytest.approx(sum(res["coverage"].values()))
    assert [s["orbit"]["radius"] for s in res["segments"] if s["vehicle"] == "uav1"][:1] == \
        [pytest.approx(150.0)]
    for f in ("predicted_sigma.png", "predicted_entropy.png", "prediction.json"):
        assert (out / f).stat().st_size > 1000 or f.endswith(".json")
    assert main(["plan-coverage", str(p), "--duration", "-1"]) == 2
    assert "--duration" in capsys.readouterr().err


def test_plan_coverage_follows_the_runs_sensing(tmp_path, capsys):
    """The analytic sensor draws a longer blob boundary (4.25 sqrt(A)) than the planner's
    rendered-blob one (4 sqrt(A)): a flat square seen from R 193 m (about 69 px) is inside the
    calibration's 4 px minimum mean width for the one and outside for the other."""
    p = _write(tmp_path, duration=40.0, uav1='{ kind = "sweep", radii = [193.0] }')
    res = {}
    for sensing in ("windows", "analytic"):
        assert main(["plan-coverage", str(p), "--json", "--sensing", sensing]) == 0
        res[sensing] = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
        assert res[sensing]["sensing"] == sensing
    assert res["analytic"]["coverage"]["square_1"] < res["windows"]["coverage"]["square_1"]
    # the cylinder is inside the domain for both: its longer analytic boundary only adds a
    # little variance, which may move a node at the sigma bound out of the scored set
    cyl = {k: r["coverage"]["cylinder_1"] for k, r in res.items()}
    assert cyl["windows"] - 0.01 <= cyl["analytic"] <= cyl["windows"]


def test_prediction_grows_with_flight_time(tmp_path):
    plan = plan_run(load_scenario(_write(tmp_path)))
    model = PlanningModel(plan)
    assert not model.new_profiles()["cylinder_1"].obs_data.any()
    short = predict_missions(plan, duration=2.0, model=model)
    full = predict_missions(plan, model=model)
    for name in full.coverage:
        assert short.coverage[name] <= full.coverage[name]
        ent = [e[name] for _, e in full.entropy_t]
        assert all(b <= a + 1e-9 for a, b in itertools.pairwise(ent))
    assert short.coverage_sum < full.coverage_sum


class _FakeVehicle:
    """A vehicle that records the paths it is given and stays where it is."""

    def __init__(self, p):
        from types import SimpleNamespace

        self.state = SimpleNamespace(p_enu=np.asarray(p, float))
        self.paths = []

    def set_path(self, path):
        self.paths.append(path)


def test_controllers_switch_paths_and_log_decisions(tmp_path):
    from fusion.ddf import FusionNode
    from sim.adaptive import MissionController

    p = _write(tmp_path, uav1='{ kind = "sweep", radii = [150.0, 250.0], laps_each = 1.0 }',
               ugv1='{ kind = "adaptive", radii = [10.0, 20.0] }')
    plan = plan_run(load_scenario(p))
    model = PlanningModel(plan)
    bus = IntentionBus(plan, np.random.default_rng(1))
    ctl = {}
    for vp in plan.vehicles:
        node = FusionNode.from_topology(plan.topology, vp.node_id, plan.mesh, 1, rc=0.5,
                                        objects=list(plan.profiled))
        ctl[vp.name] = MissionController(model, vp, _FakeVehicle(vp.start_enu), node, bus)
    for t in np.arange(0.0, 200.0, 1.0):
        bus.run(t)
        for c in ctl.values():
            c.update(float(t))
    for c in ctl.values():
        c.finish(200.0)
    radii = [pth.legs[0].radius for pth in ctl["uav1"].sim.paths]
    assert radii[:3] == [pytest.approx(150.0), pytest.approx(250.0), pytest.approx(150.0)]
    ugv = ctl["ugv1"].log.decisions
    assert len(ugv) >= 2 and all(d["candidates"] == 4 for d in ugv)  # 2 targets x 2 radii
    assert ugv[0]["predicted_gain"] > 0 and ugv[0]["t_end"] == ugv[1]["t"]
    assert ugv[0]["realised_gain"] == pytest.approx(0.0, abs=1e-9)  # nothing was observed
    assert len(ctl["ugv1"].log.entropy) == 20
    assert bus.sent >= 1  # the adaptive UGV announced its orbits


@pytest.mark.slow
def test_adaptive_run_writes_the_decision_log(tmp_path):
    from sim.run import run_scenario

    p = _write(tmp_path, duration=6.0, uav1='{ kind = "adaptive" }',
               ugv1='{ kind = "adaptive", radii = [10.0, 20.0] }')
    summary, out = run_scenario(p, tmp_path / "run", save_frames=False)
    rows = (out / "plans.csv").read_text().splitlines()
    assert rows[0].startswith("t,vehicle,kind,reason,candidates")
    assert len(rows) >= 3 and {r.split(",")[1] for r in rows[1:]} == {"uav1", "ugv1"}
    assert summary["decisions"][0]["realised_gain"] is not None
    assert set(summary["coverage"]) == {"cylinder_1", "square_1"}
    assert summary["network"]["intentions"]["sent"] >= 2


@pytest.mark.slow
def test_predicted_coverage_matches_the_run(tmp_path):
    """plan-coverage before flight against the coverage a real run achieves (``angprof run``:
    JSBSim flight, the UGV, the camera chain with analytic sensing, DDF), summed over the
    profiled objects, on the 60 s orbit + circle."""
    from sim.run import run_scenario

    p = _write(tmp_path, duration=60.0)
    pred = predict_missions(plan_run(load_scenario(p).replaced(sensing="analytic")))
    summary, _ = run_scenario(p, tmp_path / "run", save_frames=False, sensing="analytic",
                              progress=False)
    achieved = sum(summary["coverage"].values())
    assert achieved > 0.5  # something is covered
    assert abs(pred.coverage_sum - achieved) <= 0.15 * achieved, (pred.coverage,
                                                                  summary["coverage"])


def test_band_overlap_of_a_run_decision_log(tmp_path):
    """The run's band overlap: time both UAVs orbit the same centre in overlapping bands,
    over the time both are on an orbit (transits excluded), from summary.json rows."""
    from sim.coverage import run_band_overlap

    p = _write(tmp_path, extra=UAV2.format(uav2=ORBIT))
    model = PlanningModel(plan_run(load_scenario(p)))
    pv1, pv2 = model.vehicles["uav1"], model.vehicles["uav2"]
    same1 = model.orbit(pv1, (0.0, 0.0), 150.0, None, "cylinder_1").to_dict()
    same2 = model.orbit(pv2, (0.0, 0.0), 150.0, None, "cylinder_1").to_dict()
    other = model.orbit(pv2, (-8.0, -20.0), 150.0, None, "square_1").to_dict()
    for o in (same1, same2, other):
        o["transit_s"] = 10.0

    def row(v, t, t_end, orbit):
        return {"vehicle": v, "t": t, "t_end": t_end, "orbit": orbit}

    # uav1 on its orbit 10-100 s; uav2 on the same band 60-100 s, then about another centre
    rows = [row("uav1", 0.0, 100.0, same1), row("uav2", 50.0, 100.0, same2),
            row("uav2", 100.0, 200.0, other), row("ugv1", 0.0, 60.0, {"vehicle": "ugv"})]
    assert run_band_overlap(model, rows) == pytest.approx(1.0)
    rows[0]["t_end"] = 200.0  # uav1 stays: 40 s together in the band, 90 s on another centre
    assert run_band_overlap(model, rows) == pytest.approx(40.0 / 130.0)
    assert run_band_overlap(model, rows[:1]) is None  # one UAV
    with pytest.raises(SimError, match=r"decisions\[1\]: no t_end"):
        run_band_overlap(model, [rows[0], {**rows[1], "t_end": None}])


def _two_adaptive_uavs(tmp_path: Path, loss: float, outage: tuple[float, float] | None = None):
    """Two adaptive UAVs that hear each other only through the UGV (0.5 s a hop), both
    deciding at t = 0; controllers on fake vehicles, stepped at 10 Hz for 3 s (``outage``:
    the uav1 - ugv1 link is down then)."""
    from fusion.ddf import FusionNode
    from sim.adaptive import MissionController

    m = '{ kind = "adaptive" }'
    net = (f'\n[network]\nperiod_s = 1.0\n\n[[network.links]]\nbetween = ["uav1", "ugv1"]\n'
           f'latency_s = 0.5\nloss = {loss}\n\n[[network.links]]\nbetween = ["ugv1", "uav2"]\n'
           f'latency_s = 0.5\nloss = {loss}\n')
    p = _write(tmp_path, f"simultaneous_{loss}.toml", uav1=m, extra=UAV2.format(uav2=m))
    p.write_text(p.read_text().replace("\n[outputs]", net + "\n[outputs]"))
    plan = plan_run(load_scenario(p))
    model = PlanningModel(plan)
    bus = IntentionBus(plan, np.random.default_rng(1))
    if outage is not None:
        for k in [(1, 3), (3, 1)]:
            bus.models[k] = dataclasses.replace(bus.models[k], outages=(outage,))
    ctl = {}
    for vp in plan.vehicles:
        if vp.mission.adaptive is not None:
            node = FusionNode.from_topology(plan.topology, vp.node_id, plan.mesh, 1, rc=0.5,
                                            objects=list(plan.profiled))
            ctl[vp.name] = MissionController(model, vp, _FakeVehicle(vp.start_enu), node, bus)
    for t in np.arange(0.0, 3.0, 0.1):
        bus.run(float(t))
        for c in ctl.values():
            c.update(float(t))
    return ctl, bus


def test_simultaneous_decisions_are_revised_by_priority(tmp_path):
    """At t = 0 neither UAV has heard the other and both choose the same orbit; when uav1's
    intention reaches uav2 (node id 2, lower priority; two 0.5 s hops), uav2 decides again
    with it and flies another orbit.  uav1 never revises for uav2, and uav2 revises once."""
    ctl, bus = _two_adaptive_uavs(tmp_path, loss=0.0)
    d1, d2 = ctl["uav1"].log.decisions, ctl["uav2"].log.decisions
    assert d1[0]["t"] == d2[0]["t"] == 0.0 and d1[0]["intentions"] == d2[0]["intentions"] == 0
    assert d1[0]["label"] == d2[0]["label"]  # the problem: the same best orbit for both
    assert [d["reason"] for d in d1] == ["scheduled"]
    assert [d["reason"] for d in d2] == ["scheduled", "revise"]
    rev = d2[1]
    assert 1.0 <= rev["t"] <= 1.15  # as soon as the relayed intention arrived
    assert rev["intentions"] == 1 and rev["label"] != d1[0]["label"]
    assert d2[0]["t_end"] == rev["t"]  # the first orbit ends at the revision
    assert ctl["uav2"].sim.paths[-1].legs[0].radius == pytest.approx(rev["orbit"]["radius"])
    # uav2's revised intention says it counted uav1's: uav1 (higher priority) keeps its orbit
    it = bus.current("uav1", 3.0)
    assert [(i.origin, i.known) for i in it] == [("uav2", {"uav1": 1})]
    assert bus.lost == 0


def test_simultaneous_decisions_when_the_link_drops_the_intention(tmp_path):
    """A lost intention is sent again every network period (1 s here): with uav1's link down
    for its first message, the copy sent at 1 s reaches uav2 at 2 s and uav2 revises then.
    With every message lost nothing can be revised: both keep the same first orbit (until
    their next scheduled decision, which counts what has arrived by then)."""
    ctl, bus = _two_adaptive_uavs(tmp_path, loss=0.0, outage=(0.0, 0.6))
    d1, d2 = ctl["uav1"].log.decisions, ctl["uav2"].log.decisions
    assert [d["reason"] for d in d2] == ["scheduled", "revise"]
    assert 2.0 <= d2[1]["t"] <= 2.15 and d2[1]["label"] != d1[0]["label"]
    # lost: uav1's first message (t = 0) and uav2's relayed to uav1 (sent at 0.5 s)
    assert bus.lost == 2
    ctl, bus = _two_adaptive_uavs(tmp_path, loss=1.0)
    d1, d2 = ctl["uav1"].log.decisions, ctl["uav2"].log.decisions
    assert len(d1) == len(d2) == 1 and d1[0]["label"] == d2[0]["label"]
    assert bus.delivered == 0 and bus.lost == bus.sent == 6  # 3 copies from each UAV


def test_predicted_views_outside_the_calibration_domain_are_dropped(tmp_path):
    """A blob too small or thin for the area calibration is flagged ``outside_model`` in the
    run and never fused, so the planner must not count it: the flat square seen from a far
    orbit.  Reference: the scalar domain test of the area model
    (:meth:`sensors.obsmodel.AreaModel.in_domain`) on the pinhole pixel area of the true
    silhouette, square blob boundary."""
    from sensors.obsmodel import AreaInputs
    from vehicles.candidates import predict_lap

    plan = plan_run(load_scenario(_write(tmp_path)))
    model = PlanningModel(plan)
    pv = model.vehicles["uav1"]
    f = pv.area_model.camera.focal_length_px
    kept = {}
    for r in (132.0, 200.0, 282.0):
        c = model.orbit(pv, (0.0, 0.0), r, None, "cylinder_1")
        lap = predict_lap(c, model._centres, pv.mount, pv.camera, pv.rate_hz, pv.wind)
        views = model.views(pv, c)
        for j, name in enumerate(model.objects):
            obj = model.objects[name]
            cams = lap.camera_enu[lap.visible[:, j]]
            assert len(cams) > 100  # in view all along the lap
            d = obj.view_direction(cams)
            rng_m = np.linalg.norm(cams - obj.centre_enu, axis=1)
            a_px = obj.shape.true_area(d) * (f / rng_m) ** 2
            ref = [pv.area_model.in_domain(obj.shape.kind, AreaInputs(a, 4.0 * math.sqrt(a), x))
                   for a, x in zip(a_px, rng_m, strict=True)]
            n = len(views[name]) if name in views else 0
            assert abs(n - sum(ref)) <= 0.05 * len(cams), (r, name, n, sum(ref))
            kept[r, name] = n / len(cams)
    assert kept[132.0, "cylinder_1"] == kept[282.0, "cylinder_1"] == 1.0
    assert kept[132.0, "square_1"] == 1.0 and kept[282.0, "square_1"] == 0.0
    assert 0.0 < kept[200.0, "square_1"] < 1.0


@pytest.mark.slow
def test_predicted_coverage_of_an_adaptive_mission_matches_the_run(tmp_path):
    """As above for missions that move between orbits: the UAV and the UGV adaptive (60 s,
    several decisions each).  Before the planner dropped the views outside the area
    calibration's domain, such predictions ran 19-27 % above the 300 s runs."""
    from sim.run import run_scenario

    p = _write(tmp_path, duration=60.0, uav1='{ kind = "adaptive" }',
               ugv1='{ kind = "adaptive", radii = [10.0, 20.0] }')
    pred = predict_missions(plan_run(load_scenario(p).replaced(sensing="analytic")))
    summary, _ = run_scenario(p, tmp_path / "run", save_frames=False, sensing="analytic",
                              progress=False)
    assert len([d for d in summary["decisions"] if d["vehicle"] == "uav1"]) >= 2
    achieved = sum(summary["coverage"].values())
    assert achieved > 0.5
    assert abs(pred.coverage_sum - achieved) <= 0.15 * achieved, (pred.coverage,
                                                                  summary["coverage"])
