"""The pass-level relative bias measured in calibration (``sim.calibrate.measure_pass_bias``,
``angprof calibrate --pass-bias``): the statistic against hand computations and synthetic
passes, the rows it uses, a pass's narrow sampling, the file update and the CLI."""

import json
import math
import shutil

import numpy as np
import pytest

from sensors.calibration import INPUT_COLUMNS, CalibrationSet, render_views
from sensors.camera import CameraModel
from sensors.obsmodel import AreaInputs, AreaModel, domain_mask
from sim.calibrate import (
    AIR,
    CALIBRATION_DIR,
    CALIBRATION_SITE,
    CLUTTER_RING_M,
    GROUND,
    PASS_HALF_WIDTHS,
    area_model_for,
    calibration_clutter,
    file_name,
    fit_pass_bias_size,
    measure_pass_bias,
    pass_bias_statistic,
    pass_residuals,
    pass_sampling,
    pass_seed,
    pass_site,
    targets,
    write_pass_bias,
)
from sim.cli import main
from sim.errors import SimError
from sim.world import Ground

CAM12 = CameraModel.from_physical(12e-3)
CAM6 = CameraModel.from_physical(6e-3)


def _synthetic_passes(rng, k, views, sd, mean, white_sd):
    """Instance means and white parts of ``k`` passes: a bias ``N(mean, sd^2)`` per pass plus
    ``views`` white errors of sd ``white_sd`` each."""
    b = rng.normal(mean, sd, k)
    e = rng.normal(0.0, white_sd, (k, views))
    return b + e.mean(axis=1), np.full(k, white_sd**2 / views)


def test_statistic_against_a_hand_computation():
    st = pass_bias_statistic(np.array([0.01, -0.02, 0.03]), np.array([1e-5, 2e-5, 0.0]),
                             np.random.default_rng(1))
    # mean(m^2) = (1 + 4 + 9) e-4 / 3 = 4.6667e-4, mean(w) = 1e-5
    assert st["sd_rel"] == pytest.approx(math.sqrt(14e-4 / 3 - 1e-5), rel=1e-12)
    assert st["mean_rel"] == pytest.approx(0.02 / 3, rel=1e-12)
    assert st["sd_rel_se"] > 0
    # the white part larger than the means' spread: 0, not a square root of a negative
    st0 = pass_bias_statistic(np.array([0.001, -0.001]), np.array([1e-4, 1e-4]),
                              np.random.default_rng(1))
    assert st0["sd_rel"] == 0.0


def test_statistic_recovers_a_known_bias_within_its_spread():
    """Known per-pass biases (sd 1 %, mean +0.3 %: the RMS about zero is 1.044 %) under white
    errors of 2 % per view, 16 views: the estimate lies within 3 of its standard errors of the
    truth, and the bootstrap's standard error matches the estimate's spread over repeats."""
    true = math.hypot(0.01, 0.003)
    est, se = [], []
    for i in range(150):
        rng = np.random.default_rng([7, i])
        m, w = _synthetic_passes(rng, 24, 16, 0.01, 0.003, 0.02)
        st = pass_bias_statistic(m, w, rng, n_boot=400)
        est.append(st["sd_rel"])
        se.append(st["sd_rel_se"])
    est, se = np.array(est), np.array(se)
    assert abs(np.mean(est) - true) < 3 * np.std(est) / math.sqrt(est.size)  # ~unbiased
    assert np.mean(np.abs(est - true) < 3 * se) > 0.95
    assert np.median(se) == pytest.approx(np.std(est), rel=0.3)
    # one large measurement: close
    m, w = _synthetic_passes(np.random.default_rng(3), 4000, 16, 0.01, 0.003, 0.02)
    st = pass_bias_statistic(m, w, np.random.default_rng(4))
    assert st["sd_rel"] == pytest.approx(true, abs=3 * st["sd_rel_se"])
    assert st["sd_rel_se"] < 0.0005
    assert st["mean_rel"] == pytest.approx(0.003, abs=0.0006)


