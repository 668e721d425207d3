"""fusion.pass_bias = "calibrated": the plan, the per-vehicle sd, and the end-of-run sigma."""

from __future__ import annotations

import copy
import json
from pathlib import Path

import numpy as np
import pytest

from fusion import consider_bias
from fusion.io import load_profile
from sim.evaluate import pass_bias_sd, pass_bias_sources
from sim.plan import check_scenario
from sim.run import run_scenario
from sim.scenario import ScenarioValidationError, validate_scenario

ROOT = Path(__file__).resolve().parents[2]
QUICK = ROOT / "scenarios" / "quick.toml"
BASE = {
    "name": "pb",
    "duration": 5.0,
    "world": {"size": [600.0, 600.0], "objects": [{"kind": "cylinder", "id": "cyl"},
                                                  {"kind": "square", "id": "sq"},
                                                  {"kind": "vehicle", "id": "veh"}]},
    "vehicles": [{"type": "ugv", "id": "ugv1", "mission": {"target": "cyl"}},
                 {"type": "uav", "id": "uav1", "mission": {"target": "cyl"}}],
}


def _plan(**fz):
    data = copy.deepcopy(BASE)
    data["fusion"] = fz
    return check_scenario(validate_scenario(data))


def _file_sd(focal_mm: float, kind: str) -> float:
    """The sd straight from the shipped calibration file's JSON."""
    path = ROOT / "assets" / "calibration" / f"area_xcd_x710cr_{focal_mm:g}mm.json"
    return json.loads(path.read_text())["kinds"][kind]["pass_bias"]["sd_rel"]


def test_calibrated_takes_each_vehicles_camera_file_and_none_gives_zero():
    plan = _plan(pass_bias="calibrated")
    assert plan.fusion.pass_bias == "calibrated"
    cams = {v.name: round(v.camera.focal_length_m * 1e3, 6) for v in plan.vehicles}
    ids = {name: oid for oid, name in plan.profiled.items()}
    for obj, kind in (("cyl", "cylinder"), ("sq", "square"), ("veh", "vehicle")):
        sd = pass_bias_sd(plan)[ids[obj]]  # no pixel areas: the file's figure over every size
        assert sd == {v: pytest.approx(_file_sd(f, kind), rel=1e-12) for v, f in cams.items()}
        assert all(s > 0 for s in sd.values())
    assert pass_bias_sd(_plan())[ids["cyl"]] == {"ugv1": 0.0, "uav1": 0.0}  # default: none


def test_each_source_takes_the_sd_at_its_own_median_pixel_area():
    from sim.calibrate import area_model_for

    plan = _plan(pass_bias="calibrated")
    ids = {name: oid for oid, name in plan.profiled.items()}
    cams = {v.name: v.camera for v in plan.vehicles}
    sq = ids["sq"]
    sd = pass_bias_sd(plan, {("uav1", sq): 120.0, ("ugv1", sq): 6000.0})[sq]
    for v, a in (("uav1", 120.0), ("ugv1", 6000.0)):
        assert sd[v] == area_model_for(cams[v]).pass_bias_sd("square", a)
    uav = area_model_for(cams["uav1"])
    assert uav.pass_bias_sd("square", 120.0) > 2 * uav.pass_bias_sd("square", 6000.0)
    assert pass_bias_sd(plan, {("uav1", sq): 120.0})[ids["cyl"]]["uav1"] == pytest.approx(
        _file_sd(cams["uav1"].focal_length_m * 1e3, "cylinder"))  # another object: no area


def test_a_bad_pass_bias_is_refused_at_its_key():
    with pytest.raises(ScenarioValidationError, match=r"fusion\.pass_bias = 'on'"):
        _plan(pass_bias="on")


def test_sources_are_every_vehicles_own_information_for_the_fused_profile():
    own = {"a": type("P", (), {"y": np.ones(3)})(), "b": type("P", (), {"y": np.zeros(3)})()}
    sd = {"a": 0.01, "b": 0.02}
    fused = pass_bias_sources(sd, own, "fused")
    assert [s for _, s in fused] == [0.01, 0.02] and fused[0][0] is own["a"].y
    assert [s for _, s in pass_bias_sources(sd, own, "b")] == [0.02]
    assert pass_bias_sources(sd, own, "c") == []  # a vehicle without its own profile


@pytest.mark.slow
def test_a_run_considers_the_pass_bias_in_its_sigma_only(tmp_path):
    scen = tmp_path / "quick_pb.toml"
    scen.write_text(QUICK.read_text() + '\n[fusion]\npass_bias = "calibrated"\n')
    summary, out = run_scenario(scen, out=tmp_path / "run", duration=4.0, save_frames=False)
    cyl = summary["objects"]["cylinder_1"]
    assert set(cyl["pass_bias_sd"]) == {"uav1", "ugv1"}
    from sim.calibrate import area_model_for
    from sim.plan import plan_run
    from sim.scenario import load_scenario

    cams = {v.name: v.camera for v in plan_run(load_scenario(scen)).vehicles}
    for v, c in cyl["contributions"].items():  # each at its own fused observations' size
        a = c["median_pixel_area"]
        assert cyl["pass_bias_sd"][v] == area_model_for(cams[v]).pass_bias_sd("cylinder", a)
    prof, est = load_profile(out / "profiles" / "cylinder_1_fused.h5")
    white = prof.estimate()
    own = {v: load_profile(f)[0] for v in ("uav1", "ugv1")
           if (f := out / "profiles" / f"cylinder_1_{v}.h5").exists()}
    assert own  # the vehicles' own profiles are the sources
    ref = consider_bias(prof, white, pass_bias_sources(cyl["pass_bias_sd"], own, "fused"))
    np.testing.assert_allclose(est.var, ref.var, rtol=1e-10)  # the stored sigma considers it
    np.testing.assert_allclose(est.mean, white.mean, rtol=1e-10, atol=1e-12)
    assert (est.var > white.var * (1 + 1e-6)).any()  # the setting acts
