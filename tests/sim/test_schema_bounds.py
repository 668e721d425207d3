"""Every value the schema accepts either runs or is refused by the check with its key path.

The test walks the JSON Schema: for each model (``$defs``) it places the model in a small base
scenario and, for every numeric bound of every key (``minimum``, ``maximum``,
``exclusiveMinimum``, ``exclusiveMaximum``), sets the key to the bound (or just inside an
exclusive one). The scenario must then either be refused by validation or by the scenario
check (:func:`sim.plan.check_scenario`) with a problem at the key's path (or at the table it
belongs to), or resolve and start: each vehicle's pose source steps, its trigger fires, its
camera projects and segments, the fusion nodes and the network are built and run.
"""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest

from fusion.ddf import FusionNode, Network
from sensors.segment import Segmenter
from sensors.trigger import HardwareTrigger
from sim.plan import check_scenario
from sim.poses import dynamics_poses
from sim.scenario import ScenarioValidationError, scenario_json_schema, validate_scenario

BASE = {
    "name": "bounds",
    "duration": 5.0,
    "world": {"size": [600.0, 600.0],
              "objects": [{"kind": "cylinder", "id": "cyl"}]},
    "vehicles": [
        {"type": "uav", "id": "uav1", "start": {"position": [0.0, -130.0, 131.0],
                                                "heading_deg": 270.0},
         "mission": {"target": "cyl"}},
        {"type": "ugv", "id": "ugv1", "mission": {"target": "cyl"}},
    ],
}
ARCS = {"kind": "arcs", "legs": [
    {"kind": "arc", "target": "cyl", "radius": 130.0, "sweep_deg": 150.0},
    {"kind": "straight", "to": [300.0, 0.0]}]}

#: Where each model of the schema sits in a scenario: (path of its table, changes to BASE).
PLACES: dict[str, tuple[tuple, dict]] = {
    "Scenario": ((), {}),
    "Origin": (("origin",), {}),
    "World": (("world",), {}),
    "ObjectSpec": (("world", "objects", 0), {}),
    "Size": (("world", "objects", 0, "size"), {}),
    "Clutter": (("world", "clutter"), {"clutter": {"counts": {"tree": 1}}}),
    "ClutterCounts": (("world", "clutter", "counts"), {}),
    "Uav": (("vehicles", 0), {}),
    "UavStart": (("vehicles", 0, "start"), {}),
    "OrbitMission": (("vehicles", 0, "mission"), {}),
    "PlannedMission": (("vehicles", 0, "mission"), {"uav_mission": {"kind": "planned",
                                                                    "target": "cyl"}}),
    "ArcsMission": (("vehicles", 0, "mission"), {"uav_mission": ARCS}),
    "AdaptiveMission": (("vehicles", 0, "mission"), {"uav_mission": {"kind": "adaptive"}}),
    "SweepMission": (("vehicles", 0, "mission"), {"uav_mission": {"kind": "sweep",
                                                                  "radii": [150.0]}}),
    "ArcLeg": (("vehicles", 0, "mission", "legs", 0), {"uav_mission": ARCS}),
    "StraightLeg": (("vehicles", 0, "mission", "legs", 1), {"uav_mission": ARCS}),
    "Mount": (("vehicles", 0, "mount"), {}),
    "Camera": (("vehicles", 0, "camera"), {}),
    "Trigger": (("vehicles", 0, "camera", "trigger"), {}),
    "Ugv": (("vehicles", 1), {}),
    "UgvStart": (("vehicles", 1, "start"), {}),
    "CircleMission": (("vehicles", 1, "mission"), {}),
    "UgvMount": (("vehicles", 1, "mount"), {}),
    "UgvCamera": (("vehicles", 1, "camera"), {}),
    "UgvTrigger": (("vehicles", 1, "camera", "trigger"), {}),
    "Environment": (("environment",), {}),
    "Wind": (("environment", "wind"), {}),
    "Sun": (("environment", "sun"), {}),
    "Fusion": (("fusion",), {}),
    "Network": (("network",), {}),
    "Link": (("network", "links", 0), {"links": [{"between": ["uav1", "ugv1"]}]}),
    "Outputs": (("outputs",), {}),
    "TelemetryRates": (("outputs", "telemetry_rates"), {}),
}
#: Tables whose values the orbit of a mission is matched to (the wind, the size of the target):
#: a value no orbit can fly is refused at the mission that cannot be flown.
MISSION_INPUTS = {"Wind", "Size"}
#: Keys whose value only matters in relation to another (set in the same table).
SIZE_KEYS = {"side": "square", "length": "shed", "width": "shed", "height": "cylinder",
             "diameter": "cylinder"}


