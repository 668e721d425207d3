"""The area observation model: derivatives against finite differences, file validation."""

import json
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sensors.camera import CameraModel
from sensors.errors import SensorValueError
from sensors.obsmodel import (
    GEOMETRY,
    INPUTS,
    SUN_REF_PERIMETER_PX,
    AreaInputs,
    AreaModel,
    CameraRecord,
    KindParams,
    find_model,
    sun_relative_azimuth_deg,
    sun_view_terms,
)

CAM = CameraModel.from_physical(12e-3)
PARAMS = KindParams(edge_loss_px=0.31, edge_loss_per_blur_px=0.12, edge_loss_per_dark_px=0.22,
                    var_edge_px2=0.4, var_noise_px2=0.2, var_read_px2=0.07, var_blur_px2=0.05,
                    light_power=1.0, shift_px=0.03, rel=0.01, near_fraction=0.8,
                    perspective_m2=2.0, edge_loss_per_sun1_px=-0.4, edge_loss_per_sun2_px=-0.3)

#: With the hidden top and the piecewise-linear corrections in log pixel area.
SHAPED = PARAMS.model_copy(update={
    "hidden_top_m2": 1.7, "var_area_px2": 0.02, "knots_log_px": (5.0, 7.0, 9.0),
    "area_corr": (-0.05, 0.01, 0.02), "log_var_corr": (0.8, -0.3, 0.1), "sun_size_power": 0.5})


def _model(**kinds):
    return AreaModel(CameraRecord.of(CAM), kinds or {"vehicle": PARAMS})


@settings(max_examples=60, deadline=None)
@given(a=st.floats(50, 5e4), p=st.floats(20, 900), r=st.floats(5, 400),
       th=st.floats(0, 0.35), b=st.floats(0, 4), e=st.floats(0.3, 3), near=st.floats(0, 0.95),
       light=st.floats(0.3, 1.2), sun=st.floats(-0.9, 0.9))
@pytest.mark.parametrize("params", [PARAMS, SHAPED], ids=["physical", "shaped"])
def test_jacobian_matches_central_differences(params, a, p, r, th, b, e, near, light, sun):
    m = _model(vehicle=params)
    x = AreaInputs(a, p, r, th, b, e, near, top_sin=0.1 if near > 0 else 0.0, light=light,
                   sun_cos1=sun, sun_cos2=2 * sun * sun - 0.81)
    _, jac = m.evaluate("vehicle", x)
    for k, name in enumerate(INPUTS):
        v = getattr(x, name)
        h = 1e-6 * max(abs(v), 1.0)
        lo = max(v - h, 0.0) if name not in ("exposure", "light") else v - h
        up, dn = x.replace(**{name: v + h}), x.replace(**{name: lo})
        fd = (m.evaluate("vehicle", up)[0] - m.evaluate("vehicle", dn)[0]) / (v + h - lo)
        # abs: one-sided differences at a domain edge (incidence 0) are O(h)
        assert jac[k] == pytest.approx(fd, rel=1e-5, abs=1e-5 * abs(m.evaluate("vehicle", x)[0]))


def test_geometry_is_the_pinhole_rule_on_axis_and_bias_is_a_pixel_band():
    m = _model()
    x = AreaInputs(1000.0, 130.0, 100.0)
    s = (100.0 / CAM.f_px) ** 2
    assert m.evaluate("vehicle", x)[0] == pytest.approx(
        s * (1000.0 + 0.31 * 130.0) * (1 + 2.0 / 100.0**2))
    # off axis: cos^3; near side: 1 - near_fraction near / range
    x2 = AreaInputs(1000.0, 130.0, 100.0, incidence_rad=0.3, near_m=0.9)
    assert m.evaluate("vehicle", x2)[0] == pytest.approx(
        m.evaluate("vehicle", x)[0] * math.cos(0.3) ** 3 * (1 - 0.8 * 0.9 / 100.0))