def test_pure_white_noise_gives_about_zero():
    """No pass bias: the raw RMS of the instance means is the white part's (0.5 %), the
    de-noised figure is far below it."""
    m, w = _synthetic_passes(np.random.default_rng(5), 2000, 16, 0.0, 0.0, 0.02)
    raw = math.sqrt(np.mean(m**2))
    assert raw == pytest.approx(0.005, rel=0.05)
    st = pass_bias_statistic(m, w, np.random.default_rng(6))
    assert st["sd_rel"] < 0.3 * raw
    assert st["sd_rel"] < 3 * st["sd_rel_se"] + 1e-12
    # without the subtraction the same numbers would claim a 0.5 % bias
    assert pass_bias_statistic(m, 0 * w, np.random.default_rng(6))["sd_rel"] == \
        pytest.approx(raw)


@pytest.mark.parametrize("m, w, match", [
    ([0.01], [0.0], "K >= 2"), ([0.01, 0.02], [0.0], "shapes"),
    ([0.01, float("nan")], [0.0, 0.0], "finite"), ([0.01, 0.02], [0.0, -1e-6], ">= 0"),
])
def test_statistic_refuses_bad_numbers(m, w, match):
    with pytest.raises(SimError, match=match):
        pass_bias_statistic(np.array(m), np.array(w), np.random.default_rng(0))


def test_residuals_are_the_models_inside_its_domain_only():
    """Each row's relative residual and variance as ``evaluate`` / ``covariance`` give them one
    by one; rows outside the model's domain (``domain_mask``) are left out."""
    model = area_model_for(CAM12)
    p = model.params("vehicle")
    rng = np.random.default_rng(2)
    n = 12
    A = np.exp(rng.uniform(np.log(100.0), np.log(5000.0), n))
    A[:3] = [200.0, 340.0, 351.0]  # around the vehicle's 350 px
    cols = {"pixel_area": A, "perimeter_px": 4.5 * np.sqrt(A), "range_m": rng.uniform(30, 200, n),
            "incidence_rad": rng.uniform(0, 0.2, n), "blur_px": np.zeros(n),
            "exposure": np.ones(n), "light": np.full(n, 0.8), "near_m": np.zeros(n),
            "top_sin": np.zeros(n), "sun_cos1": rng.uniform(-0.7, 0.7, n),
            "sun_cos2": rng.uniform(-0.7, 0.7, n),
            "true_area_m2": rng.uniform(5.0, 8.0, n), "elevation_rad": np.full(n, 0.5),
            "seed": np.zeros(n)}
    cs = CalibrationSet("vehicle", cols, n)
    inside = domain_mask(A, cols["perimeter_px"], p.min_pixel_area, p.min_width_px)
    assert 0 < inside.sum() < n
    r, v = pass_residuals(model, cs)
    want_r, want_v = [], []
    for i in np.flatnonzero(inside):
        x = AreaInputs(**{k: float(cols[k][i]) for k in INPUT_COLUMNS})
        t = cols["true_area_m2"][i]
        want_r.append((model.evaluate("vehicle", x)[0] - t) / t)
        want_v.append(model.covariance("vehicle", x) / t**2)
    assert np.allclose(r, want_r, rtol=1e-12) and np.allclose(v, want_v, rtol=1e-12)


