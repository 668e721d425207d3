"""The soft area against the true covered area: lighting, the vehicle, the local background.

The truth is the object's coverage of each pixel: a synthetic polygon filled at 8 x 8 samples
per pixel, or the renderer's id pass of a 4x finer camera over the same window (16 samples per
pixel). Uses ``sim.world`` only to build test scenes.
"""

import math

import cv2
import numpy as np
import pytest

from sensors import segment
from sensors.camera import CameraModel, CameraSettings, look_at
from sensors.isp import demosaic, expose
from sensors.obsmodel import relative_exposure
from sensors.render import Lighting, Scene
from sensors.segment import Segmenter, rules_for_exposure

SS = 8  # samples per pixel side of the synthetic coverage


def _coverage(h: int, w: int, corners: np.ndarray) -> np.ndarray:
    """(h, w) fraction of each pixel inside the polygon ``corners`` (n, 2) px (8 x 8 samples)."""
    big = np.zeros((h * SS, w * SS), np.uint8)
    p = np.round((np.asarray(corners) + 0.5) * SS - 0.5).astype(np.int32)
    cv2.fillPoly(big, [p], 1)
    return big.reshape(h, SS, w, SS).mean(axis=(1, 3))


def _rectangle(cx, cy, length, width, angle):
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[cx + c * x - s * y, cy + s * x + c * y] for x, y in
                     ((-length / 2, -width / 2), (length / 2, -width / 2),
                      (length / 2, width / 2), (-length / 2, width / 2))])


def _grass(h, w, rng):
    """Olive pasture with a smooth brightness texture (8 % sd, ~3 px grain)."""
    tex = cv2.GaussianBlur(rng.normal(0, 1, (h, w)).astype(np.float32), (0, 0), 3) * 3
    return 0.9 * np.array([100.0, 110.0, 58.0]) * (1 + 0.08 * tex[..., None])


@pytest.mark.parametrize("paint_level", [1.2, 0.6])
def test_vehicle_area_does_not_depend_on_how_bright_its_paint_is(paint_level):
    """A red body on grass, its paint lit brighter or darker than the grass (a low or a high
    sun on its vertical panels): the area is its covered area within 1 % either way. (The
    hard pixel count the vehicle had before kept an edge pixel while its colour passed the
    rule: -0.4 % with bright paint, -2.4 % with dark paint.)"""
    h = w = 96
    cam = CameraModel.from_physical(8e-3).with_size(w, h)
    errors = []
    for k in range(4):
        rng = np.random.default_rng(k)
        cov = _coverage(h, w, _rectangle(48.3 + 0.23 * k, 47.6, 40, 18, 0.31 + 0.2 * k))
        paint = np.array([150.0, 22.0, 16.0]) * paint_level
        img = cov[..., None] * paint + (1 - cov[..., None]) * _grass(h, w, rng)
        img = np.clip(img + rng.normal(0, 1.5, img.shape), 0, 255).astype(np.uint8)
        (blob,) = [b for b in Segmenter(cam).segment(img) if b.kind == "vehicle"]
        errors.append(blob.soft_area_px / cov.sum() - 1)
    print("vehicle relative area errors", np.round(errors, 4))
    assert abs(np.mean(errors)) < 0.01
    assert max(abs(e) for e in errors) < 0.015


def _sun(elevation_deg: float, azimuth_deg: float = 30.0) -> Lighting:
    el, az = math.radians(elevation_deg), math.radians(azimuth_deg)
    return Lighting(sun_direction_enu=(math.cos(el) * math.sin(az),
                                       math.cos(el) * math.cos(az), math.sin(el)),
                    sun=0.7, ambient=0.3)


@pytest.fixture(scope="module")
def vehicle_scene(ctx):
    from sim.world import Field, Ground, PlacedObject, UtilityVehicle

    ute = PlacedObject(6, UtilityVehicle(), (0.0, 0.0, 0.0), 0.5)
    scene = Scene(Field((ute,), ground=Ground(), ground_id=1).render_items(), ctx=ctx)
    yield ute, scene
    scene.release()


#: (focal length m, range m, camera height m, shutter s, window px): a UAV's 8 mm camera at
#: 250 m and 0.5 ms (strong_wind) and a UGV's 6 mm camera at 46 m on a 1.25 m mast.
VIEWS = {"uav": (8e-3, 250.0, 130.0, 0.5e-3, 64), "ugv": (6e-3, 46.0, 1.25, 1e-3, 160)}