def _bounds(prop: dict) -> list:
    out = []
    for c in [prop, *prop.get("anyOf", [])]:
        kind = c.get("type")
        if kind not in ("number", "integer"):
            continue
        step = 1 if kind == "integer" else None
        for key in ("minimum", "maximum"):
            if key in c:
                out.append((key, c[key] if step is None else int(c[key])))
        for key, sign in (("exclusiveMinimum", 1), ("exclusiveMaximum", -1)):
            if key in c:
                x = c[key]
                out.append((key, x + sign * (step or max(1e-6, 1e-6 * abs(x)))))
    return out


def _cases():
    schema = scenario_json_schema()
    defs = dict(schema["$defs"])
    defs["Scenario"] = {"properties": schema["properties"]}
    cases = []
    for name, d in sorted(defs.items()):
        for key, prop in d.get("properties", {}).items():
            for bound, value in _bounds(prop):
                cases.append(pytest.param(name, key, value, id=f"{name}.{key}={bound}:{value:g}"))
    return defs, cases


DEFS, CASES = _cases()


def test_every_model_with_bounds_has_a_place():
    bounded = {name for name, d in DEFS.items()
               if any(_bounds(p) for p in d.get("properties", {}).values())}
    assert bounded <= set(PLACES), f"add a PLACES entry for {sorted(bounded - set(PLACES))}"


def _scenario(name: str, key: str, value):
    path, changes = PLACES[name]
    data = copy.deepcopy(BASE)
    if "uav_mission" in changes:
        data["vehicles"][0]["mission"] = copy.deepcopy(changes["uav_mission"])
    if "clutter" in changes:
        data["world"]["clutter"] = copy.deepcopy(changes["clutter"])
    if "links" in changes:
        data["network"] = {"links": copy.deepcopy(changes["links"])}
    if name == "Size":
        data["world"]["objects"][0]["kind"] = SIZE_KEYS[key]
    table = data
    for part in path:
        if isinstance(part, str):
            table = table.setdefault(part, {})
        else:
            table = table[part]
    table[key] = value
    if name == "Trigger" and key == "pulse_width_s":
        table["mode"] = 1
    return data, _fmt(path)


def _fmt(path: tuple) -> str:
    out = ""
    for p in path:
        out += f"[{p}]" if isinstance(p, int) else (f".{p}" if out else p)
    return out


def _starts(plan) -> None:
    """Resolve-and-start: every component of the run is built and stepped once."""
    rng = np.random.default_rng(0)
    nodes = {}
    for v in plan.vehicles:
        src = dynamics_poses(plan, v, rng)
        state = src.step(1.0 / v.control_hz)
        assert np.all(np.isfinite(state.p_enu))
        HardwareTrigger(v.trigger, v.settings, rng).advance(1.0)
        Segmenter(v.camera)
        r, p = v.mount.cam_to_enu(state)
        pose = np.eye(4)
        pose[:3, :3], pose[:3, 3] = r, p
        if plan.known:
            v.camera.world_to_pixels(np.array([k.centre_enu for k in plan.known]), pose)
        nodes[v.node_id] = FusionNode.from_topology(plan.topology, v.node_id, plan.mesh, 1,
                                                    rc=plan.fusion.rc,
                                                    rc_scaling=plan.fusion.rc_scaling,
                                                    objects=list(plan.profiled))
    models = {}
    for ln in plan.links:
        models[(ln.a, ln.b)] = models[(ln.b, ln.a)] = ln.model
    Network(nodes, plan.topology, rng, link_models=models,
            tick_s=plan.network_period_s).run(1.0)


@pytest.mark.parametrize(("name", "key", "value"), CASES)
def test_a_bound_runs_or_is_refused_at_its_key_path(name, key, value):
    data, table = _scenario(name, key, value)
    where = f"{_fmt(PLACES[name][0])}.{key}" if PLACES[name][0] else key
    try:
        plan = check_scenario(validate_scenario(data))
    except ScenarioValidationError as exc:
        paths = [p.path for p in exc.problems]
        # the key itself, a table holding it, or (a cross-field problem) a key of the same
        # vehicle / table that the value conflicts with
        owner = _fmt(PLACES[name][0][:2]) if PLACES[name][0][:1] == ("vehicles",) else table
        vague = ("", "vehicles[0]", "vehicles[1]")
        missions = ("vehicles[0].mission", "vehicles[1].mission") if name in MISSION_INPUTS else ()
        ok = [p for p in paths if p not in vague
              and (where == p or where.startswith((p + ".", p + "["))
                   or (owner and p.startswith(owner)) or p in missions)]
        assert ok, f"{where} = {value!r} refused, but at {paths}: {exc}"
        return
    assert math.isfinite(float(value))
    _starts(plan)


