"""Calibration of the area model: the fit recovers known parameters, crops are exact windows,
and a small rendered calibration gives honest held-out z-scores."""

import math

import numpy as np
import pytest

from sensors.calibration import (
    COLUMNS,
    INPUT_COLUMNS,
    KNOT_QUANTILES,
    CalibrationSet,
    bins_ok_reference,
    crop_cameras,
    fit_kind,
    honest_p_ok,
    render_views,
    zscore_table,
    zscores,
)
from sensors.camera import CameraModel, look_at
from sensors.errors import SensorValueError
from sensors.obsmodel import AreaInputs, AreaModel, CameraRecord, KindParams, sun_view_terms

CAM = CameraModel.from_physical(12e-3)
CAM_RECORD = CameraRecord.of(CAM)
TRUE = KindParams(edge_loss_px=0.3, edge_loss_per_blur_px=0.1, edge_loss_per_dark_px=0.4,
                  var_edge_px2=0.5, var_noise_px2=0.3, var_read_px2=0.25, var_blur_px2=0.2,
                  light_power=1.0, shift_px=0.02, rel=0.01, perspective_m2=1.5,
                  hidden_top_m2=1.7, edge_loss_per_sun1_px=-0.5, edge_loss_per_sun2_px=-0.35,
                  sun_size_power=0.5)
#: The same with a shape in pixel area the physical terms cannot follow (knots in ln A).
SHAPED = TRUE.model_copy(update={
    "knots_log_px": (6.0, 7.5, 9.0, 10.3), "area_corr": (-0.04, 0.0, 0.01, 0.0),
    "log_var_corr": (1.2, -0.6, 0.5, 0.0)})


def _synthetic(params, n, rng):
    """Rows drawn from the model itself: truth = observed + Gaussian error with its variance."""
    m = AreaModel(CameraRecord.of(CAM), {"vehicle": params})
    cols = {k: [] for k in COLUMNS}
    for _ in range(n):
        r = float(np.exp(rng.uniform(np.log(20), np.log(300))))
        a = float(np.exp(rng.uniform(np.log(300), np.log(3e4))))
        blur = float(rng.uniform(0, 3)) if rng.uniform() < 0.4 else 0.0
        near = float(rng.uniform(0, 0.9)) if rng.uniform() < 0.3 else 0.0
        top = float(rng.uniform(0, 0.2)) if near > 0 else 0.0
        s_el, (s_az, v_az) = rng.uniform(0.5, 1.2), rng.uniform(0, 2 * np.pi, 2)
        sun1, sun2 = sun_view_terms(
            [math.cos(s_el) * math.sin(s_az), math.cos(s_el) * math.cos(s_az), math.sin(s_el)],
            [math.sin(v_az), math.cos(v_az), 0.5])
        x = AreaInputs(a, 4.5 * math.sqrt(a), r, float(rng.uniform(0, 0.2)), blur,
                       float(rng.uniform(0.6, 1.5)), near, top, light=float(rng.uniform(0.55, 1)),
                       sun_cos1=sun1, sun_cos2=sun2)
        pred, _ = m.evaluate("vehicle", x)
        truth = pred - math.sqrt(m.covariance("vehicle", x)) * rng.normal()
        for k in INPUT_COLUMNS:
            cols[k].append(getattr(x, k))
        cols["true_area_m2"].append(truth)
        cols["elevation_rad"].append(0.5)
        cols["seed"].append(0)
    return CalibrationSet("vehicle", {k: np.array(v) for k, v in cols.items()}, n), m


def test_fit_recovers_known_parameters():
    cs, _ = _synthetic(TRUE, 3000, np.random.default_rng(11))
    p, rep = fit_kind(AreaModel.identity(CAM, ("vehicle",)), cs, knots=False)
    assert rep["n_clipped"] <= 3
    assert p.edge_loss_px == pytest.approx(0.3, abs=0.05)
    assert p.edge_loss_per_dark_px == pytest.approx(0.4, abs=0.15)
    assert p.hidden_top_m2 == pytest.approx(1.7, rel=0.1)
    assert p.near_fraction == 1.0  # held at the first-order side-on value
    assert p.rel == pytest.approx(0.01, rel=0.2)
    assert p.perspective_m2 == pytest.approx(1.5, abs=1.5)
    # the variance terms trade off against each other; their sum at typical inputs must match
    for light in (0.6, 1.0):  # under a low sun and a high one
        x = AreaInputs(3000.0, 250.0, 100.0, blur_px=1.0, exposure=1.0, light=light)
        assert AreaModel.variance_px(p, x) == pytest.approx(AreaModel.variance_px(TRUE, x),
                                                            rel=0.2)
    # the light's terms are fitted; a fit blind to the light (every row at light 1) misses how
    # the error grows under a low sun: its residuals' spread differs between dim and bright
    # rows, the fitted model's does not
    assert {"edge_loss_per_dark_px", "var_read_px2", "light_power"} <= set(rep["free"])
    assert p.light_power == pytest.approx(1.0, abs=0.4)
    blind = CalibrationSet(cs.kind, {**cs.columns, "light": np.ones(len(cs))}, len(cs))
    pb, rep_b = fit_kind(AreaModel.identity(CAM, ("vehicle",)), blind, knots=False)
    assert "edge_loss_per_dark_px" not in rep_b["free"]
    light = cs.columns["light"]
    for params, rows, want in ((p, cs, True), (pb, blind, False)):
        z = zscores(AreaModel(CAM_RECORD, {"vehicle": params}), rows)
        sd_dim, sd_bright = (float(np.sqrt(np.mean(z[sel] ** 2)))
                             for sel in (light < 0.68, light > 0.88))
        assert (abs(sd_dim / sd_bright - 1) < 0.1) is want, (sd_dim, sd_bright)