def test_covariance_terms():
    m = _model()
    x = AreaInputs(1000.0, 130.0, 100.0, blur_px=2.0, exposure=0.5, light=0.8)
    s = (100.0 / CAM.f_px) ** 2 * (1 + 2.0 / 100.0**2)
    corr = 1000.0 + (0.31 + 0.12 * 2.0 + 0.22 * (1 / 0.8 - 1)) * 130.0
    xe = 0.5 * 0.8  # the effective exposure: the camera's times the scene's light
    var_px = 130.0 * (0.4 + 0.2 / xe + 0.07 / xe**2 + 0.05 * 2.0) + (0.03 * 130) ** 2 \
        + (0.01 * corr) ** 2
    assert m.covariance("vehicle", x) == pytest.approx(s * s * var_px)
    assert m.evaluate("vehicle", x)[0] == pytest.approx(s * corr)
    # more exposure or more light, less noise; more blur, more variance
    assert m.covariance("vehicle", x.replace(exposure=2.0)) < m.covariance("vehicle", x)
    assert m.covariance("vehicle", x.replace(light=1.0)) < m.covariance("vehicle", x)
    assert m.covariance("vehicle", x.replace(blur_px=4.0)) > m.covariance("vehicle", x)
    # light_power sets how far the noise follows the light: 0, not at all; 2, as its square
    for q, xq in ((0.0, 0.5), (2.0, 0.5 * 0.8**2)):
        mq = _model(vehicle=PARAMS.model_copy(update={"light_power": q}))
        var_q = 130.0 * (0.4 + 0.2 / xq + 0.07 / xq**2 + 0.05 * 2.0) + (0.03 * 130) ** 2 \
            + (0.01 * corr) ** 2
        assert mq.covariance("vehicle", x) == pytest.approx(s * s * var_q)
    # light 1 is the reference of the band: no dark term there
    x1 = x.replace(light=1.0)
    assert m.evaluate("vehicle", x1)[0] == pytest.approx(
        s * (1000.0 + (0.31 + 0.12 * 2.0) * 130.0))


def test_hidden_top_and_corrections():
    m = _model(vehicle=SHAPED)
    plain = _model(vehicle=SHAPED.model_copy(update={
        "hidden_top_m2": 0.0, "knots_log_px": (), "area_corr": (), "log_var_corr": ()}))
    x = AreaInputs(math.exp(7.0), 130.0, 100.0, near_m=0.5, top_sin=0.2)
    x0 = x.replace(top_sin=0.0)
    # the hidden top adds hidden_top_m2 * top_sin; at a knot, c and v are the knot's values
    assert m.evaluate("vehicle", x)[0] - m.evaluate("vehicle", x0)[0] == pytest.approx(0.34)
    assert m.evaluate("vehicle", x0)[0] == pytest.approx(plain.evaluate("vehicle", x0)[0] * 1.01)
    no_v = _model(vehicle=SHAPED.model_copy(update={"log_var_corr": ()}))
    assert m.covariance("vehicle", x0) == pytest.approx(
        no_v.covariance("vehicle", x0) * math.exp(-0.3))
    # flat outside the knots
    lo, lo2 = x0.replace(pixel_area=50.0), x0.replace(pixel_area=80.0)
    r1 = m.evaluate("vehicle", lo)[0] / plain.evaluate("vehicle", lo)[0]
    r2 = m.evaluate("vehicle", lo2)[0] / plain.evaluate("vehicle", lo2)[0]
    assert r1 == pytest.approx(0.95) and r2 == pytest.approx(0.95)
    # the batch form equals the one-by-one form
    rng = np.random.default_rng(3)
    xs = [AreaInputs(float(rng.uniform(50, 3e4)), float(rng.uniform(30, 600)),
                     float(rng.uniform(10, 300)), float(rng.uniform(0, 0.3)),
                     float(rng.uniform(0, 3)), float(rng.uniform(0.4, 2)),
                     0.5, float(rng.uniform(0, 0.2)), float(rng.uniform(0.5, 1.0)),
                     *sun_view_terms(rng.normal(size=3) + np.array([0, 0, 3]), rng.normal(size=3)))
          for _ in range(30)]
    assert np.ptp([x.sun_cos1 for x in xs]) > 0.3
    cols = {k: np.array([getattr(x, k) for x in xs]) for k in (*INPUTS, *GEOMETRY)}
    assert "light" in cols
    area, var = m.predict("vehicle", cols)
    assert area == pytest.approx([m.evaluate("vehicle", x)[0] for x in xs], rel=1e-12)
    assert var == pytest.approx([m.covariance("vehicle", x) for x in xs], rel=1e-12)


