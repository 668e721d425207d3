"""Camera model: intrinsics, projection vs OpenCV, calibration files, settings and modes."""

import cv2
import numpy as np
import pytest

from sensors.camera import (
    DEFAULT_DISTORTION,
    XCD_X710CR_MODES,
    CameraModel,
    CameraSettings,
    check_pose,
    load_calibration,
    look_at,
    partial_scan_mode,
    save_calibration,
)
from sensors.errors import SensorValueError

STRONG = (-0.28, 0.09, 0.0012, -0.0009, -0.01)


def _points(rng, n=400):
    x = rng.uniform(-0.25, 0.25, n)
    y = rng.uniform(-0.19, 0.19, n)
    z = rng.uniform(2.0, 300.0, n)
    return np.stack([x * z, y * z, z], axis=1)


def test_default_intrinsics_from_physical_parameters():
    cam = CameraModel.xcd_x710cr()
    assert (cam.width, cam.height) == (1024, 768)
    assert cam.fx == pytest.approx(12e-3 / 4.65e-6)
    assert cam.focal_length_m == pytest.approx(12e-3)
    assert (cam.cx, cam.cy) == (511.5, 383.5)
    hfov, _vfov = cam.fov_deg
    assert hfov == pytest.approx(np.degrees(2 * np.arctan(1024 * 4.65e-6 / 2 / 12e-3)))
    assert cam.dist == DEFAULT_DISTORTION


@pytest.mark.parametrize("dist", [DEFAULT_DISTORTION, STRONG, (0, 0, 0, 0, 0)])
def test_project_matches_cv2_projectPoints(dist):
    rng = np.random.default_rng(1)
    cam = CameraModel.xcd_x710cr(dist=dist)
    p = _points(rng)
    ref, _ = cv2.projectPoints(p, np.zeros(3), np.zeros(3), cam.K, cam.dist_coeffs)
    np.testing.assert_allclose(cam.project(p), ref.reshape(-1, 2), atol=1e-6, rtol=0)


@pytest.mark.parametrize("dist", [DEFAULT_DISTORTION, STRONG])
def test_back_project_matches_cv2_undistortPointsIter(dist):
    rng = np.random.default_rng(2)
    cam = CameraModel.xcd_x710cr(dist=dist)
    uv = np.stack([rng.uniform(0, 1023, 500), rng.uniform(0, 767, 500)], axis=1)
    crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 200, 1e-14)
    ref = cv2.undistortPoints(uv.reshape(-1, 1, 2), cam.K, cam.dist_coeffs, None, None, None,
                              crit).reshape(-1, 2)
    xy = cam.undistort_pixels(uv)
    # compare in pixel units (normalised * f)
    np.testing.assert_allclose(xy * cam.fx, ref * cam.fx, atol=1e-6, rtol=0)
    rays = cam.back_project(uv)
    np.testing.assert_allclose(np.linalg.norm(rays, axis=1), 1.0, atol=1e-12)
    np.testing.assert_allclose(cam.project(rays), uv, atol=1e-6, rtol=0)


def test_world_to_pixels_uses_cam_to_enu_and_look_at():
    cam = CameraModel.xcd_x710cr()
    eye, tgt = np.array([10.0, -40.0, 30.0]), np.array([2.0, 3.0, 1.0])
    T = look_at(eye, tgt)
    check_pose("T", T)
    uv, z = cam.world_to_pixels(np.array([tgt]), T)
    np.testing.assert_allclose(uv[0], [cam.cx, cam.cy], atol=1e-9)
    assert z[0] == pytest.approx(np.linalg.norm(tgt - eye))
    # a point above the target appears higher in the image (smaller v)
    uv2, _ = cam.world_to_pixels(np.array([tgt + np.array([0, 0, 1.0])]), T)
    assert uv2[0, 1] < cam.cy
    # against cv2 with the inverse pose
    rng = np.random.default_rng(3)
    p = tgt + rng.normal(0, 3, (50, 3))
    R = T[:3, :3].T
    t = -R @ T[:3, 3]
    ref, _ = cv2.projectPoints(p, cv2.Rodrigues(R)[0], t, cam.K, cam.dist_coeffs)
    np.testing.assert_allclose(cam.world_to_pixels(p, T)[0], ref.reshape(-1, 2), atol=1e-6)


def test_pixel_area_weights_match_numeric_jacobian():
    cam = CameraModel.xcd_x710cr(dist=STRONG).with_size(1024, 768)
    w = cam.pixel_area_weights()
    assert w.shape == (768, 1024)
    for u, v in [(0, 0), (511, 383), (1000, 700), (200, 600)]:
        h = 1e-3
        pts = np.array([[u, v], [u + h, v], [u, v + h]], float)
        xy = cam.undistort_pixels(pts) * [cam.fx, cam.fy]
        J = np.stack([(xy[1] - xy[0]) / h, (xy[2] - xy[0]) / h], axis=1)
        assert w[v, u] == pytest.approx(abs(np.linalg.det(J)), rel=2e-3)
    assert np.all(CameraModel.xcd_x710cr(dist=(0, 0, 0, 0, 0)).pixel_area_weights() == 1)


@pytest.mark.parametrize("style", ["ros", "opencv"])
def test_calibration_roundtrip(tmp_path, style):
    cam = CameraModel.xcd_x710cr(dist=STRONG)
    path = tmp_path / f"cal_{style}.yaml"
    save_calibration(cam, path, style=style)
    back = load_calibration(path, expected_size=(1024, 768))
    np.testing.assert_allclose(back.K, cam.K, rtol=1e-15)
    assert back.dist == pytest.approx(cam.dist)
    assert (back.width, back.height) == (1024, 768)