@pytest.mark.parametrize("cam, sampling", [(CAM12, AIR), (CAM6, GROUND)])
def test_a_pass_sampling_is_one_operating_point_with_the_azimuth_free(ctx, cam, sampling):
    """The views of one pass keep the range within +-3 %, the elevation within +-1 deg (the
    UGV's: the mast's height within 1 %), one roll and one sun; their azimuth goes round."""
    t = next(t for t in targets(np.random.default_rng(8), clutter=False)
             if t.kind == "vehicle")
    rng = np.random.default_rng(9)
    sp = pass_sampling(sampling, cam, t, rng)
    assert sp.range_m[1] / sp.range_m[0] == pytest.approx((1 + PASS_HALF_WIDTHS["size_rel"]) ** 2)
    assert sampling.range_m[0] <= sp.range_m[0] * 1.03 and sp.range_m[1] / 1.03 <= \
        sampling.range_m[1]
    assert sp.roll_deg[0] == sp.roll_deg[1]
    assert sp.sun_azimuth_deg[1] - sp.sun_azimuth_deg[0] == pytest.approx(2.0)
    assert sp.blur_fraction == sampling.blur_fraction and sp.blur_px == sampling.blur_px
    if sampling.camera_height_m is None:
        assert sp.elevation_deg[1] - sp.elevation_deg[0] <= 2.0 + 1e-12
        assert sp.roll_sign in (1, -1)
    else:
        assert sp.camera_height_m[1] / sp.camera_height_m[0] == pytest.approx(1.01 / 0.99)
        assert sp.roll_deg == (0.0, 0.0)
    cs = render_views(t, cam, 8, rng, sp, ctx=ctx)
    assert len(cs) >= 6
    c = cs.columns
    assert np.all((c["range_m"] >= sp.range_m[0] * 0.999) & (c["range_m"] <= sp.range_m[1] * 1.001))
    el = np.degrees(c["elevation_rad"])
    assert np.ptp(el) < 2.5  # the observed direction's elevation: the drawn one +-1 deg
    # the azimuth goes round: the vehicle's true area (long side against end on) varies
    # by far more than the +-3 % of range and +-1 deg of elevation could make it
    assert np.ptp(c["true_area_m2"]) / np.mean(c["true_area_m2"]) > 0.2


def test_small_real_measurement_is_finite_and_uses_domain_rows_only(ctx):
    """K = 3, V = 4, the 12 mm camera's cylinder: finite figures, every instance with 4..V
    views inside the domain, the seed of the camera, and the same numbers again from the
    same seed."""
    model = area_model_for(CAM12)
    res, rows = measure_pass_bias(CAM12, model, AIR, instances=3, views=4, kinds=("cylinder",),
                                  ctx=ctx)
    pb = res["cylinder"]
    assert pb.instances == 3 and pb.views_per_instance == 4 and pb.seed == pass_seed(CAM12)
    assert pb.seed == 30120 and pb.attempts >= 3
    for key in ("sd_rel", "sd_rel_se", "mean_rel"):
        assert math.isfinite(getattr(pb, key))
    assert all(4 <= r["views"] <= 4 for r in rows["cylinder"])
    # each pass at its own phase of the ground's texture: distinct sites within one tile
    sites = np.array([r["site"] for r in rows["cylinder"]])
    off = sites - np.array(CALIBRATION_SITE)
    assert ((off >= 0) & (off < Ground().tile_m)).all() and len({tuple(x) for x in sites}) == 3
    assert pb.site_tile_m == Ground().tile_m
    assert pb.mean_rel == pytest.approx(np.mean([r["mean"] for r in rows["cylinder"]]))
    # each pass's median pixel area (what bench_pass_bias_size bins by), a blob's size
    assert all(model.params("cylinder").min_pixel_area <= r["pixel_area"] < 1024 * 768
               for r in rows["cylinder"])
    again, _ = measure_pass_bias(CAM12, model, AIR, instances=3, views=4, kinds=("cylinder",),
                                 ctx=ctx)
    assert again["cylinder"] == pb
    with pytest.raises(SimError, match="instances=1"):
        measure_pass_bias(CAM12, model, AIR, instances=1, views=4, ctx=ctx)
    with pytest.raises(SimError, match="views per instance=3"):
        measure_pass_bias(CAM12, model, AIR, instances=2, views=3, ctx=ctx)