def test_fit_recovers_the_suns_band_terms_a_sun_blind_fit_leaves_in_the_residuals():
    """The band's sun terms are fitted; with the sun's inputs zeroed (a fit blind to where the
    sun stands) the residuals' mean follows the view's azimuth from the sun's, with the fitted
    terms it does not."""
    cs, _ = _synthetic(TRUE, 3000, np.random.default_rng(21))
    ident = AreaModel.identity(CAM, ("vehicle",))
    p, rep = fit_kind(ident, cs, knots=False)
    assert {"edge_loss_per_sun1_px", "edge_loss_per_sun2_px"} <= set(rep["free"])
    assert p.edge_loss_per_sun1_px == pytest.approx(-0.5, abs=0.1)
    assert p.edge_loss_per_sun2_px == pytest.approx(-0.35, abs=0.1)
    assert p.sun_size_power == 0.5  # the fit's default, stored
    # the size power the fit holds changes the fit: the rows were drawn with 0.5
    p0, rep0 = fit_kind(ident, cs, knots=False, sun_size_power=0.0)
    assert p0.sun_size_power == 0.0
    assert rep0["neg_log_likelihood"] > rep["neg_log_likelihood"] + 5.0
    zero = {k: np.zeros(len(cs)) for k in ("sun_cos1", "sun_cos2")}
    blind = CalibrationSet(cs.kind, {**cs.columns, **zero}, len(cs))
    pb, rep_b = fit_kind(ident, blind, knots=False)
    assert not {"edge_loss_per_sun1_px", "edge_loss_per_sun2_px"} & set(rep_b["free"])
    assert pb.sun_size_power == 0.0  # no sun term fitted: none recorded
    s1 = cs.columns["sun_cos1"]
    for params, rows, want in ((p, cs, True), (pb, blind, False)):
        z = zscores(AreaModel(CAM_RECORD, {"vehicle": params}), rows)
        behind, facing = (float(np.mean(z[sel])) for sel in (s1 > 0.4, s1 < -0.4))
        assert (abs(behind - facing) < 0.15) is want, (behind, facing)


@pytest.mark.slow
def test_knots_follow_a_shape_in_pixel_area_the_physical_terms_miss():
    rng = np.random.default_rng(14)
    cs, m = _synthetic(SHAPED, 1200, rng)
    held, _ = _synthetic(SHAPED, 1500, rng)
    ident = AreaModel.identity(CAM, ("vehicle",))
    p, _ = fit_kind(ident, cs)
    plain, _ = fit_kind(ident, cs, knots=False)

    def worst(params):
        tab = zscore_table(AreaModel(m.camera, {"vehicle": params}), held, bins=5)
        return max(max(abs(b["mean"]), abs(math.log(b["sd"]))) for b in tab["bins"])

    # 300 rows a bin: an honest model is within ~0.15 in mean and log sd
    assert worst(p) < 0.2 < worst(plain)
    assert len(p.knots_log_px) == len(KNOT_QUANTILES) and not plain.knots_log_px


def test_zscores_of_the_true_model_are_standard_in_every_decile():
    cs, m = _synthetic(TRUE, 2000, np.random.default_rng(12))
    tab = zscore_table(m, cs)
    assert tab["n"] == 2000 and abs(tab["mean"]) < 0.1 and abs(tab["sd"] - 1) < 0.06
    assert all(0.8 < b["sd"] < 1.25 and abs(b["mean"]) < 0.25 for b in tab["bins"])
    # a model with the wrong bias fails the check
    wrong = AreaModel(m.camera, {"vehicle": TRUE.model_copy(update={"edge_loss_px": -0.3})})
    assert not zscore_table(wrong, cs)["ok"]