def test_shipped_calibration_file_loads():
    from pathlib import Path

    path = Path(__file__).resolve().parents[2] / "assets/calibration/xcd_x710cr_12mm.yaml"
    cam = load_calibration(path, expected_size=(1024, 768))
    assert cam == CameraModel.xcd_x710cr()


def test_calibration_resolution_mismatch_and_missing_keys(tmp_path):
    path = tmp_path / "c.yaml"
    save_calibration(CameraModel.xcd_x710cr().for_mode("binning2x2"), path)
    with pytest.raises(SensorValueError, match=r"512x384, expected 1024x768"):
        load_calibration(path, expected_size=(1024, 768))
    bad = tmp_path / "bad.yaml"
    bad.write_text("image_width: 1024\nimage_height: 768\n")
    with pytest.raises(SensorValueError, match="camera_matrix"):
        load_calibration(bad)
    with pytest.raises(SensorValueError, match="does not exist"):
        load_calibration(tmp_path / "nope.yaml")
    four = tmp_path / "four.yaml"
    four.write_text(path.read_text().replace("cols: 5", "cols: 4").replace(
        "data: [-0.08, 0.12, 0.0005, -0.0003, 0.0]", "data: [-0.08, 0.12, 0.0005, -0.0003]"))
    assert load_calibration(four).dist == pytest.approx(DEFAULT_DISTORTION)


@pytest.mark.parametrize("f", [0.0, -1e-3, float("nan")])
def test_bad_focal_length(f):
    with pytest.raises(SensorValueError, match="focal_length_m"):
        CameraModel.from_physical(f)


def test_bad_intrinsics():
    with pytest.raises(SensorValueError, match="fx"):
        CameraModel(1024, 768, 0.0, 100.0, 1, 1)
    with pytest.raises(SensorValueError, match="width"):
        CameraModel(0, 768, 10.0, 100.0, 1, 1)
    with pytest.raises(SensorValueError, match="5"):
        CameraModel(10, 10, 10.0, 10.0, 1, 1, dist=(0.1, 0.2))
    with pytest.raises(SensorValueError, match=r"p_cam\[1\]"):
        CameraModel.xcd_x710cr().project(np.array([[0, 0, 1.0], [0, 0, -1.0]]))


@pytest.mark.parametrize(
    ("kw", "match"),
    [({"shutter_s": 5e-6}, "shutter_s"), ({"shutter_s": 18.0}, "shutter_s"),
     ({"gain_db": -1}, "gain_db"), ({"gain_db": 18.5}, "gain_db"), ({"mode": "fast"}, "mode")],
)
def test_bad_settings(kw, match):
    with pytest.raises(SensorValueError, match=match):
        CameraSettings(**kw)


def test_settings_edges_and_rates():
    CameraSettings(shutter_s=10e-6, gain_db=0)
    CameraSettings(shutter_s=17.5, gain_db=18)
    s = CameraSettings()
    assert s.max_frame_rate() == pytest.approx(30.0)
    assert CameraSettings(shutter_s=0.1).max_frame_rate() == pytest.approx(1 / 0.101)
    assert CameraSettings(mode="binning2x2").max_frame_rate() > 50
    assert CameraSettings(gain_db=6.0206).gain_linear == pytest.approx(2.0, rel=1e-4)


def test_modes_crop_and_bin_consistently():
    full = CameraModel.xcd_x710cr()
    rng = np.random.default_rng(4)
    p = _points(rng, 50)
    uv = full.project(p)
    binned = full.for_mode("binning2x2")
    assert (binned.width, binned.height) == (512, 384)
    # binned pixel j covers full pixels 2j, 2j+1 -> centre 2j + 0.5
    np.testing.assert_allclose(binned.project(p), (uv - 0.5) / 2, atol=1e-9)
    half = full.for_mode("partial_half")
    np.testing.assert_allclose(half.project(p), uv - [0, 192], atol=1e-9)
    assert XCD_X710CR_MODES["partial_half"].max_fps > XCD_X710CR_MODES["full"].max_fps
    with pytest.raises(SensorValueError, match="multiple of 4"):
        partial_scan_mode("x", 0, 3, 1024, 100)
    with pytest.raises(SensorValueError, match="inside"):
        partial_scan_mode("x", 0, 700, 1024, 100)
    with pytest.raises(SensorValueError, match="full"):
        binned.for_mode("binning2x2")


def test_window_samples_the_full_camera_s_points():
    """A window of the camera, at 1 or 4 samples per pixel side, projects every point where the
    full camera's pixel grid, cut and refined, puts it; a bad scale is refused."""
    cam = CameraModel.from_physical(12e-3)
    rng = np.random.default_rng(1)
    p = np.c_[rng.uniform(-20, 20, (50, 2)), rng.uniform(150, 300, 50)]
    uv = cam.project(p)
    for scale in (1, 4):
        crop = cam.window(300, 200, 96, 80, scale)
        assert (crop.width, crop.height) == (96 * scale, 80 * scale)
        want = (uv - [300, 200] + 0.5) * scale - 0.5  # pixel centres of the finer grid
        assert np.allclose(crop.project(p), want, atol=1e-9)
    assert cam.window(300, 200, 96, 96).cx == cam.cx - 300  # exact at scale 1
    with pytest.raises(SensorValueError, match="scale=0"):
        cam.window(0, 0, 8, 8, 0)
