"""Windowed sensing: windows around known objects, and the renderer, ISP and segmentation run in
windows only, each against the same stage run on the whole frame.

Uses ``sim.world`` only to build the paper field's scene (the sensors package never imports sim).
"""


import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sensors.camera import CameraModel, CameraSettings, look_at
from sensors.errors import SensorValueError
from sensors.isp import demosaic, expose, expose_windows
from sensors.observe import associate
from sensors.render import create_context
from sensors.segment import Segmenter
from sensors.windows import MARGIN_PX, merge_windows, object_windows
from sim.calibrate import area_model_for

AM = area_model_for(CameraModel.xcd_x710cr())
VIEWS = [(-120.0, -60.0, 90.0), (110.0, 40.0, 70.0), (-30.0, 95.0, 45.0), (20.0, -40.0, 12.0)]


def _pose(eye):
    return look_at(np.array(eye), np.array([10.0, 0.0, 0.5]))


def test_render_windows_equal_the_whole_frame_bit_for_bit(paper):
    _field, scene = paper
    cam = CameraModel.xcd_x710cr()  # distorted: the windows' remap reads a wider render region
    wins = [(0, 0, 64, 48), (300, 200, 452, 330), (960, 700, 1024, 768), (500, 10, 502, 12)]
    for eye in VIEWS[:2]:
        full = scene.render(_pose(eye), cam, ids=False)
        assert full.ids is None and full.depth is None
        patches = scene.render_windows(_pose(eye), cam, wins)
        for (x0, y0, x1, y1), p in zip(wins, patches, strict=True):
            np.testing.assert_array_equal(p, full.rgb[y0:y1, x0:x1])
    with_ids = scene.render(_pose(VIEWS[0]), cam)  # the id pass does not change the colour
    np.testing.assert_array_equal(with_ids.rgb, scene.render(_pose(VIEWS[0]), cam, ids=False).rgb)
    with pytest.raises(SensorValueError, match="window 0"):
        scene.render_windows(_pose(VIEWS[0]), cam, [(10, 10, 10, 20)])
    with pytest.raises(SensorValueError, match="outside"):
        scene.render_windows(_pose(VIEWS[0]), cam, [(1000, 10, 1030, 20)])


def test_expose_windows_equal_the_whole_frame_and_advance_the_generator_alike():
    rgb = np.random.default_rng(3).integers(0, 256, (60, 80, 3), dtype=np.uint8)
    wins = [(0, 0, 20, 10), (40, 30, 80, 60), (10, 50, 13, 57)]
    full = expose(rgb, CameraSettings(), np.random.default_rng(9), exposure_s=1.2e-3)
    rng = np.random.default_rng(9)
    raws = expose_windows([rgb[y0:y1, x0:x1] for x0, y0, x1, y1 in wins], wins, (60, 80),
                          CameraSettings(), rng, exposure_s=1.2e-3)
    for (x0, y0, x1, y1), r in zip(wins, raws, strict=True):
        np.testing.assert_array_equal(r, full[y0:y1, x0:x1])
    ref = np.random.default_rng(9)
    expose(rgb, CameraSettings(), ref, exposure_s=1.2e-3)  # the generator advances alike
    assert rng.integers(0, 2**62) == ref.integers(0, 2**62)
    with pytest.raises(SensorValueError, match="even origin"):
        expose_windows([rgb[1:5, 0:4]], [(0, 1, 4, 5)], (60, 80), CameraSettings(), rng)
    with pytest.raises(SensorValueError, match="patch 0"):
        expose_windows([rgb[0:5, 0:4]], [(0, 0, 4, 6)], (60, 80), CameraSettings(), rng)


def _frame(scene, cam, eye, seed):
    out = scene.render(_pose(eye), cam, ids=False)
    return demosaic(expose(out.rgb, CameraSettings(), np.random.default_rng(seed)))


def test_windows_contain_every_known_object_and_segment_as_the_whole_frame(paper):
    field, scene = paper
    cam = CameraModel.xcd_x710cr()
    seg = Segmenter(cam)
    known = field.known_objects()
    n_compared = 0
    for k, eye in enumerate(VIEWS):
        pose = _pose(eye)
        wins = object_windows(known, pose, cam)
        assert wins, "the field centre is in view: some object has a window"
        for i, a in enumerate(wins):  # disjoint, even origins, inside the image
            assert a[0] % 2 == 0 and a[1] % 2 == 0
            assert 0 <= a[0] < a[2] <= cam.width and 0 <= a[1] < a[3] <= cam.height
            for b in wins[i + 1:]:
                assert not (a[0] < b[2] and b[0] < a[2] and a[1] < b[3] and b[1] < a[3])
        uv, z = cam.world_to_pixels(np.array([o.centre_enu for o in known]), pose)
        for o, (u, v), zz in zip(known, uv, z, strict=True):
            reach = 6.0 + cam.f_px * o.radius_m / zz  # the association gate (>= the extent)
            if not (zz > 0 and 0 <= u < cam.width and 0 <= v < cam.height):
                continue
            box = (max(0, u - reach - MARGIN_PX), max(0, v - reach - MARGIN_PX),
                   min(cam.width, u + reach + MARGIN_PX), min(cam.height, v + reach + MARGIN_PX))
            assert any(w[0] <= box[0] and w[1] <= box[1] and w[2] >= box[2] and w[3] >= box[3]
                       for w in wins), (o.object_id, box, wins)
        rgb = _frame(scene, cam, eye, k)
        full = seg.segment(rgb)
        windowed = seg.segment(rgb, windows=wins)
        obs_full = associate(full, known, pose, cam, t_trigger=0.0, area_model=AM)
        obs_win = associate(windowed, known, pose, cam, t_trigger=0.0, area_model=AM)
        a = {o.object_id: o for o in obs_full.observations}
        b = {o.object_id: o for o in obs_win.observations}
        assert a.keys() == b.keys() and a
        for oid, o in a.items():
            w = b[oid]
            assert (o.area_m2, o.variance_m4, o.fusable, o.occluded, o.cut_by_border) == (
                w.area_m2, w.variance_m4, w.fusable, w.occluded, w.cut_by_border)
            n_compared += 1
        assert len(obs_win.unassociated) <= len(obs_full.unassociated)
    assert n_compared >= 12


