"""Segmentation and observations against the renderer's id buffer and the closed-form areas.

Uses ``sim.world`` only to build test scenes (the sensors package itself never imports sim).
"""

import math

import numpy as np
import pytest

from sensors.camera import CameraModel, CameraSettings, look_at
from sensors.errors import SensorValueError
from sensors.isp import demosaic, expose
from sensors.observe import KnownObject, associate
from sensors.render import Scene
from sensors.segment import KindRule, Segmenter, default_rules
from sim.calibrate import area_model_for

#: The 12 mm XCD-X710CR's calibrated area model (assets/calibration/).
AM = area_model_for(CameraModel.xcd_x710cr())


def _known(field):
    return [KnownObject(o.object_id, o.shape.kind, o.object_to_enu, o.centre_enu, o.shape.radius_m)
            for o in field.objects]


def _frame(scene, pose, cam, rng):
    out = scene.render(pose, cam)
    return out, demosaic(expose(out.rgb, CameraSettings(), rng))


@pytest.fixture(scope="module")
def paper(ctx):
    from pathlib import Path

    from sim.scenario import load_scenario
    from sim.world import build_field

    toml = Path(__file__).resolve().parents[2] / "scenarios" / "paper_field.toml"
    field, _ = build_field(load_scenario(toml))
    # ids sampled within 1/6 px of each distorted pixel's centre (ground truth for the IoU)
    scene = Scene(field.render_items(), ctx=ctx, id_supersample=3)
    yield field, scene
    scene.release()


ORBIT = [(-120.0, -60.0, 90.0), (0.0, -60.0, 25.0), (110.0, 40.0, 70.0), (-30.0, 95.0, 45.0)]


def test_paper_field_iou_and_no_false_associations(paper):
    field, scene = paper
    cam = CameraModel.xcd_x710cr()
    seg = Segmenter(cam)
    known = _known(field)
    rng = np.random.default_rng(5)
    ious = []
    errs = []
    n_obs = 0
    # the views look at the middle of the field's artificial objects
    target = np.mean([o.position_enu for o in field.objects
                      if o.shape.kind in ("square", "cylinder", "vehicle")], axis=0)
    for eye in ORBIT:
        pose = look_at(np.asarray(eye) + target * [1, 1, 0], target)
        out, rgb = _frame(scene, pose, cam, rng)
        blobs = seg.segment(rgb)
        res = associate(blobs, known, pose, cam, t_trigger=1.0, area_model=AM)
        assert set(res.missed_ids) <= {o.object_id for o in field.objects
                                       if o.shape.kind in ("square", "cylinder", "vehicle")}
        assert all(field.by_id(i).shape.kind in ("square", "cylinder", "vehicle")
                   for i in res.expected_ids)
        blob_of = {}
        for ob in res.observations:
            # the associated blob is the one whose mask overlaps this object's id pixels most
            truth = out.ids == ob.object_id
            cands = [b for b in blobs if b.kind == ob.kind]
            best = max(cands, key=lambda b: np.count_nonzero(b.full_mask(truth.shape) & truth))
            blob_of[ob.object_id] = best
            inter = np.count_nonzero(best.full_mask(truth.shape) & truth)
            # no false association: the blob is really (mostly) this object
            assert inter > 0.5 * np.count_nonzero(best.full_mask(truth.shape)), ob
            assert ob.pixel_area == pytest.approx(best.soft_area_px)
            n_obs += 1
            if np.count_nonzero(truth) >= 100 and not ob.cut_by_border:
                union = np.count_nonzero(best.full_mask(truth.shape) | truth)
                ious.append((ob.kind, inter / union))
                if ob.fusable and ob.kind in ("square", "cylinder"):
                    # off-axis, distorted full frames: cos^3 and pixel-area weights matter here
                    true = field.by_id(ob.object_id).shape.true_area(ob.direction)[0]
                    errs.append(ob.area_m2 / true - 1.0)
        for b in res.unassociated + res.ambiguous:
            # anything not associated must not be one of the known objects
            ids, counts = np.unique(out.ids[b.full_mask(out.ids.shape)], return_counts=True)
            top = ids[np.argmax(counts)]
            assert top not in {o.object_id for o in field.objects
                               if o.shape.kind in ("square", "cylinder", "vehicle")}
        # every visible artificial object (>= 100 px, not at the border) was observed
        for o in field.objects:
            if o.shape.kind in ("square", "cylinder", "vehicle"):
                m = out.ids == o.object_id
                ys, xs = np.nonzero(m)
                if m.sum() >= 100 and xs.min() > 2 and ys.min() > 2 and xs.max() < 1021 \
                        and ys.max() < 765:
                    assert o.object_id in {ob.object_id for ob in res.observations}, o.name
    # most views see most objects (the old hard-coded field: 20 of 4 x 7; this one has 6)
    n_art = sum(o.shape.kind in ("square", "cylinder", "vehicle") for o in field.objects)
    assert n_obs >= 0.7 * len(ORBIT) * n_art
    print("paper-field metric-area errors", np.round(errs, 4))
    assert len(errs) >= 10 and np.median(np.abs(errs)) <= 0.05 and np.max(np.abs(errs)) < 0.15
    worst = min(iou for _, iou in ious)
    print("IoU", [(k, round(i, 3)) for k, i in ious])
    assert worst >= 0.9, ious