def test_inputs_are_validated():
    with pytest.raises(SensorValueError, match="range_m"):
        AreaInputs(10.0, 5.0, 0.0)
    with pytest.raises(SensorValueError, match="exposure"):
        AreaInputs(10.0, 5.0, 10.0, exposure=float("nan"))
    for bad in (0.0, -0.5, float("inf")):
        with pytest.raises(SensorValueError, match=r"light=.*out of its domain"):
            AreaInputs(10.0, 5.0, 10.0, light=bad)
    with pytest.raises(SensorValueError, match="no kind 'tree'"):
        _model().evaluate("tree", AreaInputs(10.0, 5.0, 10.0))


def test_file_round_trip_and_lookup(tmp_path):
    m = _model(square=PARAMS, vehicle=PARAMS)
    m.diagnostics["note"] = "test"
    m.save(tmp_path / "area_xcd_x710cr_12mm.json")
    back = find_model(tmp_path, CAM)
    assert back.kinds == m.kinds and back.diagnostics["note"] == "test"
    x = AreaInputs(500.0, 90.0, 60.0)
    assert back.covariance("square", x) == m.covariance("square", x)
    with pytest.raises(SensorValueError, match=r"no area calibration .* f = 1290.3 px"):
        find_model(tmp_path, CameraModel.from_physical(6e-3))
    with pytest.raises(SensorValueError, match="calibrate that camera"):
        back.check_camera(CameraModel.from_physical(6e-3))


@pytest.mark.parametrize("edit, match", [
    (lambda d: d.update(format="other"), r"format: Value error, format 'other'"),
    (lambda d: d.update(version=2), "version"),
    (lambda d: d["kinds"]["vehicle"].pop("var_edge_px2"), r"kinds.vehicle.var_edge_px2: Field "
                                                           "required"),
    (lambda d: d["kinds"]["vehicle"].update(var_edge_px2=-1.0),
     r"kinds.vehicle.var_edge_px2: .*greater than or equal to 0 \(got -1.0\)"),
    (lambda d: d["kinds"]["vehicle"].update(rel=float("nan")), r"kinds.vehicle.rel"),
    (lambda d: d["kinds"]["vehicle"].update(colour=3), r"kinds.vehicle.colour: Extra inputs"),
    (lambda d: d["camera"].update(focal_length_px=0), r"camera.focal_length_px"),
    (lambda d: d["kinds"]["vehicle"].update(knots_log_px=[5.0, 4.0]), r"not strictly ascending"),
    (lambda d: d["kinds"]["vehicle"].update(knots_log_px=[5.0, 6.0], area_corr=[0.1]),
     r"area_corr has 1 values for 2 knots"),
    (lambda d: d["kinds"]["vehicle"].update(knots_log_px=[5.0, 6.0], log_var_corr=[0.1, 9.0]),
     r"log_var_corr .* within \+-5"),
    (lambda d: d.update(kinds={}), r"kinds: .*at least 1"),
])
def test_bad_files_name_the_key(tmp_path, edit, match):
    d = _model().to_dict()
    edit(d)
    p = tmp_path / "area_bad.json"
    p.write_text(json.dumps(d))
    with pytest.raises(SensorValueError, match=match) as ei:
        AreaModel.load(p)
    assert "area_bad.json" in str(ei.value)


def test_unreadable_files(tmp_path):
    p = tmp_path / "area_x.json"
    p.write_text("{not json")
    with pytest.raises(SensorValueError, match="not valid JSON"):
        AreaModel.load(p)
    with pytest.raises(SensorValueError, match="cannot read"):
        AreaModel.load(tmp_path / "missing.json")


def test_shipped_files_load_and_cover_the_scenario_cameras():
    from sim.calibrate import area_model_for

    for f in (6e-3, 8e-3, 12e-3):
        m = area_model_for(CameraModel.from_physical(f))
        assert set(m.kinds) == {"square", "cylinder", "vehicle"}
        assert m.diagnostics["held_out_ok"] in (True, False)
    # the default distorted XCD-X710CR has the 12 mm lens's focal length
    assert area_model_for(CameraModel.xcd_x710cr()).camera.focal_length_mm == pytest.approx(12)
    assert np.isfinite(m.covariance("square", AreaInputs(100.0, 40.0, 50.0)))