def _vehicle_errors(ute, scene, view: str, sun_el: float, n_az: int = 6) -> np.ndarray:
    """Relative errors of the vehicle's soft area against its coverage over ``n_az`` azimuths
    (every ``360 / n_az`` deg from 7 deg)."""
    f, rng_m, height, shutter, size = VIEWS[view]
    full = CameraModel.from_physical(f)
    settings = CameraSettings(shutter_s=shutter)
    seg = Segmenter(full.window(0, 0, size, size), rules_for_exposure(relative_exposure(settings)))
    scene.lighting = _sun(sun_el)
    rng = np.random.default_rng(11)
    centre = np.asarray(ute.centre_enu)
    out = []
    for az in np.radians(np.arange(n_az) * 360.0 / n_az + 7.0):
        horiz = math.sqrt(rng_m**2 - (height - centre[2]) ** 2)
        eye = np.array([horiz * math.cos(az), horiz * math.sin(az), height])
        pose = look_at(eye, centre)
        x0, y0 = (round(float(c) - size / 2) & ~1 for c in (full.cx, full.cy))
        cam = full.window(x0, y0, size, size)
        rgb = demosaic(expose(scene.render(pose, cam, ids=False).rgb, settings, rng))
        hi = scene.render(pose, full.window(x0, y0, size, size, 4))
        cov = (hi.ids == 6).reshape(size, 4, size, 4).mean(axis=(1, 3))
        blobs = [b for b in seg.segment(rgb) if b.kind == "vehicle"]
        blob = max(blobs, key=lambda b: b.area_px)
        out.append(blob.soft_area_px / cov.sum() - 1)
    return np.array(out)


@pytest.mark.parametrize("view", ["uav", "ugv"])
def test_rendered_vehicle_area_under_a_high_and_a_low_sun(vehicle_scene, view):
    """The vehicle's area over six azimuths, the sun at 30 and at 70 deg elevation: within
    1.5 % of its covered area under either sun and within 1.5 % of itself between them. (The
    hard pixel count: -2 % at 30 deg and -7 to -8 % at 70 deg in the UAV's view.)"""
    ute, scene = vehicle_scene
    low, high = (_vehicle_errors(ute, scene, view, el) for el in (30.0, 70.0))
    print(view, "mean relative error, sun 30 / 70 deg:", round(low.mean(), 4),
          round(high.mean(), 4))
    assert abs(low.mean()) < 0.015 and abs(high.mean()) < 0.015
    assert abs(high.mean() - low.mean()) < 0.015


def test_the_background_is_local_round_a_vehicle_seen_against_the_horizon(vehicle_scene,
                                                                          monkeypatch):
    """From a UGV's mast the vehicle's roof stands against the sky, its wheels on the grass,
    and the ring, pushed out of the gaps between the wheels, holds more sky than the band:
    the ring's mean as the background makes the area too large (+1.3 % over 12 azimuths,
    sun at 30 deg; +2.4 % in strong_wind's UGV views), the local background does not
    (-0.5 %)."""
    ute, scene = vehicle_scene
    local = _vehicle_errors(ute, scene, "ugv", 30.0, n_az=12)
    monkeypatch.setattr(segment, "_local_background",
                        lambda F, ring, b_ring: np.full(F.shape, b_ring, np.float32))
    ring_mean = _vehicle_errors(ute, scene, "ugv", 30.0, n_az=12)
    print("UGV view: relative error local / ring mean", round(local.mean(), 4),
          round(ring_mean.mean(), 4))
    assert abs(local.mean()) < 0.01
    assert ring_mean.mean() > local.mean() + 0.01


def _square_errors(level_dn: float, rules) -> np.ndarray:
    """Relative errors of a white square's soft area against its coverage: a 60 x 45 px
    rectangle of grey ``level_dn`` (all channels) on grass, 2 DN of noise, 4 placements
    (-1: not found)."""
    h = w = 120
    cam = CameraModel.from_physical(8e-3).with_size(w, h)
    out = []
    for k in range(4):
        rng = np.random.default_rng(20 + k)
        cov = _coverage(h, w, _rectangle(60.4 + 0.31 * k, 59.7, 60, 45, 0.21 + 0.17 * k))
        img = cov[..., None] * level_dn + (1 - cov[..., None]) * _grass(h, w, rng)
        img = np.clip(img + rng.normal(0, 2.0, img.shape), 0, 255).astype(np.uint8)
        blobs = [b for b in Segmenter(cam, rules).segment(img) if b.kind == "square"]
        area = max((b.soft_area_px for b in blobs), default=0.0)  # 0: not found
        out.append(area / cov.sum() - 1)
    return np.array(out)