def _sweep(kind_obj, scene, rng):
    from sim.world import direction_from_angles

    cam = CameraModel.xcd_x710cr().with_size(320, 320)
    seg = Segmenter(cam)
    rows = []
    for el in (10.0, 25.0, 40.0, 55.0, 70.0, 80.0):
        for rng_m in (30.0, 60.0, 120.0, 200.0):
            for az in (20.0, 110.0, 200.0, 290.0):
                d_obj = direction_from_angles(math.radians(az), math.radians(el))
                eye = kind_obj.centre_enu + rng_m * (kind_obj.object_to_enu[:3, :3] @ d_obj)
                pose = look_at(eye, kind_obj.centre_enu)
                out, rgb = _frame(scene, pose, cam, rng)
                n_true = int(np.count_nonzero(out.ids == kind_obj.object_id))
                if n_true < 100:
                    continue
                known = [KnownObject(kind_obj.object_id, kind_obj.shape.kind,
                                     kind_obj.object_to_enu, kind_obj.centre_enu,
                                     kind_obj.shape.radius_m)]
                res = associate(seg.segment(rgb), known, pose, cam, 0.0, area_model=AM)
                assert len(res.observations) == 1, (el, rng_m, az)
                ob = res.observations[0]
                assert ob.fusable, (el, rng_m, az, ob)
                np.testing.assert_allclose(ob.direction, d_obj, atol=1e-9)
                true = kind_obj.shape.true_area(ob.direction)[0]
                rows.append((el, n_true, ob.area_m2 / true - 1.0, ob.variance_m4, true))
    return np.array(rows)


def _report(name, rows):
    lines = [f"metric area, {name}: {len(rows)} views, median |rel err| "
             f"{np.median(np.abs(rows[:, 2])):.4f}, median signed {np.median(rows[:, 2]):+.4f}"]
    for lo, hi in ((0, 20), (20, 45), (45, 65), (65, 90)):
        sel = (rows[:, 0] >= lo) & (rows[:, 0] < hi)
        if sel.any():
            lines.append(f"  elevation {lo:2d}-{hi:2d} deg: n={sel.sum():3d} median |err| "
                         f"{np.median(np.abs(rows[sel, 2])):.4f}")
    for lo, hi in ((100, 300), (300, 1000), (1000, 3000), (3000, 1e9)):
        sel = (rows[:, 1] >= lo) & (rows[:, 1] < hi)
        if sel.any():
            lines.append(f"  size {lo:5.0f}-{hi:<5.0f} px: n={sel.sum():3d} median |err| "
                         f"{np.median(np.abs(rows[sel, 2])):.4f}")
    print("\n".join(lines))
    return lines


@pytest.mark.parametrize("kind", ["square", "cylinder"])
def test_metric_area_sweep(ctx, kind):
    from sim.world import Field, PatternedCylinder, PlacedObject, WhiteSquare

    obj = PlacedObject(5, WhiteSquare() if kind == "square" else PatternedCylinder(),
                      (3.0, -2.0, 0.0), 0.6)
    field = Field((obj,))
    scene = Scene(field.render_items(), ctx=ctx)
    rows = _sweep(obj, scene, np.random.default_rng(17))
    scene.release()
    _report(kind, rows)
    assert len(rows) >= 40
    assert np.median(np.abs(rows[:, 2])) <= 0.05
    for lo, hi in ((0, 20), (20, 45), (45, 65), (65, 90)):
        sel = (rows[:, 0] >= lo) & (rows[:, 0] < hi)
        if sel.sum() >= 3:
            assert np.median(np.abs(rows[sel, 2])) <= 0.08, (lo, hi)
    # the stated variance is of the right order: normalised errors are not wild
    z = rows[:, 2] * rows[:, 4] / np.sqrt(rows[:, 3])
    assert np.median(np.abs(z)) < 3.0