PASS = {"sd_rel": 0.012, "sd_rel_se": 0.003, "mean_rel": -0.004, "instances": 24,
        "views_per_instance": 16, "seed": 30120, "attempts": 30, "site_tile_m": 4.0}


def test_pass_bias_sd_with_and_without_the_key(tmp_path):
    m = _model(square=PARAMS, vehicle=PARAMS)
    m.save(tmp_path / "area_old.json")
    old = AreaModel.load(tmp_path / "area_old.json")  # a file from before the pass bias
    assert old.pass_bias_sd("square") == 0.0
    assert "pass_bias" not in json.loads((tmp_path / "area_old.json").read_text())["kinds"][
        "square"]
    d = m.to_dict()
    d["kinds"]["vehicle"]["pass_bias"] = dict(PASS)
    (tmp_path / "area_new.json").write_text(json.dumps(d, indent=1) + "\n")
    new = AreaModel.load(tmp_path / "area_new.json")
    assert new.pass_bias_sd("vehicle") == 0.012
    assert new.pass_bias_sd("square") == 0.0
    assert new.params("vehicle").pass_bias.instances == 24
    # the model's other terms are those of the file without it
    x = AreaInputs(500.0, 90.0, 60.0)
    assert new.covariance("vehicle", x) == old.covariance("vehicle", x)
    # it round-trips: saved again, the same JSON text
    new.save(tmp_path / "area_again.json")
    assert (tmp_path / "area_again.json").read_text() == (tmp_path / "area_new.json").read_text()
    with pytest.raises(SensorValueError, match=r"no kind 'tree', only \['square', 'vehicle'\]"):
        new.pass_bias_sd("tree")
    # a pass bias measured before the random sites: every pass at the one site
    d["kinds"]["vehicle"]["pass_bias"] = {k: v for k, v in PASS.items() if k != "site_tile_m"}
    (tmp_path / "area_sited.json").write_text(json.dumps(d, indent=1) + "\n")
    assert AreaModel.load(tmp_path / "area_sited.json").params("vehicle").pass_bias.site_tile_m == 0


SIZE = {"ref_px": 1000.0, "sd_ref_rel": 0.004, "sd_floor_rel": 0.0005, "power": 1.5,
        "range_px": [60.0, 40000.0]}


def test_pass_bias_size_law_against_its_formula(tmp_path):
    d = _model(vehicle=PARAMS).to_dict()
    d["kinds"]["vehicle"]["pass_bias"] = {**PASS, "size": SIZE}
    (tmp_path / "area_size.json").write_text(json.dumps(d, indent=1) + "\n")
    m = AreaModel.load(tmp_path / "area_size.json")
    for a in (60.0, 100.0, 1000.0, 7000.0, 40000.0):
        want = math.sqrt(0.0005**2 + 0.004**2 * (1000.0 / a) ** 1.5)
        assert m.pass_bias_sd("vehicle", a) == pytest.approx(want, rel=1e-12)
    # flat outside the passes' range, the one figure without a size
    assert m.pass_bias_sd("vehicle", 10.0) == m.pass_bias_sd("vehicle", 60.0)
    assert m.pass_bias_sd("vehicle", 1e6) == m.pass_bias_sd("vehicle", 40000.0)
    assert m.pass_bias_sd("vehicle") == 0.012
    np.testing.assert_allclose(m.params("vehicle").pass_bias.size.sd(np.array([100.0, 1000.0])),
                               [m.pass_bias_sd("vehicle", 100.0), m.pass_bias_sd("vehicle", 1e3)])
    for bad in (0.0, -5.0, float("nan"), float("inf"), True, "big", [1.0, "x"]):
        with pytest.raises(SensorValueError, match=r"pass_bias_sd\('vehicle'\): pixel_area="):
            m.pass_bias_sd("vehicle", bad)
    with pytest.raises(SensorValueError, match=r"pixel_area\[2\]=-1.0, expected finite"):
        m.pass_bias_sd("vehicle", np.array([100.0, 50.0, -1.0]))
    # vectorised: each element as the scalar call, and a kind without a pass bias gives zeros
    a = np.array([[30.0, 100.0], [2500.0, 1e5]])
    got = m.pass_bias_sd("vehicle", a)
    assert got.shape == (2, 2)
    np.testing.assert_allclose(got, [[m.pass_bias_sd("vehicle", float(x)) for x in row]
                                     for row in a], rtol=1e-14)
    no = _model(square=PARAMS)
    assert no.pass_bias_sd("square", a).tolist() == [[0.0, 0.0], [0.0, 0.0]]
    # a file without the size law: the one figure at every size
    d["kinds"]["vehicle"]["pass_bias"] = dict(PASS)
    (tmp_path / "area_nosize.json").write_text(json.dumps(d, indent=1) + "\n")
    nosize = AreaModel.load(tmp_path / "area_nosize.json")
    assert nosize.pass_bias_sd("vehicle", 100.0) == 0.012
    assert nosize.pass_bias_sd("vehicle", a).tolist() == [[0.012, 0.012], [0.012, 0.012]]