def test_a_blob_cut_by_its_window_is_flagged(paper):
    _field, scene = paper
    cam = CameraModel.xcd_x710cr()
    seg = Segmenter(cam)
    pose = _pose(VIEWS[0])
    rgb = _frame(scene, cam, VIEWS[0], 0)
    big = max((b for b in seg.segment(rgb) if not b.touches_border), key=lambda b: b.area_px)
    x, y, bw, bh = big.bbox
    cut = (x - x % 2, y - y % 2, x + bw // 2, y + bh + 4)  # the left half of it
    blobs = seg.segment(rgb, windows=[cut])
    assert blobs and all(b.touches_border for b in blobs if b.kind == big.kind)
    with pytest.raises(SensorValueError, match="patch 0"):
        seg.segment_windows([rgb[0:10, 0:10]], [(0, 0, 12, 10)])
    assert pose.shape == (4, 4)


def test_window_settings_change_the_windows(paper):
    field, _ = paper
    cam = CameraModel.xcd_x710cr()
    known = field.known_objects()
    pose = _pose(VIEWS[1])
    base = object_windows(known, pose, cam)
    wide = object_windows(known, pose, cam, pose_uncertainty_rad=0.01)
    area = sum((w[2] - w[0]) * (w[3] - w[1]) for w in base)
    assert sum((w[2] - w[0]) * (w[3] - w[1]) for w in wide) > area
    assert object_windows(known, look_at(np.array([0.0, 0, 50.0]), np.array([30.0, 0, 100.0])),
                          cam) == []  # looking at the sky: every object behind or outside
    assert object_windows(known, pose, cam, observable_kinds=()) == []
    with pytest.raises(SensorValueError, match="pose_uncertainty_rad"):
        object_windows(known, pose, cam, pose_uncertainty_rad=float("nan"))


rects = st.tuples(st.integers(0, 90), st.integers(0, 90), st.integers(1, 30),
                  st.integers(1, 30)).map(lambda r: (r[0], r[1], r[0] + r[2], r[1] + r[3]))


@settings(max_examples=60, deadline=None)
@given(st.lists(rects, max_size=8))
def test_merged_windows_are_disjoint_and_cover_their_inputs(wins):
    out = merge_windows(wins)
    for i, a in enumerate(out):
        for b in out[i + 1:]:
            assert not (a[0] < b[2] and b[0] < a[2] and a[1] < b[3] and b[1] < a[3])
    for w in wins:
        assert any(o[0] <= w[0] and o[1] <= w[1] and o[2] >= w[2] and o[3] >= w[3] for o in out)
    assert len(out) <= len(wins)


def test_culling_items_out_of_view_leaves_every_pixel_unchanged(paper, monkeypatch):
    _field, scene = paper
    cam = CameraModel.xcd_x710cr()
    pose = _pose(VIEWS[3])  # low, looking across the field: many items behind or outside
    culled = scene.render(pose, cam)
    kept = [scene._in_view(scene._target(cam), np.linalg.inv(pose), None)]
    assert not all(kept[0]), "some items are out of view (else the check is empty)"
    monkeypatch.setattr(scene, "_in_view", lambda tgt, w2c, rect: [True] * len(scene.item_ids))
    everything = scene.render(pose, cam)
    np.testing.assert_array_equal(culled.rgb, everything.rgb)
    np.testing.assert_array_equal(culled.ids, everything.ids)


def test_raster_threads_sets_llvmpipe_threads_unless_the_user_did(monkeypatch):
    import os

    monkeypatch.delenv("LP_NUM_THREADS", raising=False)
    ctx = create_context(raster_threads=1)
    assert os.environ["LP_NUM_THREADS"] == "1"
    ctx.release()
    monkeypatch.setenv("LP_NUM_THREADS", "2")
    create_context(raster_threads=1).release()
    assert os.environ["LP_NUM_THREADS"] == "2"
    with pytest.raises(SensorValueError, match="raster_threads=-1"):
        create_context(raster_threads=-1)