def test_targets_and_their_clutter_stand_at_the_site_given():
    site = (CALIBRATION_SITE[0] + 1.7, CALIBRATION_SITE[1] + 3.2)
    for t in targets(np.random.default_rng(5), site=site):
        assert tuple(t.known.centre_enu[:2]) == pytest.approx(site)
    clutter = calibration_clutter(np.random.default_rng(5), site=site)
    d = np.hypot(*(np.array([c.position_enu[:2] for c in clutter]) - np.array(site)).T)
    assert ((d >= CLUTTER_RING_M[0] - 1e-9) & (d <= CLUTTER_RING_M[1] + 1e-9)).all()
    a, b = (pass_site(np.random.default_rng(k)) for k in (1, 2))
    assert a != b and a == pass_site(np.random.default_rng(1))


def _sized_passes(rng, k, floor, ref, power, white_sd=0.002, views=16):
    """``k`` passes at log-uniform median pixel areas 50-50,000 px, each with a bias of sd
    ``sqrt(floor^2 + ref^2 (1000 / A)^power)`` and ``views`` white errors of sd ``white_sd``."""
    a = np.exp(rng.uniform(math.log(50.0), math.log(50_000.0), k))
    s = np.sqrt(floor**2 + ref**2 * (1000.0 / a) ** power)
    w = np.full(k, white_sd**2 / views)
    return s * rng.standard_normal(k) + np.sqrt(w) * rng.standard_normal(k), w, a


@pytest.mark.parametrize("floor, ref, power", [(0.0005, 0.004, 1.5), (0.0, 0.01, 1.0),
                                               (0.003, 0.0, 1.0)])
def test_size_law_recovers_a_known_law(floor, ref, power):
    """Twenty seeded sets of 192 passes: the fitted sd at 100, 1000 and 10,000 px averages
    within 5 % of the law's, and one set's lies within 4 of its spread."""
    rng = np.random.default_rng(17)
    sizes = np.array([100.0, 1000.0, 10_000.0])
    true = np.sqrt(floor**2 + ref**2 * (1000.0 / sizes) ** power)
    got = []
    for _ in range(20):
        law = fit_pass_bias_size(*_sized_passes(rng, 192, floor, ref, power))
        assert law is not None and law.ref_px == 1000.0
        assert 50.0 <= law.range_px[0] < law.range_px[1] <= 50_000.0
        got.append(law.sd(sizes))
    got = np.array(got)
    np.testing.assert_allclose(got.mean(axis=0), true, rtol=0.05)
    assert np.all(np.abs(got - true) <= 4 * got.std(axis=0) + 1e-6)


def test_size_law_is_not_fitted_where_it_cannot_be_told():
    rng = np.random.default_rng(3)
    m, w, a = _sized_passes(rng, 192, 0.001, 0.004, 1.0)
    assert fit_pass_bias_size(m[:23], w[:23], a[:23]) is None  # too few passes
    narrow = np.linspace(400.0, 1500.0, 192)  # a span under 4x
    assert fit_pass_bias_size(m, w, narrow) is None
    assert fit_pass_bias_size(m, w, a) is not None


@pytest.mark.parametrize("edit, match", [
    ({"a": np.zeros(30)}, "pixel areas \\(> 0\\)"),
    ({"m": np.full(30, np.nan)}, "must be finite"),
    ({"w": -np.ones(30)}, "white parts \\(>= 0\\)"),
    ({"a": np.ones(29)}, "expected three \\(K,\\) arrays"),
])
def test_size_law_refuses_bad_arrays(edit, match):
    rng = np.random.default_rng(4)
    m, w, a = _sized_passes(rng, 30, 0.001, 0.004, 1.0)
    args = {"m": m, "w": w, "a": a, **edit}
    with pytest.raises(SimError, match=match):
        fit_pass_bias_size(args["m"], args["w"], args["a"])