@pytest.mark.parametrize("edit, match", [
    ({"sd_rel": -0.01}, r"kinds.vehicle.pass_bias.sd_rel: .*greater than or equal to 0 "
                        r"\(got -0.01\)"),
    ({"sd_rel": float("nan")}, r"kinds.vehicle.pass_bias.sd_rel: .*finite"),
    ({"sd_rel": float("inf")}, r"kinds.vehicle.pass_bias.sd_rel: .*finite"),
    ({"sd_rel_se": float("nan")}, r"kinds.vehicle.pass_bias.sd_rel_se"),
    ({"mean_rel": float("-inf")}, r"kinds.vehicle.pass_bias.mean_rel"),
    ({"instances": 1}, r"kinds.vehicle.pass_bias.instances: .*greater than or equal to 2"),
    ({"views_per_instance": 2}, r"kinds.vehicle.pass_bias.views_per_instance"),
    ({"sd_rel": "big"}, r"kinds.vehicle.pass_bias.sd_rel: .*valid number"),
    ({"colour": 1}, r"kinds.vehicle.pass_bias.colour: Extra inputs"),
    (None, r"kinds.vehicle.pass_bias.sd_rel: Field required"),
    ({"size": {**SIZE, "power": -1.0}}, r"kinds.vehicle.pass_bias.size.power: .*greater than"),
    ({"size": {**SIZE, "sd_ref_rel": float("nan")}}, r"pass_bias.size.sd_ref_rel: .*finite"),
    ({"size": {**SIZE, "range_px": [500.0, 50.0]}},
     r"pass_bias.size: .*range_px \[500.0, 50.0\]: expected 0 < low <= high"),
    ({"size": {**SIZE, "range_px": [0.0, 50.0]}}, r"pass_bias.size: .*expected 0 < low"),
    ({"size": {**SIZE, "ref_px": 0}}, r"pass_bias.size.ref_px: .*greater than 0"),
    ({"size": {k: v for k, v in SIZE.items() if k != "power"}},
     r"pass_bias.size.power: Field required"),
])
def test_bad_pass_bias_is_refused_naming_file_and_key(tmp_path, edit, match):
    d = _model().to_dict()
    pb = dict(PASS)
    if edit is None:
        pb.pop("sd_rel")
    else:
        pb.update(edit)
    d["kinds"]["vehicle"]["pass_bias"] = pb
    p = tmp_path / "area_bad.json"
    p.write_text(json.dumps(d))  # NaN and Infinity as JSON's extension literals
    with pytest.raises(SensorValueError, match=match) as ei:
        AreaModel.load(p)
    assert "area_bad.json" in str(ei.value)


DIRECTION = {"frac": 0.44, "frac_se": 0.05, "frame_frac": 0.3, "passes": 64,
             "views_per_pass": 16, "jitter_px": 2.0, "turn_deg": 0.0, "reroll_deg": 0.0,
             "seed": 30620}


def test_direction_frac_with_and_without_the_key(tmp_path):
    m = _model(square=PARAMS, vehicle=PARAMS)
    assert m.direction_frac("vehicle") == 0.0  # not measured
    d = m.to_dict()
    d["kinds"]["vehicle"]["direction"] = dict(DIRECTION)
    (tmp_path / "area_dir.json").write_text(json.dumps(d, indent=1) + "\n")
    new = AreaModel.load(tmp_path / "area_dir.json")
    assert new.direction_frac("vehicle") == 0.44
    assert new.direction_frac("square") == 0.0
    assert new.params("vehicle").direction.passes == 64
    x = AreaInputs(500.0, 90.0, 60.0)  # one view's variance is what it was
    assert new.covariance("vehicle", x) == m.covariance("vehicle", x)
    new.save(tmp_path / "area_again.json")
    assert (tmp_path / "area_again.json").read_text() == (tmp_path / "area_dir.json").read_text()
    with pytest.raises(SensorValueError, match=r"no kind 'tree'"):
        new.direction_frac("tree")


