"""Scenario files: shipped files, defaults, JSON Schema, conversions, and every kind of bad file."""

from __future__ import annotations

import json
import math
import pickle
import re
import textwrap
import tomllib
from datetime import UTC, datetime
from pathlib import Path

import numpy as np
import pydantic
import pymap3d
import pytest

from sim.cli import main
from sim.errors import ScenarioError
from sim.mission import pinhole_of
from sim.plan import build_camera, check_scenario
from sim.scenario import (
    Scenario,
    ScenarioValidationError,
    load_scenario,
    scenario_json_schema,
    validate_scenario,
)
from sim.scenario.vehicles import OrbitMission, Uav, Ugv

ROOT = Path(__file__).resolve().parents[2]
SHIPPED = sorted((ROOT / "scenarios").glob("*.toml"))

MINIMAL = """\
name = "mini"
duration = 30.0
[[vehicles]]
type = "uav"
id = "uav1"
"""


def write(tmp_path: Path, text: str, name: str = "case.toml") -> Path:
    path = tmp_path / name
    path.write_text(textwrap.dedent(text), encoding="utf-8")
    return path


def numbers(data):
    """Every number in nested JSON-like data."""
    if isinstance(data, dict):
        for v in data.values():
            yield from numbers(v)
    elif isinstance(data, list):
        for v in data:
            yield from numbers(v)
    elif isinstance(data, int | float) and not isinstance(data, bool):
        yield data


# ---------------------------------------------------------------------------- shipped files


def test_the_shipped_set():
    names = {p.stem for p in SHIPPED}
    assert {"paper_field", "quick"} <= names
    assert len(names) >= 4


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: p.stem)
def test_shipped_scenario_loads_round_trips_and_is_flyable(path):
    scenario = load_scenario(path)
    check_scenario(scenario)
    assert scenario.name == path.stem
    assert scenario.source == path
    data = scenario.to_dict()
    assert all(math.isfinite(x) for x in numbers(data))
    again = Scenario.model_validate(json.loads(json.dumps(data)))
    assert again == scenario
    assert again.to_dict() == data
    # every id resolves: targets, profiled objects, link ends
    positions = scenario.object_positions()
    for oid in scenario.profiled_object_ids():
        assert oid in positions
    for link in scenario.network_links():
        assert {link.a, link.b} <= set(scenario.vehicle_ids)
    for v in scenario.vehicles:
        if v.physics_hz % v.control_hz:
            pytest.fail(f"{v.id}: control rate does not divide the physics rate")


def test_paper_field_is_the_papers_trial():
    s = load_scenario(ROOT / "scenarios" / "paper_field.toml")
    kinds = [o.kind for o in s.world.objects]
    squares = [o for o in s.world.objects if o.kind == "square"]
    assert len(squares) >= 4 and all(o.dims == {"side": 1.0} for o in squares)
    (cyl,) = [o for o in s.world.objects if o.kind == "cylinder"]
    assert cyl.dims == {"diameter": 1.5, "height": 2.5}
    assert "vehicle" in kinds
    assert s.world.clutter.counts.total >= 20
    assert {"tree", "shed", "tank", "fence", "road", "dam"} <= {
        k for k, n in s.world.clutter.counts.model_dump().items() if n
    }
    (uav,) = s.uavs
    (ugv,) = s.ugvs
    m = uav.mission
    assert isinstance(m, OrbitMission) and m.laps is None
    assert 80 <= m.radius <= 150 and 30 <= m.speed <= 40
    laps = (s.duration - 60.0) * m.speed / (2 * math.pi * m.radius)
    assert laps >= 3, "several passes after capture"
    assert uav.camera.trigger.rate_hz >= 10 and ugv.camera.trigger.rate_hz >= 5
    assert ugv.mission.target == cyl.id and 10 <= ugv.mission.radius <= 20
    assert 120 <= s.duration <= 600
    assert s.fusion.mesh == "icosphere" and s.fusion.level == 3
    assert cyl.id in s.profiled_object_ids()
    # the UAV's orbit centre and the objects are in its field of view: within half the
    # narrower FOV of the camera axis as seen from the orbit (slant range)
    cx, cy = s.center_of(m)
    slant = math.hypot(m.radius, m.altitude)
    for oid in ("cylinder_1", "vehicle_1"):
        x, y, _ = s.object_positions()[oid]
        assert math.atan2(math.hypot(x - cx, y - cy), slant) < 0.5 * pinhole_of(
            build_camera(uav.camera, s)).vfov


