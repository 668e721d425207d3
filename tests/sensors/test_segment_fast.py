"""The segmentation's fast path (one thresholding pass, then each kind's steps on a crop around
its colour mask) against the previous whole-region implementation, kept here as the reference:
every blob field bit for bit, on random images and on rendered frames of the paper field.

Uses ``sim.world`` only to build the paper field's scene (the sensors package never imports sim).
"""


import numpy as np
import pytest

from sensors.camera import CameraModel, CameraSettings, look_at
from sensors.isp import demosaic, expose
from sensors.segment import (
    Blob,
    KindRule,
    Segmenter,
    _classify,
    _components,
    _in_range,
    _shape,
    _threshold_luts,
    default_rules,
)


def _reference_region(seg: Segmenter, a: np.ndarray, origin=(0, 0)) -> list[Blob]:
    """The previous ``Segmenter._segment_region``: every step on the whole region."""
    import cv2

    ox, oy = origin
    h, w = a.shape[:2]
    weights = seg._weights[oy:oy + h, ox:ox + w]
    hsv = cv2.cvtColor(a, cv2.COLOR_RGB2HSV)
    comps, kept_fg, foreign_fg = {}, {}, []
    for rule in seg.rules:
        mask, foreign = seg._refine(_in_range(hsv, rule), hsv, rule, a)
        _n, labels, stats, cents = _components(mask)
        small = (stats[:, 4] < rule.min_area_px) | (np.minimum(stats[:, 2], stats[:, 3]) < 2)
        keep = np.flatnonzero(~small)
        keep = keep[keep > 0]
        for lab in np.flatnonzero(small):
            if lab == 0:
                continue
            x, y, bw, bh = (int(v) for v in stats[lab, :4])
            sub = mask[y:y + bh, x:x + bw]
            sub[labels[y:y + bh, x:x + bw] == lab] = 0
        kept_fg[rule.kind] = mask
        if foreign is not None:
            foreign_fg.append(foreign)
        comps[rule.kind] = (labels, stats, cents, keep)
    any_fg = np.zeros((h, w), np.uint8)
    for m in (*kept_fg.values(), *foreign_fg):
        cv2.bitwise_or(any_fg, m, dst=any_fg)
    blobs = []
    k3 = np.ones((3, 3), np.uint8)
    for rule in seg.rules:
        labels, stats, cents, keep = comps[rule.kind]
        other = cv2.bitwise_and(any_fg, cv2.bitwise_not(kept_fg[rule.kind]))
        for lab in keep:
            x, y, bw, bh, area = (int(s) for s in stats[lab])
            pad = 7
            x0, y0 = max(0, x - pad), max(0, y - pad)
            x1, y1 = min(w, x + bw + pad), min(h, y + bh + pad)
            m = (labels[y0:y1, x0:x1] == lab).astype(np.uint8)
            oth = other[y0:y1, x0:x1]
            touches_other = bool(np.any(cv2.dilate(m, k3, iterations=2) & (oth > 0)))
            fg_else = ((any_fg[y0:y1, x0:x1] > 0) & (m == 0)).astype(np.uint8)
            soft, alpha = seg._soft_area(a[y0:y1, x0:x1], m, fg_else, rule,
                                         weights[y0:y1, x0:x1])
            perim, solidity = _shape(m, alpha, area)
            border = x <= 0 or y <= 0 or x + bw >= w or y + bh >= h
            blobs.append(Blob(
                kind=rule.kind, bbox=(x + ox, y + oy, bw, bh), area_px=area, soft_area_px=soft,
                centroid=np.array(cents[lab], dtype=np.float64) + np.array([ox, oy]),
                perimeter_px=perim, solidity=solidity, touches_border=bool(border),
                touches_other=touches_other, mask=alpha >= 0.5,
                window=(x0 + ox, y0 + oy, x1 + ox, y1 + oy)))
    return blobs


def _assert_same(blobs, ref) -> None:
    assert len(blobs) == len(ref)
    for b, r in zip(blobs, ref, strict=True):
        assert (b.kind, b.bbox, b.area_px, b.window) == (r.kind, r.bbox, r.area_px, r.window)
        assert b.soft_area_px == r.soft_area_px  # bit for bit
        np.testing.assert_array_equal(b.centroid, r.centroid)
        assert (b.perimeter_px, b.solidity) == (r.perimeter_px, r.solidity)
        assert (b.touches_border, b.touches_other) == (r.touches_border, r.touches_other)
        np.testing.assert_array_equal(b.mask, r.mask)