@pytest.mark.parametrize("edit, match", [
    ({"frac": 1.2}, r"kinds.vehicle.direction.frac: .*less than or equal to 1"),
    ({"frac": float("nan")}, r"kinds.vehicle.direction.frac: .*finite"),
    ({"frame_frac": -0.1}, r"kinds.vehicle.direction.frame_frac: .*greater than or equal"),
    ({"jitter_px": 0.0}, r"kinds.vehicle.direction.jitter_px: .*greater than 0"),
    ({"passes": 1}, r"kinds.vehicle.direction.passes: .*greater than or equal to 2"),
    ({"turn_deg": 90.0}, r"kinds.vehicle.direction.turn_deg: .*less than or equal to 45"),
    ({"shade": 1}, r"kinds.vehicle.direction.shade: Extra inputs"),
])
def test_bad_direction_share_is_refused_naming_file_and_key(tmp_path, edit, match):
    d = _model().to_dict()
    d["kinds"]["vehicle"]["direction"] = {**DIRECTION, **edit}
    p = tmp_path / "area_bad.json"
    p.write_text(json.dumps(d))
    with pytest.raises(SensorValueError, match=match) as ei:
        AreaModel.load(p)
    assert "area_bad.json" in str(ei.value)


def test_sun_terms_follow_the_views_azimuth_from_the_suns():
    """``sun_view_terms`` is ``(h cos d, h cos 2d)`` with ``h`` the cosine of the sun's elevation
    and ``d`` the view's azimuth less the sun's, whatever the vectors' lengths and elevations."""
    el = math.radians(35.0)
    h = math.cos(el)
    for az_sun in (0.0, 1.1, -2.5):
        sun = 3.0 * np.array([h * math.sin(az_sun), h * math.cos(az_sun), math.sin(el)])
        for d in (0.0, 0.4, math.pi / 2, 2.0, math.pi, -1.3):
            az, v_el = az_sun + d, 0.6
            view = 40.0 * np.array([math.cos(v_el) * math.sin(az), math.cos(v_el) * math.cos(az),
                                    math.sin(v_el)])
            c1, c2 = sun_view_terms(sun, view)
            assert (c1, c2) == pytest.approx((h * math.cos(d), h * math.cos(2 * d)), abs=1e-12)
    # sun behind the camera: (h, h); facing it: (-h, h); side-on: (0, -h)
    s = np.array([0.0, h, math.sin(el)])
    assert sun_view_terms(s, [0, 5, 1]) == pytest.approx((h, h))
    assert sun_view_terms(s, [0, -5, 1]) == pytest.approx((-h, h))
    assert sun_view_terms(s, [5, 0, 1]) == pytest.approx((0.0, -h), abs=1e-12)
    # undefined azimuths: an overhead sun, a view from straight above
    assert sun_view_terms([0, 0, 1], [3, 4, 1]) == (0.0, 0.0)
    assert sun_view_terms(s, [0, 0, 7]) == (0.0, 0.0)


def test_sun_relative_azimuth_inverts_the_sun_terms():
    """``sun_relative_azimuth_deg`` gives ``|d|`` back from ``h cos d`` and ``h cos 2d``."""
    rng = np.random.default_rng(5)
    el = rng.uniform(0.2, 1.3, 200)
    d = rng.uniform(-math.pi, math.pi, 200)
    h = np.cos(el)
    got = sun_relative_azimuth_deg(h * np.cos(d), h * np.cos(2 * d))
    np.testing.assert_allclose(got, np.degrees(np.abs(d)), atol=1e-6)
    # through sun_view_terms itself: the sun at azimuth 30 deg, views all round
    sun = [math.sin(math.radians(30)) * 0.6, math.cos(math.radians(30)) * 0.6, 0.8]
    for az in (30.0, 75.0, 210.0, 300.0):
        t = sun_view_terms(sun, [math.sin(math.radians(az)), math.cos(math.radians(az)), 0.4])
        want = abs((az - 30.0 + 180.0) % 360.0 - 180.0)
        assert sun_relative_azimuth_deg([t[0]], [t[1]])[0] == pytest.approx(want, abs=1e-4)
    assert sun_relative_azimuth_deg(np.zeros(1), np.zeros(1))[0] == 0.0  # overhead sun