def test_quick_is_short():
    s = load_scenario(ROOT / "scenarios" / "quick.toml")
    assert s.duration <= 20
    assert s.outputs.frames_every == 0


# ---------------------------------------------------------------------------- defaults


def test_five_line_file_gets_sensible_defaults(tmp_path):
    s = load_scenario(write(tmp_path, MINIMAL))
    (uav,) = s.vehicles
    assert isinstance(uav, Uav)
    assert uav.aircraft == "delta_pusher"
    assert (uav.physics_hz, uav.control_hz) == (120, 40)
    assert uav.camera.trigger.rate_hz == 10.0 and uav.camera.width == 1024
    assert isinstance(uav.mission, OrbitMission) and uav.mission.direction == "cw"
    assert uav.mount.side == "right"
    assert s.fusion.level == 3 and s.outputs.frames_every == 0
    assert s.epoch.tzinfo is not None and s.epoch.utcoffset().total_seconds() == 0
    assert s.network_links() == ()
    assert s.center_of(uav.mission) == (0.0, 0.0)


def test_the_default_orbit_is_matched_to_the_default_camera(tmp_path):
    s = load_scenario(write(tmp_path, MINIMAL))
    check_scenario(s)
    m = s.vehicles[0].mission
    # coordinated turn + line of sight to the centre: atan(h / R) = bank + depression
    bank = math.atan(m.speed**2 / (9.80665 * m.radius))
    depression = s.vehicles[0].mount.depression_rad
    assert math.atan2(m.altitude, m.radius) == pytest.approx(
        bank + depression, abs=math.radians(0.5)
    )


def test_name_defaults_to_the_file_stem(tmp_path):
    s = load_scenario(write(tmp_path, MINIMAL.replace('name = "mini"\n', ""), "field_a.toml"))
    assert s.name == "field_a"


def test_ugv_defaults_and_mission_kind_may_be_left_out(tmp_path):
    s = load_scenario(
        write(
            tmp_path,
            """
            [[vehicles]]
            type = "ugv"
            id = "g"
            mission = { radius = 12.0 }
            [[vehicles]]
            type = "uav"
            id = "a"
            mission = { radius = 120.0 }
            """,
        )
    )
    ugv, uav = s.vehicles
    assert isinstance(ugv, Ugv) and ugv.mission.kind == "circle" and ugv.mission.radius == 12.0
    assert ugv.camera.trigger.rate_hz == 5.0 and ugv.camera_height == 1.5
    assert uav.mission.kind == "orbit" and uav.mission.radius == 120.0
    (link,) = s.network_links()
    assert (link.a, link.b, link.kind) == ("g", "a", "channel")
    assert link.latency_s == s.network.latency_s


def test_models_are_frozen(tmp_path):
    s = load_scenario(write(tmp_path, MINIMAL))
    with pytest.raises(pydantic.ValidationError):
        s.duration = 5.0
    with pytest.raises(pydantic.ValidationError):
        s.vehicles[0].mission.radius = 5.0


def test_replaced_merges_nested_tables_and_revalidates(tmp_path):
    s = load_scenario(write(tmp_path, MINIMAL + "[outputs]\nplots = false\n"))
    t = s.replaced(seed=5, duration=2.5, outputs={"frames_every": 3})
    assert (t.seed, t.duration, t.outputs.frames_every, t.outputs.plots) == (5, 2.5, 3, False)
    assert s.seed == 0 and t.source == s.source
    with pytest.raises(ScenarioValidationError, match=r"duration = -1: expected a number > 0"):
        s.replaced(duration=-1)


# ---------------------------------------------------------------------------- conversions