@pytest.mark.parametrize("n", [2, 12, 60, 200])
def test_honest_p_ok_against_monte_carlo(n):
    """The probability that n standard normal residuals meet the decile target (sd 0.85-1.2,
    mean within +-0.2) against 20,000 seeded draws."""
    rng = np.random.default_rng(n)
    z = rng.standard_normal((20000, n))
    m, s = z.mean(axis=1), z.std(axis=1, ddof=1)
    mc = np.mean((0.85 <= s) & (s <= 1.2) & (np.abs(m) <= 0.2))
    p = honest_p_ok(n)
    assert abs(p - mc) < 4 * math.sqrt(mc * (1 - mc) / 20000) + 1e-3, (p, mc)
    assert math.isnan(honest_p_ok(1))
    # a stricter target is met less often
    assert honest_p_ok(n, (0.9, 1.1), 0.1) < p


def test_bins_ok_reference_against_monte_carlo():
    """The count of ok bins of an honest model: its mean is the sum of p_ok and 95 % of
    seeded Poisson-binomial draws fall in the range; NaN bins are left out."""
    p = [0.95, 0.9, 0.6, 0.99, 0.3, math.nan, 0.8]
    ref = bins_ok_reference(p)
    q = np.array([v for v in p if not math.isnan(v)])
    assert ref["expected"] == pytest.approx(q.sum())
    counts = (np.random.default_rng(3).random((40000, q.size)) < q).sum(axis=1)
    assert abs(counts.mean() - ref["expected"]) < 0.02
    lo, hi = ref["range"]
    inside = np.mean((counts >= lo) & (counts <= hi))
    assert 0.95 <= inside <= 0.999
    assert np.mean((counts >= lo + 1) & (counts <= hi)) < 0.95  # the range is not too wide
    assert bins_ok_reference([]) == {"expected": 0.0, "range": [0, 0]}


def test_zscore_table_says_how_many_bins_an_honest_model_meets():
    cs, m = _synthetic(TRUE, 600, np.random.default_rng(13))
    tab = zscore_table(m, cs)
    assert tab["bins_ok"] == sum(b["ok"] for b in tab["bins"])
    assert all(b["p_ok"] == pytest.approx(honest_p_ok(b["n"])) for b in tab["bins"])
    lo, hi = tab["bins_ok_honest"]["range"]
    assert lo <= tab["bins_ok"] <= hi  # the true model, drawn from itself
    wrong = AreaModel(m.camera, {"vehicle": TRUE.model_copy(update={"edge_loss_px": -0.3})})
    assert zscore_table(wrong, cs)["bins_ok"] < lo


def test_domain_limits_leave_rows_out():
    cs, _ = _synthetic(TRUE, 300, np.random.default_rng(13))
    p, rep = fit_kind(AreaModel.identity(CAM, ("vehicle",)), cs, min_pixel_area=3000.0,
                      knots=False)
    assert rep["n_outside_domain"] == np.count_nonzero(cs.columns["pixel_area"] < 3000.0) > 0
    assert p.min_pixel_area == 3000.0
    with pytest.raises(SensorValueError, match="need >= 20"):
        fit_kind(AreaModel.identity(CAM, ("vehicle",)), cs, min_pixel_area=1e9)


def test_crops_are_exact_windows_of_the_full_frame(ctx):
    from sensors.render import Scene
    from sim.world import Field, Ground, PatternedCylinder, PlacedObject

    cam = CameraModel.xcd_x710cr()  # distorted: the crop must carry the full frame's geometry
    cyl = PlacedObject(20, PatternedCylinder(), (0.0, 0.0, 0.0), 0.2)
    scene = Scene(Field((cyl,), ground=Ground(), ground_id=1).render_items(), ctx=ctx)
    pose = look_at([60.0, -40.0, 50.0], [3.0, 2.0, 1.0])
    full = scene.render(pose, cam)
    crops = crop_cameras(cam)
    for key in ((256, 0, 2), (128, 2, 1)):
        c = crops[key]
        x0, y0 = round(cam.cx - c.cx), round(cam.cy - c.cy)
        part = scene.render(pose, c)
        win = full.ids[y0:y0 + c.height, x0:x0 + c.width]
        assert np.mean(part.ids == win) > 0.999
        diff = np.abs(part.rgb.astype(int) - full.rgb[y0:y0 + c.height, x0:x0 + c.width])
        assert np.percentile(diff, 99) <= 2
    scene.release()