@pytest.mark.parametrize("vehicle", [0, 1])
def test_a_depression_of_90_deg_is_refused_at_its_key(vehicle):
    data = copy.deepcopy(BASE)
    data["vehicles"][vehicle]["mount"] = {"depression_deg": 90.0}
    with pytest.raises(ScenarioValidationError,
                       match=rf"vehicles\[{vehicle}\]\.mount\.depression_deg = 90\.0: "
                             r"expected a number < 90"):
        validate_scenario(data)


def test_a_uav_physics_rate_jsbsim_cannot_run_is_refused():
    data = copy.deepcopy(BASE)
    data["vehicles"][0].update(physics_hz=40, control_hz=40)
    with pytest.raises(ScenarioValidationError,
                       match=r"vehicles\[0\]\.physics_hz = 40: expected a number >= 120"):
        validate_scenario(data)


def test_control_rates_whose_lock_step_clock_is_too_fast_are_refused():
    data = copy.deepcopy(BASE)
    data["vehicles"][1].update(physics_hz=106, control_hz=53)  # lcm(40, 53) = 2120 Hz
    with pytest.raises(ScenarioValidationError, match=r"vehicles = .*least common multiple.*"
                       r"2120 Hz\) is at most 2000 Hz"):
        check_scenario(validate_scenario(data))
    data["vehicles"][1].update(physics_hz=98, control_hz=49)  # 1960 Hz: runs
    assert check_scenario(validate_scenario(data)).tick_hz == 1960


def _numbers(schema: dict, where: str):
    """Every numeric sub-schema of a property (through anyOf, items and prefixItems)."""
    if schema.get("type") in ("number", "integer") and "enum" not in schema \
            and "const" not in schema:
        yield where, schema
    for sub in schema.get("anyOf", []):
        yield from _numbers(sub, where)
    if isinstance(schema.get("items"), dict):
        yield from _numbers(schema["items"], f"{where}[]")
    for i, sub in enumerate(schema.get("prefixItems", [])):
        yield from _numbers(sub, f"{where}[{i}]")


def test_every_numeric_key_has_physical_bounds_in_the_schema():
    unbounded = []
    for name, d in sorted(DEFS.items()):
        for key, prop in d.get("properties", {}).items():
            for where, sub in _numbers(prop, f"{name}.{key}"):
                lo = "minimum" in sub or "exclusiveMinimum" in sub
                hi = "maximum" in sub or "exclusiveMaximum" in sub
                if not (lo and hi):
                    unbounded.append(where)
    assert not unbounded, f"numeric keys without both bounds: {unbounded}"


@pytest.mark.parametrize(("key", "value"), [
    ("duration", 1e308), ("duration", -1e308), ("seed", 2**63 - 1),
    ("vehicles[0].mission.speed", 1e308), ("vehicles[0].camera.focal_length_mm", 1e-9),
    ("vehicles[0].camera.width", 100_000), ("vehicles[0].camera.height", 100_000),
    ("vehicles[0].camera.trigger.rate_hz", 1e6), ("vehicles[0].camera.trigger.jitter_s", 10.0),
    ("network.period_s", 1e-9), ("world.size", [1e308, 1e308]),
    ("vehicles[0].start.position", [0.0, -130.0, -50.0]),
])
def test_issue_values_are_refused_at_their_scenario_key(key, value):
    data = copy.deepcopy(BASE)
    parts = [int(p) if p.isdigit() else p
             for p in key.replace("[", ".").replace("]", "").split(".")]
    table = data
    for part in parts[:-1]:
        table = table[part] if isinstance(part, int) else table.setdefault(part, {})
    table[parts[-1]] = value
    with pytest.raises(ScenarioValidationError) as info:
        check_scenario(validate_scenario(data))
    assert any(p.path.startswith(key) for p in info.value.problems), str(info.value)
    assert "Config" not in str(info.value)