def test_sun_terms_widen_the_band_by_their_coefficients():
    m = _model()
    x = AreaInputs(1000.0, 130.0, 100.0)
    xs = x.replace(sun_cos1=0.6, sun_cos2=-0.2)
    s = (100.0 / CAM.f_px) ** 2 * (1 + 2.0 / 100.0**2)
    band = 0.31 - 0.4 * 0.6 - 0.3 * -0.2
    assert m.evaluate("vehicle", xs)[0] == pytest.approx(s * (1000.0 + band * 130.0))
    # the jacobian's perimeter entry is the band the sun sets
    assert m.evaluate("vehicle", xs)[1][1] == pytest.approx(s * band)
    # the variance sees the band only through the corrected area's relative term
    v0 = m.covariance("vehicle", x)
    vs = m.covariance("vehicle", xs)
    d_rel = s * s * 0.01**2 * ((1000.0 + band * 130.0) ** 2 - (1000.0 + 0.31 * 130.0) ** 2)
    assert vs - v0 == pytest.approx(d_rel)
    # files without the sun's terms: no effect
    plain = _model(vehicle=PARAMS.model_copy(update={"edge_loss_per_sun1_px": 0.0,
                                                     "edge_loss_per_sun2_px": 0.0}))
    assert plain.evaluate("vehicle", xs)[0] == pytest.approx(plain.evaluate("vehicle", x)[0])


def test_sun_size_power_scales_the_sun_terms_alone_by_the_perimeter():
    """With ``sun_size_power`` w the sun's band terms are multiplied by ``(100 / P)^w``: the
    same as w = 0 with both sun inputs so multiplied, and nothing else changes."""
    w = 0.5
    m0 = _model()
    mw = _model(vehicle=PARAMS.model_copy(update={"sun_size_power": w}))
    s = (100.0 / CAM.f_px) ** 2 * (1 + 2.0 / 100.0**2)
    for P in (25.0, 100.0, 400.0, 1600.0):
        x = AreaInputs(4000.0, P, 100.0, sun_cos1=0.6, sun_cos2=-0.2)
        k = (SUN_REF_PERIMETER_PX / P) ** w
        band = 0.31 + (-0.4 * 0.6 - 0.3 * -0.2) * k
        assert mw.evaluate("vehicle", x)[0] == pytest.approx(s * (4000.0 + band * P))
        # a Python float (the run's CSV writes its repr; a numpy scalar's is not a number)
        assert type(mw.evaluate("vehicle", x)[0]) is float
        if k <= 1.0:  # the scaled inputs stay within [-1, 1]
            xk = x.replace(sun_cos1=0.6 * k, sun_cos2=-0.2 * k)
            assert mw.evaluate("vehicle", x)[0] == pytest.approx(m0.evaluate("vehicle", xk)[0])
            assert mw.covariance("vehicle", x) == pytest.approx(m0.covariance("vehicle", xk))
            cols = {n: np.array([getattr(x, n)]) for n in INPUTS + GEOMETRY}
            colk = {**cols, "sun_cos1": np.array([0.6 * k]), "sun_cos2": np.array([-0.2 * k])}
            np.testing.assert_allclose(mw.predict("vehicle", cols), m0.predict("vehicle", colk))
        # without the sun, w changes nothing
        x0 = x.replace(sun_cos1=0.0, sun_cos2=0.0)
        assert mw.evaluate("vehicle", x0)[0] == pytest.approx(m0.evaluate("vehicle", x0)[0])
    # out of its range it is refused
    with pytest.raises(ValueError, match="sun_size_power"):
        PARAMS.model_validate({**PARAMS.model_dump(), "sun_size_power": -0.5})


@pytest.mark.parametrize("key", ["sun_cos1", "sun_cos2"])
@pytest.mark.parametrize("bad", [1.5, -1.01, float("nan")])
def test_sun_terms_are_validated(key, bad):
    with pytest.raises(SensorValueError, match=rf"{key}=.*out of its domain"):
        AreaInputs(10.0, 5.0, 10.0, **{key: bad})