@pytest.mark.slow
def test_small_rendered_calibration_is_honest_on_held_out_views(ctx):
    from sim.calibrate import AIR, targets

    t = next(t for t in targets(np.random.default_rng(5)) if t.kind == "cylinder")
    # 300 fit views: 90 leave the 19 free terms overfitted (held-out z sd 1.47 against 1.09)
    fit_set = render_views(t, CAM, 300, np.random.default_rng(1), AIR, seed=1, ctx=ctx)
    held = render_views(t, CAM, 90, np.random.default_rng(2), AIR, seed=2, ctx=ctx)
    assert len(fit_set) >= 270 and len(held) >= 80
    ident = AreaModel.identity(CAM, ("cylinder",))
    p, _ = fit_kind(ident, fit_set)
    model = AreaModel(CameraRecord.of(CAM), {"cylinder": p})
    tab = zscore_table(model, held, bins=3)
    raw = zscore_table(AreaModel(CameraRecord.of(CAM), {"cylinder": p.model_copy(
        update={"edge_loss_px": 0.0, "perspective_m2": 0.0})}), held, bins=3)
    print("held-out z", round(tab["sd"], 3), round(tab["mean"], 3), "rel RMSE",
          round(tab["rel_rmse"], 4), "without the bias terms", round(raw["mean"], 3))
    assert 0.7 <= tab["sd"] <= 1.4 and abs(tab["mean"]) <= 0.35
    assert tab["rel_rmse"] < 0.02


def test_roll_turns_the_camera_about_its_optical_axis():
    from sensors.calibration import ViewSampling, rolled

    pose = look_at([60.0, -40.0, 50.0], [3.0, 2.0, 1.0])
    for deg in (0.0, 7.0, -12.0):
        p = rolled(pose, math.radians(deg))
        assert np.allclose(p[:3, 2], pose[:3, 2]) and np.allclose(p[:3, 3], pose[:3, 3])
        assert np.allclose(p[:3, :3] @ p[:3, :3].T, np.eye(3))
        # the image x axis turns by the roll in the image plane (look_at's is horizontal)
        assert abs(pose[2, 0]) < 1e-12
        assert math.degrees(math.atan2(pose[:3, 1] @ p[:3, 0], pose[:3, 0] @ p[:3, 0])) \
            == pytest.approx(deg)
    with pytest.raises(SensorValueError, match="roll_deg"):
        ViewSampling(roll_deg=(5.0, 1.0))
    with pytest.raises(SensorValueError, match="roll_deg"):
        ViewSampling(roll_deg=(-1.0, 5.0))


def test_roll_setting_reaches_the_views(ctx):
    """The same draws with and without roll give other observations (the setting is used),
    and a rolled cylinder's vertical outline no longer runs along a pixel column."""
    from sensors.calibration import ViewSampling
    from sim.calibrate import targets

    t = next(t for t in targets(np.random.default_rng(5), clutter=False) if t.kind == "cylinder")
    sp = dict(elevation_deg=(30.0, 50.0), blur_fraction=0.0, size_px=(20.0, 30.0))
    level = render_views(t, CAM, 4, np.random.default_rng(3), ViewSampling(**sp), ctx=ctx)
    roll = render_views(t, CAM, 4, np.random.default_rng(3),
                        ViewSampling(**sp, roll_deg=(10.0, 10.0)), ctx=ctx)
    assert len(level) == len(roll) == 4
    assert not np.allclose(level.columns["pixel_area"], roll.columns["pixel_area"])


def test_calibration_clutter_stands_in_its_ring_and_views_through_it_are_skipped(ctx):
    from sensors.calibration import ViewSampling
    from sim.calibrate import CALIBRATION_SITE, CLUTTER_COUNTS, CLUTTER_RING_M, targets

    tg = targets(np.random.default_rng(5))
    for t in tg:
        clutter = [it for it in t.items if it.instance_id >= 1000]
        assert len(clutter) == sum(CLUTTER_COUNTS.values())
        d = [math.hypot(it.object_to_enu[0, 3] - CALIBRATION_SITE[0],
                        it.object_to_enu[1, 3] - CALIBRATION_SITE[1]) for it in clutter]
        assert CLUTTER_RING_M[0] <= min(d) and max(d) <= CLUTTER_RING_M[1]
    bare = targets(np.random.default_rng(5), clutter=False)
    assert all(it.instance_id < 1000 for t in bare for it in t.items)
    # ground views from beyond the ring look through the clutter: those with some of it in
    # front of the vehicle are skipped, so fewer rows come back than with no clutter
    far = ViewSampling(size_px=(10.0, 12.0), range_m=(180.0, 250.0), blur_fraction=0.0,
                       camera_height_m=(1.0, 2.0))
    n = [len(render_views(next(t for t in ts if t.kind == "vehicle"), CameraModel.from_physical(
        6e-3), 30, np.random.default_rng(2), far, ctx=ctx)) for ts in (bare, tg)]
    print("rows without / with clutter", n)
    assert n[1] < n[0]


