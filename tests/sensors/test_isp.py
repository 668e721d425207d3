"""Image formation: mosaic/demosaic, noise model statistics, gain, saturation, blur, seeding."""

import cv2
import numpy as np
import pytest

from sensors.camera import CameraSettings
from sensors.errors import SensorValueError
from sensors.isp import (
    SensorResponse,
    demosaic,
    expose,
    mosaic,
    motion_blur,
    standard_normal_fast,
)


def test_mosaic_layout_and_demosaic_recovers_flat_colours():
    img = np.zeros((16, 16, 3), np.uint8)
    img[..., 0], img[..., 1], img[..., 2] = 200, 100, 30
    raw = mosaic(img)
    assert raw[0, 0] == 200 and raw[0, 1] == 100 and raw[1, 0] == 100 and raw[1, 1] == 30
    for method in ("bilinear", "ea", "vng"):
        out = demosaic(raw, method)
        np.testing.assert_array_equal(out[4:-4, 4:-4], img[4:-4, 4:-4])


def test_noise_matches_shot_plus_read_model():
    resp = SensorResponse()
    s = CameraSettings(shutter_s=1e-3)
    flat = np.full((256, 256, 3), 120, np.uint8)
    raw = expose(flat, s, np.random.default_rng(1), response=resp).astype(float)
    e = 120 / 255 * resp.signal_e_per_s * 1e-3 + resp.dark_e_per_s * 1e-3
    k = 255 / (0.95 * resp.full_well_e)
    assert raw.mean() == pytest.approx(e * k, abs=0.02)
    # quantisation adds 1/12 DN^2
    assert raw.var() == pytest.approx((e + resp.read_noise_e**2) * k * k + 1 / 12, rel=0.03)


def test_gain_saturation_and_exposure():
    flat = np.full((64, 64, 3), 100, np.uint8)
    rng = np.random.default_rng(2)
    a = expose(flat, CameraSettings(gain_db=0.0), rng).astype(float).mean()
    b = expose(flat, CameraSettings(gain_db=20 * np.log10(2)), rng).astype(float).mean()
    c = expose(flat, CameraSettings(), rng, exposure_s=2e-3).astype(float).mean()
    assert b == pytest.approx(2 * a, rel=0.01)
    assert c == pytest.approx(2 * a, rel=0.01)
    sat = expose(np.full((32, 32, 3), 255, np.uint8), CameraSettings(shutter_s=0.1), rng)
    assert np.all(sat == 255)
    # full-well clip: at 0 dB the full well maps to 255, higher gain cannot exceed 255
    sat2 = expose(np.full((32, 32, 3), 255, np.uint8), CameraSettings(shutter_s=0.1, gain_db=18),
                  rng)
    assert sat2.max() == 255 and sat2.dtype == np.uint8


def test_expected_dn_matches_noisy_mean():
    from sensors.isp import expected_dn

    s = CameraSettings(shutter_s=0.8e-3, gain_db=3.0)
    flat = np.full((128, 128, 3), 150, np.uint8)
    raw = expose(flat, s, np.random.default_rng(4)).astype(float)
    assert raw.mean() == pytest.approx(expected_dn(150 / 255, s), abs=0.05)
    assert expected_dn(1.0, CameraSettings(shutter_s=1.0)) == 255.0


def test_seeded_reproducible():
    img = (np.random.default_rng(0).random((48, 64, 3)) * 255).astype(np.uint8)
    a = expose(img, CameraSettings(), np.random.default_rng(7))
    b = expose(img, CameraSettings(), np.random.default_rng(7))
    c = expose(img, CameraSettings(), np.random.default_rng(8))
    assert np.array_equal(a, b) and not np.array_equal(a, c)


def test_fast_normal_moments():
    n = standard_normal_fast(np.random.default_rng(3), (400_000,)).astype(np.float64)
    assert abs(n.mean()) < 0.01 and n.std() == pytest.approx(1.0, abs=0.01)
    assert np.mean(np.abs(n) > 1.96) == pytest.approx(0.05, abs=0.003)