@pytest.mark.parametrize("level_dn", [130.0, 131.0, 132.0])
def test_a_square_as_bright_as_its_threshold_keeps_its_whole_area(level_dn):
    """A square whose value lies just below the rule's ``v_min`` (135 DN: a white square under
    a low sun, as in calibration views that read -2 to -10 % and z down to -40): noise lifts
    a few of its pixels over the threshold. The hysteresis growth down to 115 DN recovers the
    whole outline from them, within 0.5 %; without it (``grow_v_min=0``) the sparse seeds
    give a fragment of the square, or several."""
    import dataclasses

    rules = segment.default_rules()
    plain = tuple(dataclasses.replace(r, grow_v_min=0) if r.kind == "square" else r
                  for r in rules)
    grown = _square_errors(level_dn, rules)
    ragged = _square_errors(level_dn, plain)
    print(f"level {level_dn}: grown {np.round(grown, 4)}, without growth {np.round(ragged, 4)}")
    assert np.max(np.abs(grown)) < 0.005
    assert np.min(ragged) < -0.02


def _vehicle_image(rng, h=160, w=240, paint=(60, 120, 100, 140), trim=None, shed=None,
                   horizon=None):
    """A red body (x0, x1, y0, y1 px) on grass under a sky, in front of a one-pixel grey
    horizon line (row, x0, x1) and a grey shed, with grey trim (rectangles)."""
    img = np.empty((h, w, 3))
    img[:] = _grass(h, w, rng)
    img[:40] = (150.0, 180.0, 240.0)  # sky
    if horizon is not None:
        row, x0, x1 = horizon
        img[row, x0:x1] = (100.0, 100.0, 100.0)
    for box, colour in ((shed, (105.0, 105.0, 108.0)), (paint, (150.0, 22.0, 16.0)),
                        (trim, (92.0, 92.0, 95.0))):
        if box is not None:
            x0, x1, y0, y1 = box
            img[y0:y1, x0:x1] = colour
    img = np.clip(img + rng.normal(0, 1.5, img.shape), 0, 255).astype(np.uint8)
    return img


def _vehicle_blob(img):
    cam = CameraModel.from_physical(8e-3).with_size(img.shape[1], img.shape[0])
    blobs = [b for b in Segmenter(cam).segment(img) if b.kind == "vehicle"]
    return max(blobs, key=lambda b: b.soft_area_px)


def test_a_grey_shed_behind_the_vehicle_is_foreign_and_flags_it():
    """A shed wider than the reach touching the vehicle's paint: not joined (the area stays the
    paint's) and the blob touches another object (so it is not fused). Without the shed, or
    with only the horizon's one-pixel grey line running into the vehicle, nothing is flagged."""
    rng = np.random.default_rng(31)
    alone = _vehicle_blob(_vehicle_image(rng))
    assert not alone.touches_other
    assert alone.soft_area_px == pytest.approx(60 * 40, rel=0.03)
    shed = _vehicle_blob(_vehicle_image(rng, shed=(100, 220, 30, 110)))
    assert shed.touches_other
    assert shed.soft_area_px < 1.05 * 60 * 40  # the shed's 6000 px are not the vehicle's
    line = _vehicle_blob(_vehicle_image(rng, horizon=(105, 5, 235)))
    assert not line.touches_other


def test_a_near_vehicles_own_trim_wider_than_24_px_stays_its_own():
    """Grey trim 40 px wide at the end of a 150 px body: within the reach (0.35 of the paint's
    larger side), joined whole and not foreign; with the fixed 24 px reach it would go on beyond
    it and flag every near view."""
    import dataclasses

    rng = np.random.default_rng(32)
    img = _vehicle_image(rng, paint=(30, 180, 100, 140), trim=(180, 220, 104, 138))
    blob = _vehicle_blob(img)
    assert not blob.touches_other
    assert blob.soft_area_px == pytest.approx(150 * 40 + 40 * 34, rel=0.03)
    fixed = tuple(dataclasses.replace(r, dark_adjunct_rel=0.0) if r.kind == "vehicle" else r
                  for r in segment.default_rules())
    cam = CameraModel.from_physical(8e-3).with_size(img.shape[1], img.shape[0])
    (b,) = [b for b in Segmenter(cam, fixed).segment(img) if b.kind == "vehicle"]
    assert b.touches_other