def test_noise_draws_repeat_the_geometry_and_jitter_moves_the_image(ctx):
    """``draws``: each view measured several times with fresh noise (same range, pixel areas
    that differ by the noise only); ``jitter_px``: the later draws are rendered again with the
    image shifted (pixel areas differ by far more than the noise alone makes them)."""
    from sensors.calibration import ViewSampling
    from sim.calibrate import targets

    t = next(t for t in targets(np.random.default_rng(5), clutter=False) if t.kind == "square")
    sp = ViewSampling(elevation_deg=(30.0, 50.0), blur_fraction=0.0, size_px=(20.0, 30.0))
    one = render_views(t, CAM, 3, np.random.default_rng(3), sp, ctx=ctx)
    assert "view" not in one.columns
    rep = render_views(t, CAM, 3, np.random.default_rng(3), sp, ctx=ctx, draws=3)
    jit = render_views(t, CAM, 3, np.random.default_rng(3), sp, ctx=ctx, draws=3, jitter_px=5.0)
    assert len(rep) == len(jit) == 9
    assert np.array_equal(rep.columns["view"], np.repeat(np.arange(3.0), 3))
    # the first draw of each view is the one-draw view (same generator stream up to it)
    assert rep.columns["pixel_area"][0] == one.columns["pixel_area"][0]
    spread = {}
    for name, cs in (("noise", rep), ("jitter", jit)):
        c = cs.columns
        for v in range(3):
            sel = c["view"] == v
            if name == "noise":
                assert np.ptp(c["range_m"][sel]) == 0.0
            else:
                assert np.ptp(c["range_m"][sel]) > 0.0
        spread[name] = np.mean([np.std(c["pixel_area"][c["view"] == v]) for v in range(3)])
    assert spread["jitter"] > 2 * spread["noise"]


def test_turn_moves_the_direction_by_its_arc_and_reroll_keeps_the_object_in_place(ctx):
    """``turn_deg``: the later draws' view directions are that many degrees of arc from the
    first's at the same elevation; ``reroll_deg``: the later draws keep the direction and the
    range (the camera rolls about its ray to the object) and the blob's area changes only as
    another pixel-grid angle and noise make it."""
    from sensors.calibration import ViewSampling
    from sim.calibrate import targets

    t = next(t for t in targets(np.random.default_rng(5), clutter=False) if t.kind == "cylinder")
    sp = ViewSampling(elevation_deg=(20.0, 60.0), blur_fraction=0.0, size_px=(30.0, 40.0),
                      roll_deg=(2.0, 10.0))
    from sensors.calibration import _rolled_about, _turned

    centre = np.array([3.0, -2.0, 1.2])
    for el_deg, arc in ((20.0, 4.0), (60.0, 8.0), (5.0, 1.0)):
        el = math.radians(el_deg)
        eye = centre + 80.0 * np.array([math.cos(el), 0.0, math.sin(el)])
        pose = look_at(eye, centre)
        for positive in (True, False):
            p2 = _turned(pose, centre, arc, el, positive)
            a, b = eye - centre, p2[:3, 3] - centre
            got = math.degrees(math.acos(a @ b / (np.linalg.norm(a) * np.linalg.norm(b))))
            assert got == pytest.approx(arc, rel=1e-9)
            assert b[2] == pytest.approx(a[2]) and np.linalg.norm(b) == pytest.approx(80.0)
            # the camera still looks at the centre, with the same roll about its axis
            assert p2[:3, :3] @ np.array([0.0, 0.0, 1.0]) == pytest.approx(-b / 80.0)
            assert p2[:3, :3][2] == pytest.approx(pose[:3, :3][2])
        r = _rolled_about(pose, centre, math.radians(5.0))
        assert r[:3, 3] == pytest.approx(eye)
        assert r[:3, :3] @ np.array([0.0, 0.0, 1.0]) == pytest.approx(
            pose[:3, :3] @ np.array([0.0, 0.0, 1.0]))
        x0, x1 = pose[:3, :3][:, 0], r[:3, :3][:, 0]
        assert math.degrees(math.acos(np.clip(x0 @ x1, -1, 1))) == pytest.approx(5.0)
    cs = render_views(t, CAM, 4, np.random.default_rng(3), sp, ctx=ctx, draws=2, turn_deg=8.0)
    c = cs.columns
    for v in np.unique(c["view"]):
        i = np.flatnonzero(c["view"] == v)
        if i.size == 2:
            assert abs(c["elevation_rad"][i[1]] - c["elevation_rad"][i[0]]) < 2e-3
            assert np.ptp(c["range_m"][i]) < 1e-6 * c["range_m"][i[0]]
    rr = render_views(t, CAM, 4, np.random.default_rng(3), sp, ctx=ctx, draws=2, reroll_deg=5.0)
    c = rr.columns
    for v in np.unique(c["view"]):
        i = np.flatnonzero(c["view"] == v)
        if i.size == 2:
            assert np.ptp(c["range_m"][i]) < 1e-6 * c["range_m"][i[0]]
            assert np.ptp(c["elevation_rad"][i]) < 1e-6
            assert np.ptp(c["incidence_rad"][i]) < 1e-6  # the object stays where it was
            assert 0 < np.ptp(c["pixel_area"][i]) < 0.05 * c["pixel_area"][i[0]]
    plain = render_views(t, CAM, 4, np.random.default_rng(3), sp, ctx=ctx, draws=2)
    assert plain.columns["range_m"][0] == rr.columns["range_m"][0]  # the same first view


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"draws": 0}, "draws=0"), ({"draws": 1.5}, "draws=1.5"), ({"draws": True}, "draws=True"),
    ({"jitter_px": -1.0}, "jitter_px=-1.0"), ({"jitter_px": float("nan")}, "jitter_px=nan"),
    ({"turn_deg": -2.0}, "turn_deg=-2.0"), ({"turn_deg": 60.0}, "turn_deg=60.0"),
    ({"reroll_deg": float("inf")}, "reroll_deg=inf"),
])
def test_bad_draws_and_jitter_are_refused(kwargs, match):
    from sim.calibrate import targets

    t = targets(np.random.default_rng(5), clutter=False)[0]
    with pytest.raises(SensorValueError, match=match):
        render_views(t, CAM, 1, np.random.default_rng(3), **kwargs)