def test_cut_and_occluded_objects_are_flagged_not_fusable(ctx):
    from sim.world import Field, PatternedCylinder, PlacedObject, UtilityVehicle, WhiteSquare

    cyl = PlacedObject(5, PatternedCylinder(), (0.0, 0.0, 0.0))
    ute = PlacedObject(6, UtilityVehicle(), (-8.0, 0.6, 0.0), math.pi / 2)
    sq = PlacedObject(7, WhiteSquare(), (0.0, -9.0, 0.0))
    field = Field((cyl, ute, sq))
    scene = Scene(field.render_items(), ctx=ctx)
    cam = CameraModel.xcd_x710cr().with_size(400, 300)
    seg = Segmenter(cam)
    rng = np.random.default_rng(3)
    # low view from the west: the vehicle hides part of the cylinder
    pose = look_at([-40.0, 0.0, 3.0], cyl.centre_enu)
    _, rgb = _frame(scene, pose, cam, rng)
    res = associate(seg.segment(rgb), _known(field), pose, cam, 2.0, frame_seq=4,
                    area_model=AM)
    by_id = {ob.object_id: ob for ob in res.observations}
    assert by_id[5].occluded and not by_id[5].fusable
    assert by_id[5].frame_seq == 4 and by_id[5].t_trigger == 2.0
    # the square at the image edge is cut
    pose = look_at([0.0, -60.0, 50.0], [5.9, -9.0, 0.0])
    out, rgb = _frame(scene, pose, cam, rng)
    assert np.count_nonzero(out.ids == 7) > 50 and np.any(out.ids[:, 0] == 7)
    res = associate(seg.segment(rgb), _known(field), pose, cam, 0.0, area_model=AM)
    ob = {o.object_id: o for o in res.observations}[7]
    assert ob.cut_by_border and not ob.fusable
    scene.release()


def test_bad_inputs():
    cam = CameraModel.xcd_x710cr().with_size(32, 32)
    seg = Segmenter(cam)
    with pytest.raises(SensorValueError, match=r"expected \(32, 32, 3\)"):
        seg.segment(np.zeros((16, 16, 3), np.uint8))
    with pytest.raises(SensorValueError, match="hue range"):
        KindRule("x", ((10, 200),))
    with pytest.raises(SensorValueError, match="duplicate"):
        Segmenter(cam, [KindRule("a", ()), KindRule("a", ())])
    with pytest.raises(SensorValueError, match="radius_m"):
        KnownObject(1, "square", np.eye(4), np.zeros(3), 0.0)
    with pytest.raises(SensorValueError, match="t_trigger"):
        associate([], [], np.eye(4), cam, float("nan"), area_model=AM)
    with pytest.raises(SensorValueError, match="area_model is required"):
        associate([], [], np.eye(4), cam, 0.0)
    for bad in ((0.0, 0.0, 0.0), (0.3, float("nan"), 0.9), (1.0, 2.0)):
        with pytest.raises(SensorValueError, match=r"sun_enu=.*finite non-zero 3-vector"):
            associate([], [], np.eye(4), cam, 0.0, area_model=AM, sun_enu=bad)
    with pytest.raises(SensorValueError, match="calibrate that camera"):
        associate([], [], np.eye(4), CameraModel.from_physical(6e-3), 0.0, area_model=AM)
    with pytest.raises(SensorValueError, match="neutral_chroma_rel"):
        KindRule("x", (), neutral_chroma_rel=1.5)
    with pytest.raises(SensorValueError, match="green_excess_rel"):
        KindRule("x", (), green_excess_rel=-0.1)
    with pytest.raises(SensorValueError, match=r"grow_v_min=140, expected 0 \(off\) or 1 .. "
                                               r"v_min - 1 = 134"):
        KindRule("x", (), v_min=135, grow_v_min=140)
    with pytest.raises(SensorValueError, match="at most 8"):
        Segmenter(cam, [KindRule(str(i), (), v_min=9, grow_v_min=5) for i in range(5)])