def test_writing_adds_the_key_and_changes_nothing_else(tmp_path):
    from sensors.obsmodel import PassBias

    src = CALIBRATION_DIR / file_name(CAM12)
    path = tmp_path / src.name
    before = json.loads(src.read_text())
    for k in before["kinds"].values():  # a file from before the pass bias
        k.pop("pass_bias", None)
    path.write_text(json.dumps(before, indent=1) + "\n")
    pb = {"square": PassBias(sd_rel=0.004, sd_rel_se=0.001, mean_rel=0.001, instances=24,
                             views_per_instance=16, seed=30120, attempts=25)}
    write_pass_bias(path, pb)
    after = json.loads(path.read_text())
    assert after["kinds"]["square"].pop("pass_bias") == pb["square"].model_dump(exclude_none=True)
    assert after == before
    assert AreaModel.load(path).pass_bias_sd("square") == 0.004
    assert AreaModel.load(path).pass_bias_sd("vehicle") == 0.0
    assert not list(tmp_path.glob("*.tmp"))
    # measured again: replaced, the rest still as it was
    pb2 = {"square": pb["square"].model_copy(update={"sd_rel": 0.005})}
    write_pass_bias(path, pb2)
    again = json.loads(path.read_text())
    assert again["kinds"]["square"].pop("pass_bias")["sd_rel"] == 0.005
    assert again == before