def test_degrees_become_radians_in_enu():
    s = validate_scenario(
        {
            "vehicles": [{"type": "uav", "id": "u", "start": {"heading_deg": 30.0}}],
            "world": {"objects": [{"kind": "vehicle", "id": "v", "yaw_deg": -120.0}]},
            "environment": {
                "wind": {"speed": 5.0, "direction_from_deg": 90.0},
                "sun": {"azimuth_deg": 180.0, "elevation_deg": 30.0},
            },
        }
    )
    uav = s.vehicles[0]
    # heading 30 deg (clockwise from north) points east-north-east: ENU yaw 60 deg
    yaw = uav.start.yaw_enu_rad
    assert uav.start.heading_rad == pytest.approx(math.radians(30.0))
    assert yaw == pytest.approx(math.radians(60.0), abs=1e-12)
    assert np.allclose(
        [math.cos(yaw), math.sin(yaw)], [math.sin(math.radians(30)), math.cos(math.radians(30))]
    )
    assert s.object("v").yaw_rad == pytest.approx(math.radians(-120.0))
    # wind from the east moves the air west
    assert np.allclose(s.environment.wind.velocity_enu, (-5.0, 0.0, 0.0), atol=1e-12)
    # a sun due south at 30 deg elevation, as pymap3d's aer2enu puts it
    ref = pymap3d.aer2enu(180.0, 30.0, 1.0)
    assert np.allclose(s.environment.sun.direction_enu, ref, atol=1e-12)
    assert uav.mount.depression_rad == pytest.approx(math.radians(uav.mount.depression_deg))
    cam = uav.camera
    assert pinhole_of(build_camera(cam, s)).hfov == pytest.approx(
        2 * math.atan(1024 * 4.65e-3 / 2 / cam.focal_length_mm))


def test_epoch_offsets_are_converted_to_utc(tmp_path):
    s = load_scenario(write(tmp_path, "epoch = 2006-03-15T13:00:00+11:00\n" + MINIMAL))
    assert s.epoch == datetime(2006, 3, 15, 2, 0, tzinfo=UTC)
    assert s.epoch_usec == int(s.epoch.timestamp()) * 1_000_000
    t = validate_scenario({"epoch": "2006-03-15T02:00:00.25Z", **tomllib.loads(MINIMAL)})
    assert t.epoch_usec - s.epoch_usec == 250_000


def test_relative_positions_resolve_in_chains():
    s = validate_scenario(
        {
            "vehicles": [{"type": "uav", "id": "u", "mission": {"target": "c"}}],
            "world": {
                "objects": [
                    {"kind": "square", "id": "b", "position": [1.0, 2.0], "relative_to": "a"},
                    {"kind": "square", "id": "a", "position": [10.0, -4.0, 0.5]},
                    {"kind": "square", "id": "c", "position": [-3.0, 0.0], "relative_to": "b"},
                ]
            },
        }
    )
    assert s.object_positions() == {
        "a": (10.0, -4.0, 0.5),
        "b": (11.0, -2.0, 0.5),
        "c": (8.0, -2.0, 0.5),
    }
    assert s.center_of(s.vehicles[0].mission) == (8.0, -2.0)


# ---------------------------------------------------------------------------- JSON Schema