def _random_frame(rng: np.random.Generator, h: int, w: int) -> np.ndarray:
    """Noisy grass with white, magenta, blue, red and dark / grey patches, some on the
    edges, some touching each other."""
    img = np.empty((h, w, 3), np.uint8)
    img[...] = (60, 110, 40)
    img = np.clip(img + rng.normal(0, 12, img.shape), 0, 255).astype(np.uint8)
    colours = [(200, 200, 195), (180, 40, 170), (40, 60, 190), (170, 25, 25), (15, 15, 18),
               (90, 90, 92), (20, 60, 15)]
    for _ in range(int(rng.integers(0, 14))):
        c = np.array(colours[int(rng.integers(len(colours)))], float)
        x, y = int(rng.integers(-10, w)), int(rng.integers(-10, h))
        bw, bh = (int(v) for v in rng.integers(1, 40, 2))
        ys, xs = slice(max(0, y), max(0, y + bh)), slice(max(0, x), max(0, x + bw))
        patch = img[ys, xs]
        img[ys, xs] = np.clip(c + rng.normal(0, 8, patch.shape), 0, 255).astype(np.uint8)
    if rng.random() < 0.3:  # salt: isolated pixels of every colour
        n = int(rng.integers(1, 60))
        img[rng.integers(0, h, n), rng.integers(0, w, n)] = rng.integers(0, 256, (n, 3))
    return img


@pytest.mark.parametrize("threads", [1, 2])
def test_fast_path_equals_the_whole_region_steps_on_random_frames(threads):
    import cv2

    rng = np.random.default_rng(13)
    before = cv2.getNumThreads()
    cv2.setNumThreads(threads)
    try:
        for _ in range(40):
            h, w = (int(v) for v in rng.integers(24, 260, 2))
            cam = CameraModel.xcd_x710cr().with_size(w, h)
            seg = Segmenter(cam)
            a = _random_frame(rng, h, w)
            _assert_same(seg.segment(a), _reference_region(seg, a))
    finally:
        cv2.setNumThreads(before)


def test_classify_equals_in_range_for_every_hsv_value():
    """One pass's bits and boxes equal each rule's ``cv2.inRange`` union and its bounding box,
    hues above 179 included; custom rules (any hue, several intervals) too."""
    import cv2

    rules = (*default_rules(), KindRule("any", (), s_min=10, s_max=200, v_min=5, v_max=250),
             KindRule("two", ((0, 0), (179, 179)), s_min=255, v_max=0))
    luts = _threshold_luts(rules)
    rng = np.random.default_rng(5)
    for _ in range(20):
        h, w = (int(v) for v in rng.integers(1, 90, 2))
        hsv = rng.integers(0, 256, (h, w, 3)).astype(np.uint8)
        if rng.random() < 0.5:
            hsv[..., 0] %= 181  # mostly valid hues, 180 included
        bits = np.empty((h, w), np.uint8)
        boxes = np.empty((len(rules), 4), np.int64)
        _classify(hsv, *luts, bits, boxes)
        for i, r in enumerate(rules):
            ref = _in_range(hsv, r)
            np.testing.assert_array_equal((bits & (1 << i)) > 0, ref > 0)
            x, y, bw, bh = cv2.boundingRect(ref)
            if bw == 0:
                assert boxes[i, 2] < boxes[i, 0]
            else:
                assert tuple(boxes[i]) == (x, y, x + bw - 1, y + bh - 1)


@pytest.mark.parametrize("eye", [(-120.0, -60.0, 90.0), (110.0, 40.0, 70.0),
                                 (-30.0, 95.0, 45.0), (20.0, -40.0, 12.0), (150.0, 0.0, 100.0)])
def test_fast_path_equals_the_whole_region_steps_on_rendered_frames(paper, eye):
    _field, scene = paper
    cam = CameraModel.xcd_x710cr()
    seg = Segmenter(cam)
    pose = look_at(np.array(eye), np.array([10.0, 0.0, 0.5]))
    rgb = demosaic(expose(scene.render(pose, cam, ids=False).rgb, CameraSettings(),
                          np.random.default_rng(2)))
    blobs = seg.segment(rgb)
    assert len(blobs) >= 2  # the frame holds objects of the field
    _assert_same(blobs, _reference_region(seg, rgb))
    # a window of the frame, segmented on its own, as the windows mode does
    x0, y0, x1, y1 = 100, 80, 900, 700
    _assert_same(seg.segment(rgb, [(x0, y0, x1, y1)]),
                 _reference_region(seg, rgb[y0:y1, x0:x1], (x0, y0)))