@pytest.mark.parametrize("argv, match", [
    (["--pass-bias", "--instances", "1"], "--instances: expected an integer >= 2, got 1"),
    (["--pass-bias", "--views-per-instance", "3"],
     "--views-per-instance: expected an integer >= 4, got 3"),
    (["--pass-bias", "--pass-seed", "-1"], "--pass-seed: expected an integer >= 0"),
    (["--instances", "5"], "--instances: only with --pass-bias or --direction"),
    (["--pass-bias", "--direction"], "--pass-bias and --direction: one at a time"),
    (["--direction", "--from-rows", "{tmp}/area_xcd_x710cr_12mm_rows.csv"],
     "--direction: not with --from-rows (it renders)"),
    (["--direction", "--instances", "1"], "--instances: expected an integer >= 2, got 1"),
    (["--pass-bias", "--out", "{tmp}/none"], "none: no such directory"),
    (["--pass-bias", "--out", "{tmp}"], "no calibration file area_"),
])
def test_cli_refuses_bad_values_in_one_line(tmp_path, capsys, argv, match):
    argv = [a.replace("{tmp}", str(tmp_path)) for a in argv]
    assert main(["calibrate", *argv]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("angprof calibrate: error: ")
    assert match in err[0]


def test_cli_bad_file_is_named_before_anything_renders(tmp_path, capsys):
    shutil.copy(CALIBRATION_DIR / file_name(CAM12), tmp_path / "area_a.json")
    d = json.loads((tmp_path / "area_a.json").read_text())
    del d["diagnostics"]["sampling"]
    (tmp_path / "area_b.json").write_text(json.dumps(d))
    text_a = (tmp_path / "area_a.json").read_text()
    assert main(["calibrate", "--pass-bias", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "area_b.json: diagnostics.sampling: missing" in err
    assert (tmp_path / "area_a.json").read_text() == text_a


def test_cli_writes_every_kind_of_every_file(tmp_path, capsys):
    shutil.copy(CALIBRATION_DIR / file_name(CAM12), tmp_path)
    report = tmp_path / "report"
    assert main(["calibrate", "--pass-bias", "--instances", "2", "--views-per-instance", "4",
                 "--pass-seed", "500", "--out", str(tmp_path), "--report", str(report)]) == 0
    png = report / f"{file_name(CAM12).removesuffix('.json')}_pass_bias.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"  # the passes against the size law
    m = AreaModel.load(tmp_path / file_name(CAM12))
    for kind in ("square", "cylinder", "vehicle"):
        pb = m.params(kind).pass_bias
        assert pb.instances == 2 and pb.views_per_instance == 4 and pb.seed == 620
    assert "pass_bias of cylinder, square, vehicle written" in capsys.readouterr().out


def test_shipped_files_carry_the_pass_bias_and_direction_share_of_every_kind():
    from sim.calibrate import DIRECTION_SEED_OFFSET

    for f in (12e-3, 8e-3, 6e-3):
        cam = CameraModel.from_physical(f)
        m = area_model_for(cam)
        for kind in ("square", "cylinder", "vehicle"):
            pb = m.params(kind).pass_bias
            assert pb is not None and pb.seed == pass_seed(cam)
            assert pb.instances >= 12 and pb.views_per_instance == 16
            assert pb.attempts >= pb.instances
            assert m.pass_bias_sd(kind) == pb.sd_rel and 0 < pb.sd_rel < 0.1
            assert pb.size is not None and pb.size.range_px[1] > 4 * pb.size.range_px[0]
            ds = m.params(kind).direction  # and its direction share (--direction)
            assert ds is not None and ds.seed == pass_seed(cam) + DIRECTION_SEED_OFFSET
            assert ds.passes >= 32 and ds.views_per_pass == 16 and ds.jitter_px == 2.0
            assert m.direction_frac(kind) == ds.frac and 0 < ds.frac <= 1
            assert ds.frac_se < 0.3


def test_small_real_direction_measurement_is_finite_and_repeatable(ctx):
    """K = 3 passes of V = 4 views rendered twice, the 12 mm camera's cylinder: finite shares,
    the camera's direction seed, the pairs of every pass, and the same numbers again."""
    from sim.calibrate import DIRECTION_SEED_OFFSET, measure_direction_share

    model = area_model_for(CAM12)
    res, rows = measure_direction_share(CAM12, model, AIR, instances=3, views=4,
                                        kinds=("cylinder",), ctx=ctx)
    ds = res["cylinder"]
    assert ds.passes == 3 and ds.views_per_pass == 4 and ds.jitter_px == 2.0
    assert ds.seed == pass_seed(CAM12) + DIRECTION_SEED_OFFSET == 30620
    assert 0.0 <= ds.frac <= 1.0 and math.isfinite(ds.frac_se) and ds.frame_frac > 0
    for r in rows["cylinder"]:
        z = np.array(r["z"])
        assert z.shape == (r["views"], 2) and 4 <= r["views"] <= 4 and np.isfinite(z).all()
        assert not np.allclose(z[:, 0], z[:, 1])  # the second render is another frame
    again, _ = measure_direction_share(CAM12, model, AIR, instances=3, views=4,
                                       kinds=("cylinder",), ctx=ctx)
    assert again["cylinder"] == ds
    with pytest.raises(SimError, match="instances=1"):
        measure_direction_share(CAM12, model, AIR, instances=1, views=4, ctx=ctx)
    with pytest.raises(SimError, match="views per pass=3"):
        measure_direction_share(CAM12, model, AIR, instances=2, views=3, ctx=ctx)


def test_cli_direction_writes_every_kind_and_leaves_the_rest(tmp_path, capsys):
    shutil.copy(CALIBRATION_DIR / file_name(CAM12), tmp_path)
    before = json.loads((tmp_path / file_name(CAM12)).read_text())
    assert main(["calibrate", "--direction", "--instances", "2", "--views-per-instance", "4",
                 "--pass-seed", "500", "--out", str(tmp_path)]) == 0
    after = json.loads((tmp_path / file_name(CAM12)).read_text())
    for kind in ("square", "cylinder", "vehicle"):
        ds = after["kinds"][kind].pop("direction")
        assert ds["passes"] == 2 and ds["views_per_pass"] == 4 and ds["seed"] == 1120
        before["kinds"][kind].pop("direction", None)
    assert after == before
    assert "direction of cylinder, square, vehicle written" in capsys.readouterr().out
