"""fusion.pass_bias = "calibrated": the plan, the per-vehicle sd, and the end-of-run sigma."""

from __future__ import annotations

import copy
import csv
import json
from pathlib import Path

import numpy as np
import pytest

from fusion import AngularProfile, consider_bias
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


def fused_rows(run_dir: Path, obj: str) -> dict[str, list[dict]]:
    """Vehicle -> the fused rows of ``obj`` in a run's ``observations.csv``, read directly."""
    rows: dict[str, list[dict]] = {}
    with (run_dir / "observations.csv").open() as fh:
        for row in csv.DictReader(fh):
            if row["fused"] == "1" and row["object"] == obj:
                rows.setdefault(row["vehicle"], []).append(row)
    return rows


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


def test_sources_are_every_vehicles_bias_information_for_the_fused_profile():
    info = {"a": np.ones(3), "b": np.zeros(3)}
    fused = pass_bias_sources(info, "fused")
    assert [s for _, s in fused] == [1.0, 1.0] and fused[0][0] is info["a"]
    assert [y for y, _ in pass_bias_sources(info, "b")] == [info["b"]]
    assert pass_bias_sources(info, "c") == []  # a vehicle without observations of it


def test_a_bias_of_u_times_s_moves_the_estimate_by_u_times_the_considered_term():
    """Observations whose relative bias is ``u s(A_i)`` (``s`` varying along the pass, as the
    size law makes it) move the estimate by exactly ``u P y_s``: the considered variance's
    increment is that shift squared over ``u^2``, at every node."""
    from fusion import AngularProfile, icosphere
    from sim.reference import bias_information

    rng = np.random.default_rng(8)
    mesh = icosphere(2)
    m = 400
    el = rng.uniform(0.5, 0.9, m)
    az = rng.uniform(0, 2 * np.pi, m)
    d = np.column_stack([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
    truth = np.sin(el)
    r = (0.01 * truth) ** 2
    s = 0.005 + 0.02 * (1.0 - el)  # a larger bias sd at the lower elevations
    z = truth + np.sqrt(r) * rng.standard_normal(m)
    for trend in ("none", "projected"):
        tpl = AngularProfile(mesh, 1, rc=1e-3, trend=trend)
        ys = bias_information(tpl, d, z, r, s, "barycentric")
        clean, biased = tpl.copy(), tpl.copy()
        clean.observe(d, z, r)
        u = 1.7
        biased.observe(d, z * (1.0 + u * s), r)
        e0, e1 = clean.estimate(), biased.estimate()
        con = consider_bias(clean, e0, [(ys, 1.0)])
        np.testing.assert_allclose((e1.mean - e0.mean) ** 2, u**2 * (con.var - e0.var),
                                   rtol=1e-7, atol=1e-14)
        # a constant sd at the median would not carry it
        flat = consider_bias(clean, e0, [(clean.y, float(np.median(s)))])
        assert not np.allclose(flat.var, con.var, rtol=1e-3)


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
    rows = fused_rows(out, "cylinder_1")
    assert rows  # each vehicle's observations, scaled by s(A_i), are a source
    sources = []
    for v, rs in rows.items():
        shadow = AngularProfile(prof.mesh, 1, trend=prof.trend)
        sv = area_model_for(cams[v]).pass_bias_sd("cylinder",
                                                  np.array([float(r["pixel_area"]) for r in rs]))
        shadow.observe(np.array([[float(r[f"dir_{c}"]) for c in "xyz"] for r in rs]),
                       sv * np.array([float(r["area_m2"]) for r in rs]),
                       np.array([float(r["variance_m4"]) for r in rs]))
        sources.append((shadow.y, 1.0))
    ref = consider_bias(prof, white, sources)
    np.testing.assert_allclose(est.var, ref.var, rtol=1e-10)  # the stored sigma considers it
    np.testing.assert_allclose(est.mean, white.mean, rtol=1e-10, atol=1e-12)
    assert (est.var > white.var * (1 + 1e-6)).any()  # the setting acts