def _schema_errors(instance, schema, root, path="$"):
    """A small, independent JSON Schema (2020-12 subset) validator for pydantic's output."""
    if "$ref" in schema:
        ref = schema["$ref"]
        assert ref.startswith("#/$defs/"), ref
        return _schema_errors(instance, root["$defs"][ref.split("/")[-1]], root, path)
    errs = []
    if "anyOf" in schema:
        if all(_schema_errors(instance, s, root, path) for s in schema["anyOf"]):
            errs.append(f"{path}: no anyOf branch matches")
    if "oneOf" in schema:
        ok = sum(not _schema_errors(instance, s, root, path) for s in schema["oneOf"])
        if ok != 1:
            errs.append(f"{path}: {ok} oneOf branches match")
    kinds = {
        "string": lambda v: isinstance(v, str),
        "number": lambda v: isinstance(v, int | float) and not isinstance(v, bool),
        "integer": lambda v: isinstance(v, int) and not isinstance(v, bool),
        "boolean": lambda v: isinstance(v, bool),
        "object": lambda v: isinstance(v, dict),
        "array": lambda v: isinstance(v, list),
        "null": lambda v: v is None,
    }
    if "type" in schema and not kinds[schema["type"]](instance):
        return [*errs, f"{path}: not a {schema['type']}"]
    if "const" in schema and instance != schema["const"]:
        errs.append(f"{path}: not {schema['const']!r}")
    if "enum" in schema and instance not in schema["enum"]:
        errs.append(f"{path}: not in {schema['enum']}")
    for key, test in (
        ("minimum", lambda v, b: v >= b),
        ("maximum", lambda v, b: v <= b),
        ("exclusiveMinimum", lambda v, b: v > b),
        ("exclusiveMaximum", lambda v, b: v < b),
    ):
        if key in schema and kinds["number"](instance) and not test(instance, schema[key]):
            errs.append(f"{path}: {key} {schema[key]}")
    if isinstance(instance, str):
        if len(instance) < schema.get("minLength", 0) or len(instance) > schema.get(
            "maxLength", 1e9
        ):
            errs.append(f"{path}: length")
        if "pattern" in schema and not re.search(schema["pattern"], instance):
            errs.append(f"{path}: pattern")
        if schema.get("format") == "date-time":
            try:
                datetime.fromisoformat(instance.replace("Z", "+00:00"))
            except ValueError:
                errs.append(f"{path}: not a date-time")
    if isinstance(instance, dict):
        props = schema.get("properties", {})
        errs += [f"{path}.{k}: required" for k in schema.get("required", []) if k not in instance]
        for k, v in instance.items():
            if k in props:
                errs += _schema_errors(v, props[k], root, f"{path}.{k}")
            elif schema.get("additionalProperties") is False:
                errs.append(f"{path}.{k}: additional property")
    if isinstance(instance, list):
        if not schema.get("minItems", 0) <= len(instance) <= schema.get("maxItems", 1e9):
            errs.append(f"{path}: {len(instance)} items")
        prefix = schema.get("prefixItems", [])
        for i, v in enumerate(instance):
            sub = prefix[i] if i < len(prefix) else schema.get("items")
            if sub is False:
                errs.append(f"{path}[{i}]: extra item")
            elif sub:
                errs += _schema_errors(v, sub, root, f"{path}[{i}]")
    return errs


def _as_json(data):
    if isinstance(data, dict):
        return {k: _as_json(v) for k, v in data.items()}
    if isinstance(data, list):
        return [_as_json(v) for v in data]
    if isinstance(data, datetime):
        return data.isoformat()
    return data


def test_schema_cli_writes_the_schema(tmp_path, capsys):
    out = tmp_path / "sub" / "scenario.schema.json"
    assert main(["schema", "--out", str(out)]) == 0
    written = json.loads(out.read_text())
    assert written == scenario_json_schema()
    assert written["$schema"].endswith("2020-12/schema")
    assert main(["schema"]) == 0
    assert json.loads(capsys.readouterr().out) == written
    assert written["$defs"]["Uav"]["additionalProperties"] is False


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: p.stem)
def test_shipped_files_and_their_resolved_form_validate_against_the_schema(path):
    schema = scenario_json_schema()
    raw = _as_json(tomllib.loads(path.read_text()))
    assert _schema_errors(raw, schema, schema) == []
    resolved = load_scenario(path).to_dict()
    assert _schema_errors(resolved, schema, schema) == []


@pytest.mark.parametrize(
    ("change", "fragment"),
    [
        (lambda d: d["vehicles"][0].update(colour="red"), "$.vehicles[0]"),
        (lambda d: d.update(duration="long"), "$.duration"),
        (lambda d: d["vehicles"][0].update(type="boat"), "$.vehicles[0]"),
        (lambda d: d["vehicles"][0].update(physics_hz=True), "$.vehicles[0]"),
        (lambda d: d.update(seed=-1), "$.seed"),
    ],
)
def test_schema_rejects_what_the_loader_rejects(change, fragment):
    schema = scenario_json_schema()
    data = tomllib.loads(MINIMAL)
    assert _schema_errors(data, schema, schema) == []
    change(data)
    errors = _schema_errors(data, schema, schema)
    assert errors and any(e.startswith(fragment) for e in errors), errors
    with pytest.raises(ScenarioValidationError):
        validate_scenario(data)


# ---------------------------------------------------------------------------- bad files

UAV = '[[vehicles]]\ntype = "uav"\nid = "uav1"\n'
CYL = '[[world.objects]]\nkind = "cylinder"\nid = "cyl1"\n'