@pytest.mark.parametrize("az_deg", [0.0, 60.0, 180.0])
def test_vehicle_is_segmented_whole(ctx, az_deg):
    """Paint, glass, tyres and grey trim: the mask covers the id buffer's silhouette."""
    from sim.world import Field, Ground, PlacedObject, UtilityVehicle, direction_from_angles

    ute = PlacedObject(6, UtilityVehicle(), (0.0, 0.0, 0.0), 0.4)
    scene = Scene(Field((ute,), ground=Ground(), ground_id=1).render_items(), ctx=ctx)
    cam = CameraModel.from_physical(6e-3).with_size(400, 300)
    d = direction_from_angles(math.radians(az_deg), math.radians(4.0))
    pose = look_at(ute.centre_enu + 35.0 * (ute.object_to_enu[:3, :3] @ d), ute.centre_enu)
    out, rgb = _frame(scene, pose, cam, np.random.default_rng(8))
    scene.release()
    truth = out.ids == 6
    paint_only = [r if r.kind != "vehicle" else KindRule(
        r.kind, r.hue_ranges, s_min=r.s_min, v_min=r.v_min, close_px=r.close_px,
        open_px=r.open_px, min_area_px=r.min_area_px, feature=None, min_solidity=0.0,
        dark_adjunct_v=r.dark_adjunct_v, dark_adjunct_px=8) for r in default_rules()]
    whole, old = (max((b for b in Segmenter(cam, rules).segment(rgb) if b.kind == "vehicle"),
                      key=lambda b: b.area_px) for rules in (None, paint_only))
    iou = [np.count_nonzero(b.full_mask(truth.shape) & truth)
           / np.count_nonzero(b.full_mask(truth.shape) | truth) for b in (whole, old)]
    print("vehicle IoU whole / paint and dark only", np.round(iou, 3))
    assert iou[0] >= 0.93 and iou[0] > iou[1]
    # nothing of the ground (its shadow included) joins it
    assert np.count_nonzero(whole.full_mask(truth.shape) & ~truth) < 0.04 * truth.sum()


def test_components_are_opencv_s_on_one_thread_and_on_several():
    """The labelling and statistics of the components (empty masks included, and on one and
    two OpenCV threads) equal ``cv2.connectedComponentsWithStats``'s for every label >= 1."""
    import cv2

    from sensors.segment import _components

    rng = np.random.default_rng(3)
    before = cv2.getNumThreads()
    try:
        for _ in range(60):
            h, w = (int(v) for v in rng.integers(8, 200, 2))
            m = np.zeros((h, w), np.uint8)
            for _ in range(int(rng.integers(0, 8))):
                x, y = int(rng.integers(0, w)), int(rng.integers(0, h))
                m[y:y + int(rng.integers(1, 30)), x:x + int(rng.integers(1, 30))] = 255
            if rng.random() < 0.8:
                m[rng.random((h, w)) < 0.02] = 255
            n0, lab0, st0, ce0 = cv2.connectedComponentsWithStats(m, connectivity=8,
                                                                  ltype=cv2.CV_32S)
            for threads in (1, 2):
                cv2.setNumThreads(threads)
                n, lab, st, ce = _components(m)
                assert n == n0
                np.testing.assert_array_equal(lab, lab0)
                np.testing.assert_array_equal(st[1:], st0[1:])
                np.testing.assert_array_equal(ce[1:], ce0[1:])
                assert not st[0].any() and not ce[0].any()
    finally:
        cv2.setNumThreads(before)


def test_a_tree_behind_the_vehicle_is_not_taken_for_its_glass(ctx):
    """A UGV's view of the vehicle with a tree's dark crown behind it, touching its roof (as in
    paper_field's UGV frames): the crown is dark like the glass but green, and stays out."""
    from dataclasses import replace

    from sim.world import Field, Ground, PlacedObject, Tree, UtilityVehicle

    ute = PlacedObject(6, UtilityVehicle(), (0.0, 0.0, 0.0), 1.2)
    tree = PlacedObject(1000, Tree(height=6.0, canopy_radius=3.0, seed=3), (70.0, 5.0, 0.0), 0.0)
    scene = Scene(Field((ute, tree), ground=Ground(), ground_id=1).render_items(), ctx=ctx)
    cam = CameraModel.from_physical(6e-3).with_size(400, 300)
    pose = look_at(np.array([-45.0, 0.0, 1.25]), np.array([0.0, 0.0, 0.9]))
    out, rgb = _frame(scene, pose, cam, np.random.default_rng(4))
    scene.release()
    truth, crown = out.ids == 6, out.ids == 1000
    grown = np.zeros_like(truth)
    grown[1:-1, 1:-1] = truth[:-2, 1:-1] | truth[2:, 1:-1] | truth[1:-1, :-2] | truth[1:-1, 2:]
    assert np.count_nonzero(crown & grown) > 5  # the crown touches the vehicle in the image
    no_green = [replace(r, green_excess_rel=0.0) for r in default_rules()]
    extra = []
    for rules in (None, no_green):
        b = max((b for b in Segmenter(cam, rules).segment(rgb) if b.kind == "vehicle"),
                key=lambda b: b.area_px)
        extra.append(np.count_nonzero(b.full_mask(truth.shape) & crown))
    print("crown pixels taken in: with / without the vegetation rule", extra)
    # a band of the crown next to the roof still comes in (its 5 x 5 mean takes in the glass)
    assert extra[0] < 0.04 * truth.sum() and extra[1] > 0.1 * truth.sum()