def test_roll_sign_and_sun_azimuth_hold_where_set(ctx, monkeypatch):
    """``roll_sign`` fixes the roll's sign in every view and ``sun_azimuth_deg`` the sun's
    azimuth (a pass's camera and sun); the defaults draw both freely, from the same stream."""
    import sensors.calibration as cal
    from sensors.calibration import ViewSampling
    from sim.calibrate import targets

    seen = {"roll": [], "sun": []}
    real_rolled, real_lighting = cal.rolled, cal.Lighting

    def rolled(pose, roll):
        seen["roll"].append(roll)
        return real_rolled(pose, roll)

    def lighting(**kw):
        seen["sun"].append(kw["sun_direction_enu"])
        return real_lighting(**kw)

    monkeypatch.setattr(cal, "rolled", rolled)
    monkeypatch.setattr(cal, "Lighting", lighting)
    t = next(t for t in targets(np.random.default_rng(5), clutter=False) if t.kind == "square")
    sp = dict(elevation_deg=(30.0, 50.0), blur_fraction=0.0, size_px=(20.0, 30.0),
              roll_deg=(5.0, 5.0))

    def draw(**kw):
        seen["roll"].clear()
        seen["sun"].clear()
        cs = render_views(t, CAM, 8, np.random.default_rng(3), ViewSampling(**sp, **kw),
                          ctx=ctx)
        az = [math.degrees(math.atan2(d[0], d[1])) % 360 for d in seen["sun"]]
        return cs, np.sign(seen["roll"]), np.array(az)

    free, sign_free, az_free = draw()
    assert set(sign_free) == {-1.0, 1.0} and np.ptp(az_free) > 90
    neg, sign_neg, az_neg = draw(roll_sign=-1)
    assert set(sign_neg) == {-1.0} and np.array_equal(az_neg, az_free)
    # the same generator stream: the views whose sign was -1 anyway are the same rows
    same = sign_free == -1
    assert 0 < same.sum() < same.size
    assert np.array_equal(free.columns["range_m"], neg.columns["range_m"])
    a, b = free.columns["pixel_area"], neg.columns["pixel_area"]
    assert np.array_equal(a[same], b[same]) and np.all(a[~same] != b[~same])
    _, sign_held, az_held = draw(sun_azimuth_deg=(120.0, 122.0))
    assert np.array_equal(sign_held, sign_free)
    assert np.all((az_held >= 120 - 1e-9) & (az_held <= 122 + 1e-9))
    for bad, match in (({"roll_sign": 2}, "roll_sign=2"), ({"roll_sign": True}, "roll_sign"),
                       ({"sun_azimuth_deg": (10.0, 5.0)}, "sun_azimuth_deg")):
        with pytest.raises(SensorValueError, match=match):
            ViewSampling(**bad)