BAD = {
    "string_for_number": (
        UAV + '[vehicles.mission]\nradius = "big"\n',
        "vehicles[0].mission.radius = 'big': expected a number",
    ),
    "bool_for_integer": ("seed = true\n" + UAV, "seed = true: expected an integer"),
    "float_for_integer": (
        UAV + "physics_hz = 120.5\n",
        "vehicles[0].physics_hz = 120.5: expected an integer",
    ),
    "string_in_array": (
        UAV + 'start = { position = [0.0, "x", 100.0] }\n',
        "vehicles[0].start.position[1] = 'x': expected a number",
    ),
    "unknown_key_nested": (
        UAV + "[vehicles.mission]\nradiuss = 100.0\n",
        "vehicles[0].mission.radiuss = 100.0: unknown key; did you mean 'radius'?",
    ),
    "unknown_key_top": (
        "durration = 5.0\n" + UAV,
        "durration = 5.0: unknown key; did you mean 'duration'?",
    ),
    "key_at_the_wrong_level": (
        'turbulence = "light"\n' + UAV,
        "turbulence = 'light': unknown key here; did you mean 'environment.turbulence'?",
    ),
    "nested_key_at_the_wrong_level": (
        UAV + "camera = { rate_hz = 5.0 }\n",
        "vehicles[0].camera.rate_hz = 5.0: unknown key here; did you mean "
        "'vehicles[].camera.trigger.rate_hz'?",
    ),
    "unknown_key_no_match": (
        "zzz = 1\n" + UAV,
        "zzz = 1: unknown key; expected one of ['name', 'description'",
    ),
    "unknown_vehicle_type": (
        '[[vehicles]]\ntype = "uavv"\nid = "a"\n',
        "vehicles[0].type = 'uavv': expected one of ['uav', 'ugv'] (did you mean 'uav'?)",
    ),
    "missing_vehicle_type": (
        '[[vehicles]]\nid = "a"\n',
        "vehicles[0].type: missing required key 'type'",
    ),
    "literal_did_you_mean": (
        UAV + 'mission = { direction = "cww" }\n',
        "vehicles[0].mission.direction = 'cww': expected 'cw' or 'ccw' (did you mean 'cw'?)",
    ),
    "leg_kind_did_you_mean": (
        UAV + 'mission = { kind = "arcs", legs = [{ kind = "straigth", to = [0.0, 0.0] }] }\n',
        "vehicles[0].mission.legs[0].kind = 'straigth': expected one of ['arc', 'straight']",
    ),
    "duplicate_object_ids": (
        CYL + CYL + UAV,
        "world.objects[1].id = 'cyl1': expected a unique id; objects[0] has it too",
    ),
    "duplicate_vehicle_ids": (
        UAV + UAV,
        "vehicles[1].id = 'uav1': expected a unique id; vehicles[0]",
    ),
    "vehicle_id_clashes_object": (
        CYL + UAV.replace("uav1", "cyl1"),
        "vehicles[0].id = 'cyl1': expected an id no world object uses",
    ),
    "vehicle_id_reserved": (
        UAV.replace("uav1", "clutter_1"),
        "vehicles[0].id = 'clutter_1': expected an id not starting 'clutter_'",
    ),
    "unknown_target": (
        CYL + UAV + 'mission = { target = "cyl9" }\n',
        "vehicles[0].mission.target = 'cyl9': expected the id of a world object, one of ['cyl1'] "
        "(did you mean 'cyl1'?)",
    ),
    "unknown_leg_target": (
        CYL
        + UAV
        + 'mission = { kind = "arcs", legs = [{ kind = "arc", target = "cy1", radius = 100.0, '
        "sweep_deg = 90.0 }] }\n",
        "vehicles[0].mission.legs[0].target = 'cy1'",
    ),
    "control_rate_not_a_divisor": (
        UAV + "control_hz = 50\n",
        "vehicles[0].control_hz = 50: expected a rate that divides physics_hz = 120",
    ),
    "ugv_control_rate": (
        '[[vehicles]]\ntype = "ugv"\nid = "g"\nphysics_hz = 50\ncontrol_hz = 20\n',
        "vehicles[0].control_hz = 20: expected a rate that divides physics_hz = 50",
    ),
    "object_outside_world": (
        "[world]\nsize = [1000.0, 800.0]\n" + CYL + "position = [100.0, 450.0]\n" + UAV,
        "world.objects[0].position = [100.0, 450.0, 0.0]: expected a position inside the world "
        "(x in [-500, 500], y in [-400, 400] m",
    ),
    "relative_object_outside_world": (
        "[world]\nsize = [100.0, 100.0]\n"
        + CYL
        + "position = [40.0, 0.0]\n"
        + '[[world.objects]]\nkind = "square"\nid = "s"\nrelative_to = "cyl1"\n'
        + "position = [20.0, 0.0]\n"
        + UAV,
        "world.objects[1].position = [20.0, 0.0, 0.0]: expected a position inside the world",
    ),
    "clutter_outside_world": (
        "[world]\nsize = [100.0, 100.0]\n[world.clutter]\nx_range = [-80.0, 10.0]\n" + UAV,
        "world.clutter.x_range = [-80.0, 10.0]: expected a range inside the world",
    ),
    "bad_toml_syntax": ('name = "x"\nseed = 1\nduration = = 3\n' + UAV, "invalid TOML at line 3"),
    "unterminated_string": ('name = "x\n' + UAV, "invalid TOML at line 1"),
    "nan": ("duration = nan\n" + UAV, "duration = nan: expected a finite number"),
    "inf": (
        UAV + "[vehicles.mission]\nradius = inf\n",
        "vehicles[0].mission.radius = inf: expected a finite number",
    ),
    "minus_inf_in_array": (
        UAV + "start = { position = [0.0, -inf, 100.0] }\n",
        "vehicles[0].start.position[1] = -inf: expected a finite number",
    ),
    "negative_radius": (
        UAV + "mission = { radius = -5.0 }\n",
        "vehicles[0].mission.radius = -5.0: expected a number > 0",
    ),
    "short_array": (
        UAV + "mount = { lever_arm = [1.0] }\n",
        "vehicles[0].mount.lever_arm = [1.0]: expected 3 items, got 1",
    ),
    "long_array": (
        UAV + "start = { position = [1.0, 2.0, 3.0, 4.0] }\n",
        "vehicles[0].start.position = [1.0, 2.0, 3.0, 4.0]: expected at most 3 item(s), got 4",
    ),
    "no_vehicles": ('name = "x"\n', "vehicles: missing required key"),
    "empty_vehicles": ("vehicles = []\n", "vehicles = []: expected at least 1 item(s), got 0"),
    "camera_on_the_wrong_side": (
        UAV + 'mission = { direction = "ccw" }\n',
        "vehicles[0].mount.side = 'right': expected 'left'",
    ),
    "naive_epoch": (
        "epoch = 2006-03-15T02:00:00\n" + UAV,
        "epoch = 2006-03-15T02:00:00: expected a date-time with a UTC offset",
    ),
    "number_epoch": ("epoch = 17\n" + UAV, "epoch = 17: expected an ISO 8601 UTC date-time"),
    "size_key_of_another_kind": (
        '[[world.objects]]\nkind = "square"\nid = "s"\nsize = { diameter = 2.0 }\n' + UAV,
        "world.objects[0].size.diameter = 2.0: expected a dimension of a 'square', one of ['side']",
    ),
    "unknown_kind": (
        '[[world.objects]]\nkind = "cilinder"\nid = "c"\n' + UAV,
        "world.objects[0].kind = 'cilinder': expected 'square', 'cylinder'",
    ),
    "bad_id": (
        '[[world.objects]]\nkind = "square"\nid = "1 sq"\n' + UAV,
        "world.objects[0].id = '1 sq': expected an id",
    ),
    "relative_to_unknown": (
        '[[world.objects]]\nkind = "square"\nid = "s"\nrelative_to = "t"\n' + UAV,
        "world.objects[0].relative_to = 't': expected the id of a world object",
    ),
    "relative_to_cycle": (
        '[[world.objects]]\nkind = "square"\nid = "s"\nrelative_to = "t"\n'
        '[[world.objects]]\nkind = "square"\nid = "t"\nrelative_to = "s"\n' + UAV,
        "world.objects[0].relative_to = 't': expected no cycle of relative_to references",
    ),
    "fusion_unknown_object": (
        CYL + UAV + '[fusion]\nobjects = ["cyl1", "cyl2"]\n',
        "fusion.objects[1] = 'cyl2': expected the id of a world object",
    ),
    "fusion_level": (UAV + "[fusion]\nlevel = 9\n", "fusion.level = 9: expected a number <= 7"),
    "trigger_mode_1_needs_pulse": (
        UAV + "camera = { trigger = { mode = 1 } }\n",
        "vehicles[0].camera.trigger.pulse_width_s: expected a pulse width (s) in trigger mode 1",
    ),
    "shutter_range": (
        UAV + "camera = { shutter_s = 20.0 }\n",
        "vehicles[0].camera.shutter_s = 20.0: expected a number <= 17.5",
    ),
    "link_to_unknown_vehicle": (
        UAV + '[[network.links]]\nbetween = ["uav1", "uav2"]\n',
        "network.links[0].between = ['uav1', 'uav2']: expected ids of vehicles; 'uav2' is not",
    ),
    "link_to_self": (
        UAV + '[[network.links]]\nbetween = ["uav1", "uav1"]\n',
        "network.links[0].between = ['uav1', 'uav1']: expected two different vehicles",
    ),
    "duplicate_link": (
        UAV
        + UAV.replace("uav1", "uav2")
        + '[[network.links]]\nbetween = ["uav1", "uav2"]\n'
        + '[[network.links]]\nbetween = ["uav2", "uav1"]\n',
        "network.links[1].between = ['uav2', 'uav1']: expected each pair linked once",
    ),
    "channel_cycle": (
        UAV
        + UAV.replace("uav1", "b")
        + UAV.replace("uav1", "c")
        + '[[network.links]]\nbetween = ["uav1", "b"]\n[[network.links]]\nbetween = ["b", "c"]\n'
        + '[[network.links]]\nbetween = ["c", "uav1"]\n',
        "network.links[2].between = ['c', 'uav1']: expected channel links forming a tree; this one "
        "closes the cycle uav1 - b - c - uav1",
    ),
    "link_loss_range": (
        UAV + UAV.replace("uav1", "b") + '[[network.links]]\nbetween = ["uav1", "b"]\nloss = 1.5\n',
        "network.links[0].loss = 1.5: expected a number <= 1",
    ),
    "planned_two_pins": (
        UAV + 'mission = { kind = "planned", radius = 100.0, altitude = 120.0 }\n',
        "vehicles[0].mission.altitude = 120.0: expected at most one of ['radius', 'altitude']",
    ),
    "target_and_center": (
        CYL + UAV + 'mission = { target = "cyl1", center = [1.0, 2.0] }\n',
        "vehicles[0].mission.center = [1.0, 2.0]: expected either 'target' or 'center', not both",
    ),
    "ugv_off_the_ground": (
        '[[vehicles]]\ntype = "ugv"\nid = "g"\nstart = { position = [0.0, 0.0, 2.0] }\n',
        "vehicles[0].start.position = [0.0, 0.0, 2.0]: expected z = 0",
    ),
    "ugv_too_fast": (
        '[[vehicles]]\ntype = "ugv"\nid = "g"\nmission = { speed = 12.0 }\n',
        "vehicles[0].mission.speed = 12.0: expected a speed <= max_speed = 8 m/s",
    ),
    "clutter_kind_did_you_mean": (
        UAV + "[world.clutter]\ncounts = { trees = 3 }\n",
        "world.clutter.counts.trees = 3: unknown key; did you mean 'tree'?",
    ),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_file_is_refused_with_file_key_value_and_expectation(tmp_path, case):
    text, expected = BAD[case]
    path = write(tmp_path, text)
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    message = str(info.value)
    assert message.startswith(f"{path}: "), message
    assert expected in message, f"\n{message}\n  lacks\n{expected}"
    assert isinstance(info.value, ScenarioValidationError) and info.value.source == str(path)


def test_every_problem_of_a_file_is_listed(tmp_path):
    path = write(
        tmp_path,
        UAV + 'colour = "red"\nphysics_hz = "fast"\nmission = { radius = -1.0, speed = nan }\n'
        "[world]\nsise = [1.0, 1.0]\n",
    )
    with pytest.raises(ScenarioValidationError) as info:
        load_scenario(path)
    paths = {p.path for p in info.value.problems}
    assert paths == {
        "vehicles[0].colour",
        "vehicles[0].physics_hz",
        "vehicles[0].mission.radius",
        "vehicles[0].mission.speed",
        "world.sise",
    }
    assert f"{path}: 5 problems:" in str(info.value)


def test_scenarios_and_errors_pickle(tmp_path):
    s = load_scenario(ROOT / "scenarios" / "quick.toml")
    assert pickle.loads(pickle.dumps(s)) == s
    with pytest.raises(ScenarioValidationError) as info:
        load_scenario(write(tmp_path, UAV + "control_hz = 50\n"))
    again = pickle.loads(pickle.dumps(info.value))
    assert str(again) == str(info.value) and again.problems == info.value.problems
    with pytest.raises(ScenarioValidationError) as info:
        load_scenario(write(tmp_path, 'name = "x"\n'))
    assert str(pickle.loads(pickle.dumps(info.value))) == str(info.value)


def test_missing_file_and_non_utf8(tmp_path):
    with pytest.raises(ScenarioError, match=r"nope\.toml: cannot read the file"):
        load_scenario(tmp_path / "nope.toml")
    bad = tmp_path / "latin1.toml"
    bad.write_bytes(b'name = "caf\xe9"\n')
    with pytest.raises(ScenarioError, match="not UTF-8"):
        load_scenario(bad)


def test_cli_reports_a_bad_file_in_one_line_and_exit_2(tmp_path, capsys):
    good = write(tmp_path, MINIMAL, "good.toml")
    bad = write(tmp_path, UAV + "control_hz = 50\n", "bad.toml")
    assert main(["schema", "--check", str(good)]) == 0
    assert "ok: " in capsys.readouterr().out
    assert main(["schema", "--check", str(good), str(bad)]) == 2
    err = capsys.readouterr().err
    assert f"{bad}: vehicles[0].control_hz = 50" in err


# ---------------------------------------------------------------------------- orbit feasibility


def _with_mission(scenario, **changes):
    vehicles = [v.model_dump(mode="json") for v in scenario.vehicles]
    vehicles[0]["mission"].update(changes)
    return scenario.replaced(vehicles=vehicles)


def test_infeasible_orbits_are_refused_with_the_planners_reason():
    s = load_scenario(ROOT / "scenarios" / "paper_field.toml")
    with pytest.raises(
        ScenarioValidationError,
        match=r"vehicles\[0\]\.mission = 'orbit': infeasible orbit: .*stall",
    ):
        check_scenario(_with_mission(s, speed=24.0))
    with pytest.raises(ScenarioValidationError, match=r"bank 6\d deg exceeds max 45 deg"):
        check_scenario(_with_mission(s, radius=60.0))
    with pytest.raises(
        ScenarioValidationError, match=r"matched altitude for radius 130 m at 30 m/s is 131 m"
    ):
        check_scenario(_with_mission(s, altitude=60.0))


def test_every_infeasible_uav_is_named_at_its_key_path(tmp_path):
    path = write(
        tmp_path, UAV + '[[vehicles]]\ntype = "ugv"\nid = "g"\n' + UAV.replace("uav1", "u2")
    )
    s = load_scenario(path)
    vehicles = [v.model_dump(mode="json") for v in s.vehicles]
    for i in (0, 2):
        vehicles[i]["mission"]["speed"] = 24.0
    with pytest.raises(ScenarioValidationError) as info:
        check_scenario(s.replaced(vehicles=vehicles))
    paths = [p.path for p in info.value.problems]
    assert paths == ["vehicles[0].mission", "vehicles[2].mission"]
    assert all("stall" in p.expected for p in info.value.problems)


def test_cross_field_checks_run_after_validation_and_list_every_level(tmp_path):
    """A problem in the world no longer hides one at the top level: every table is checked."""
    path = write(tmp_path, CYL + CYL + UAV + '[vehicles.mission]\ntarget = "cyl2"\n')
    with pytest.raises(ScenarioValidationError) as info:
        load_scenario(path)
    paths = [p.path for p in info.value.problems]
    assert paths == ["world.objects[1].id", "vehicles[0].mission.target"]
    assert "did you mean 'cyl1'" in str(info.value)