def test_motion_blur_spreads_point_and_keeps_energy():
    img = np.zeros((41, 41, 3), np.uint8)
    img[20, 20] = 255
    out = motion_blur(img, (8.0, 0.0)).astype(float)
    cols = np.flatnonzero(out[20, :, 0] > 0)
    assert cols.min() <= 17 and cols.max() >= 23 and out[:19].sum() == 0
    assert out[..., 0].sum() == pytest.approx(255, rel=0.05)
    # centroid stays
    x = np.arange(41)
    assert (out[20, :, 0] * x).sum() / out[20, :, 0].sum() == pytest.approx(20, abs=0.05)
    assert motion_blur(img, (0.1, 0.1)) is img
    raw = expose(img, CameraSettings(), np.random.default_rng(0), motion_blur_px=(0, 6))
    assert raw.shape == (41, 41)


def test_image_motion_from_poses():
    from sensors.camera import CameraModel, look_at
    from sensors.isp import image_motion_px

    cam = CameraModel.xcd_x710cr(dist=(0, 0, 0, 0, 0))
    T0 = look_at([0.0, -100.0, 100.0], [0.0, 0.0, 0.0])
    T1 = T0.copy()
    T1[0, 3] += 0.05  # camera moves 5 cm east (camera x = east here) during the exposure
    du, dv = image_motion_px(cam, T0, T1, [0.0, 0.0, 0.0])
    # the scene moves the other way by f * 0.05 / range
    assert du == pytest.approx(-cam.fx * 0.05 / np.hypot(100, 100), rel=1e-3)
    assert abs(dv) < 1e-6


def test_bad_inputs():
    with pytest.raises(SensorValueError, match="rgb"):
        expose(np.zeros((4, 4), np.uint8), CameraSettings(), np.random.default_rng(0))
    with pytest.raises(SensorValueError, match="Generator"):
        expose(np.zeros((4, 4, 3), np.uint8), CameraSettings(), 3)
    with pytest.raises(SensorValueError, match="exposure_s"):
        expose(np.zeros((4, 4, 3), np.uint8), CameraSettings(), np.random.default_rng(0),
               exposure_s=-1.0)
    with pytest.raises(SensorValueError, match="method"):
        demosaic(np.zeros((4, 4), np.uint8), "magic")
    with pytest.raises(SensorValueError, match="full_well_e"):
        SensorResponse(full_well_e=0)
    assert cv2 is not None


def test_counter_based_noise_is_white_and_new_each_frame():
    """The per-pixel noise (SplitMix64 of the pixel counter under a key drawn per frame) has the
    model's variance, no correlation between neighbouring pixels nor between two frames, and
    a window's noise is that of the same pixels of the whole frame."""
    from sensors.isp import expose_windows

    flat = np.full((384, 512, 3), 120, np.uint8)
    rng = np.random.default_rng(12)
    a = expose(flat, CameraSettings(), rng).astype(float)
    b = expose(flat, CameraSettings(), rng).astype(float)
    da, db = a - a.mean(), b - b.mean()
    var = da.var()
    resp = SensorResponse()
    e = 120 / 255 * resp.signal_e_per_s * 1e-3 + resp.dark_e_per_s * 1e-3
    k = 255 / (0.95 * resp.full_well_e)
    assert var == pytest.approx((e + resp.read_noise_e**2) * k * k + 1 / 12, rel=0.03)
    n = da.size
    for c in ((da[:, 1:] * da[:, :-1]).mean(), (da[1:] * da[:-1]).mean(),
              (da[:, 2:] * da[:, :-2]).mean(), (da * db).mean()):
        assert abs(c / var) < 4.5 / np.sqrt(n)  # 4.5 sigma of a zero correlation
    win = [(64, 32, 200, 130)]
    r1, r2 = np.random.default_rng(5), np.random.default_rng(5)
    full = expose(flat, CameraSettings(), r1)
    (part,) = expose_windows([flat[32:130, 64:200]], win, flat.shape[:2], CameraSettings(), r2)
    np.testing.assert_array_equal(part, full[32:130, 64:200])
    assert r1.bytes(8) == r2.bytes(8)