def test_site_tile_moves_the_ground_under_each_view(ctx, monkeypatch):
    """``site_tile_m`` moves the target's ground by a uniform offset in [0, tile)^2 before
    each view (a random phase of the grass under the square, which changes its soft area),
    and only the ground; without it the ground stays put and the stream is as before. A
    target without a ground id is refused when the setting asks to move it."""
    import dataclasses

    from sensors.calibration import ViewSampling
    from sensors.render import Scene
    from sim.calibrate import targets

    moves = []
    real = Scene.set_pose

    def set_pose(self, instance_id, T):
        moves.append((instance_id, np.array(T)))
        return real(self, instance_id, T)

    monkeypatch.setattr(Scene, "set_pose", set_pose)
    t = next(t for t in targets(np.random.default_rng(5), clutter=False) if t.kind == "square")
    assert t.ground_id == 1
    sp = dict(elevation_deg=(30.0, 50.0), blur_fraction=0.0, size_px=(20.0, 30.0))
    still = render_views(t, CAM, 6, np.random.default_rng(3), ViewSampling(**sp), ctx=ctx)
    assert moves == []
    moved = render_views(t, CAM, 6, np.random.default_rng(3),
                         ViewSampling(**sp, site_tile_m=4.0), ctx=ctx)
    assert len(moves) == 6 and {i for i, _ in moves} == {1}
    offsets = np.array([T[:2, 3] for _, T in moves])
    assert np.all((offsets >= 0) & (offsets < 4.0)) and np.ptp(offsets[:, 0]) > 0.5
    assert all(np.array_equal(T[:3, :3], np.eye(3)) and T[2, 3] == 0 for _, T in moves)
    assert len(still) == len(moved) == 6
    # the first view's geometry is drawn before its offset: the same view on other grass
    assert still.columns["range_m"][0] == moved.columns["range_m"][0]
    a, b = still.columns["pixel_area"][0], moved.columns["pixel_area"][0]
    assert a != b and b == pytest.approx(a, rel=0.05)
    with pytest.raises(SensorValueError, match="has no ground_id"):
        render_views(dataclasses.replace(t, ground_id=None), CAM, 1, np.random.default_rng(3),
                     ViewSampling(**sp, site_tile_m=4.0), ctx=ctx)
    with pytest.raises(SensorValueError, match="site_tile_m=-1.0"):
        ViewSampling(site_tile_m=-1.0)


def test_a_pass_holds_one_place():
    """A pass's sampling never moves the ground per view: its place is the pass's own
    (``sim.calibrate.pass_site``), whatever the full sampling says."""
    from sim.calibrate import AIR, GROUND, pass_sampling, targets

    assert AIR.site_tile_m == GROUND.site_tile_m == 4.0
    t = next(t for t in targets(np.random.default_rng(5), clutter=False) if t.kind == "square")
    for sp in (AIR, GROUND):
        assert pass_sampling(sp, CAM, t, np.random.default_rng(1)).site_tile_m == 0.0


def test_restarts_never_end_on_a_worse_optimum(monkeypatch):
    """The optimiser restarted from its own optimum (``RESTARTS``) ends at least as low as one
    start, and the fit with the light's terms at least as low as the fit without them (it
    starts there)."""
    import sensors.calibration as calibration

    cs, _ = _synthetic(SHAPED, 600, np.random.default_rng(21))
    ident = AreaModel.identity(CAM, ("vehicle",))
    _, rep = fit_kind(ident, cs)
    monkeypatch.setattr(calibration, "RESTARTS", 0)
    _, rep0 = fit_kind(ident, cs)
    assert rep["neg_log_likelihood"] <= rep0["neg_log_likelihood"] + 1e-6
    monkeypatch.undo()
    blind = CalibrationSet(cs.kind, {**cs.columns, "light": np.ones(len(cs))}, len(cs))
    _, rep_b = fit_kind(ident, blind)
    assert rep["n_clipped"] == rep_b["n_clipped"] == 0  # the same rows: comparable
    assert rep["neg_log_likelihood"] <= rep_b["neg_log_likelihood"] + 1e-6


def _bench(name):
    """A module of ``benchmarks/`` by name."""
    import importlib.util
    from pathlib import Path

    spec = importlib.util.spec_from_file_location(
        name, Path(__file__).parents[2] / "benchmarks" / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_sun_geometry_records_the_views_azimuth_from_the_suns(ctx, monkeypatch):
    """``render_views(sun_geometry=True)`` adds each row's sun elevation and the view's azimuth
    less the sun's (checked against the camera placed by ``look_at``), and changes nothing
    else; ``bench_sun_phase.phase_fit`` recovers a known ``cos`` / ``cos 2`` pattern."""
    import sensors.calibration as cal
    from sensors.calibration import ViewSampling
    from sim.calibrate import targets

    t = next(t for t in targets(np.random.default_rng(3), clutter=False) if t.kind == "cylinder")
    sp = ViewSampling(sun_elevation_deg=(35.0, 35.0), sun_azimuth_deg=(80.0, 80.0),
                      elevation_deg=(20.0, 40.0), blur_fraction=0.0)
    eyes = []
    real = cal.look_at

    def look_at(eye, centre, *a, **kw):
        eyes.append(np.asarray(eye, dtype=float) - np.asarray(centre, dtype=float))
        return real(eye, centre, *a, **kw)

    monkeypatch.setattr(cal, "look_at", look_at)
    geo = render_views(t, CAM, 12, np.random.default_rng(9), sp, ctx=ctx, sun_geometry=True)
    monkeypatch.undo()
    plain = render_views(t, CAM, 12, np.random.default_rng(9), sp, ctx=ctx)
    assert len(geo) == len(plain) == len(eyes) == 12  # one row per view, no clutter
    for k in plain.columns:
        np.testing.assert_array_equal(geo.columns[k], plain.columns[k])
    assert np.allclose(geo.columns["sun_elevation_rad"], math.radians(35.0))
    v = np.array(eyes)
    want = np.arctan2(v[:, 0], v[:, 1]) - math.radians(80.0)
    got = geo.columns["sun_rel_azimuth_rad"]
    assert np.all((got >= -math.pi) & (got < math.pi))
    # the direction is the observation's (camera to the object's centre): the eye's, to 5e-5 rad
    assert np.allclose(np.cos(got - want), 1.0, atol=1e-9)
    # the model's sun inputs of every row are h cos d and h cos 2d of that azimuth
    h = math.cos(math.radians(35.0))
    np.testing.assert_allclose(geo.columns["sun_cos1"], h * np.cos(got), atol=1e-9)
    np.testing.assert_allclose(geo.columns["sun_cos2"], h * np.cos(2 * got), atol=1e-9)
    assert np.ptp(got) > 1.0  # the views are spread in azimuth: the check can fail

    bench = _bench("bench_sun_phase")
    rng = np.random.default_rng(4)
    rel = rng.uniform(-math.pi, math.pi, 4000)
    z = 0.1 - 0.8 * np.cos(rel) - 0.5 * np.cos(2 * rel) + rng.normal(0, 1, rel.size)
    fit = bench.phase_fit(z, rel)
    assert fit["coef"] == pytest.approx([0.1, -0.8, -0.5], abs=0.06)
    assert fit["z_ms_after"] == pytest.approx(1.0, abs=0.06)
    assert 0 < fit["explained"] < 1


def test_residual_png_plots_z_by_pixel_area_range_and_the_suns_azimuth(tmp_path):
    """``plot_residuals`` writes one row per kind and three columns (pixel area, range, the
    view's azimuth from the sun's)."""
    import cv2

    from sim.calibrate import plot_residuals

    cs, m = _synthetic(TRUE, 200, np.random.default_rng(9))
    path = plot_residuals(m, {"vehicle": {"fit": cs, "held_out": cs}}, tmp_path / "z.png")
    h, w = cv2.imread(str(path)).shape[:2]
    assert (w, h) == (15 * 90, round(3.2 * 90))


def test_rows_camera_reads_the_focal_length_from_the_file_name(tmp_path):
    """``rows_camera`` (``angprof calibrate --from-rows`` and ``bench_sun_scaling``) reads the
    camera from the rows file's name and refuses other names; ``bench_sun_scaling`` turns a
    bad name or a missing file into a usage error naming it, not a traceback."""
    import re
    import subprocess
    import sys
    from pathlib import Path

    from sim.calibrate import rows_camera
    from sim.errors import SimError

    assert rows_camera(Path("d/area_xcd_x710cr_12mm_rows.csv")).focal_length_m == \
        pytest.approx(12e-3)
    assert rows_camera(Path("area_xcd_x710cr_7.5mm_rows.csv")).focal_length_m == \
        pytest.approx(7.5e-3)
    for bad in ("area_xcd_x710cr_1.2.3mm_rows.csv", "rows.csv", "area_xcd_x710cr_12mm.json"):
        with pytest.raises(SimError, match=rf"{re.escape(bad)}: expected a file named"):
            rows_camera(Path(bad))
    bench = Path(__file__).parents[2] / "benchmarks" / "bench_sun_scaling.py"
    for name in ("area_xcd_x710cr_12mm_rows.csv", "other.csv"):
        proc = subprocess.run([sys.executable, str(bench), "--rows", str(tmp_path / name)],
                              capture_output=True, text=True, timeout=120,
                              cwd=Path(__file__).parents[2])
        assert proc.returncode == 2 and name in proc.stderr, proc.stderr
        assert "Traceback" not in proc.stderr
