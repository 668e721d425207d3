"""Segmentation thresholds follow the exposure (issue 12: strong_wind's 0.5 ms shutter).

A white square and the red vehicle are rendered on the field's grass and exposed at half the
reference exposure (0.5 ms at 0 dB). With the rules of that exposure
(:func:`sensors.segment.rules_for_exposure`) the square is found whole and the vehicle's blob
keeps to its silhouette (renderer id buffer); with the reference rules (exposure ignored) the
square is not detected at all. The camera chain builds its segmenter from its settings.
"""

import math

import numpy as np
import pytest

from sensors.camera import CameraModel, CameraSettings, look_at
from sensors.errors import DependencyNotInstalled, SensorValueError
from sensors.isp import demosaic, expose
from sensors.obsmodel import relative_exposure
from sensors.render import Scene, create_context
from sensors.segment import WHITE_LEVEL_DN, Segmenter, default_rules, rules_for_exposure


@pytest.fixture(scope="module")
def ctx():
    try:
        return create_context()
    except DependencyNotInstalled as exc:  # pragma: no cover
        pytest.skip(str(exc))


def _scene_and_frame(ctx, shape, shutter_s, seed=3):
    from sim.world import Field, Ground, PlacedObject

    obj = PlacedObject(5, shape, (0.0, 0.0, 0.0), 0.4)
    field = Field((obj,), ground=Ground(), ground_id=1)
    cam = CameraModel.xcd_x710cr()
    eye = np.array([40.0, -30.0, 45.0])
    pose = look_at(eye, np.asarray(obj.centre_enu))
    scene = Scene(field.render_items(), ctx=ctx)
    try:
        out = scene.render(pose, cam)
    finally:
        scene.release()
    settings = CameraSettings(shutter_s=shutter_s)
    rgb = demosaic(expose(out.rgb, settings, np.random.default_rng(seed)))
    truth = int(np.count_nonzero(out.ids == obj.object_id))
    return cam, settings, rgb, truth


def _largest(blobs, kind):
    got = [b for b in blobs if b.kind == kind]
    return max(got, key=lambda b: b.soft_area_px) if got else None


def test_rules_scale_every_value_threshold_with_exposure():
    ref = {r.kind: r for r in default_rules()}
    half = {r.kind: r for r in rules_for_exposure(0.5)}
    for kind, r in ref.items():
        h = half[kind]
        assert abs(h.v_min - 0.5 * r.v_min) <= 0.5, kind
        assert abs(h.dark_adjunct_v - 0.5 * r.dark_adjunct_v) <= 0.5, kind
        assert (h.s_min, h.s_max, h.hue_ranges) == (r.s_min, r.s_max, r.hue_ranges)
    assert rules_for_exposure(1.0) == default_rules(WHITE_LEVEL_DN)
    for bad in (0.0, -1.0, math.nan, math.inf):
        with pytest.raises(SensorValueError, match="exposure"):
            rules_for_exposure(bad)


def test_square_at_half_exposure_is_found_only_with_scaled_thresholds(ctx):
    from sim.world import WhiteSquare

    cam, settings, rgb, truth = _scene_and_frame(ctx, WhiteSquare(), 0.5e-3)
    assert truth > 300
    e = relative_exposure(settings)
    assert e == pytest.approx(0.5)
    scaled = _largest(Segmenter(cam, rules_for_exposure(e)).segment(rgb), "square")
    assert scaled is not None
    assert scaled.soft_area_px == pytest.approx(truth, rel=0.05)
    # exposure ignored: the square (~100 DN) is below the 1 ms threshold of 135 DN
    assert _largest(Segmenter(cam, default_rules()).segment(rgb), "square") is None


def test_vehicle_at_half_exposure_keeps_to_its_silhouette(ctx):
    from sim.world import UtilityVehicle

    cam, _, rgb, truth = _scene_and_frame(ctx, UtilityVehicle(), 0.5e-3)
    _, _, rgb1, _ = _scene_and_frame(ctx, UtilityVehicle(), 1.0e-3)
    half = _largest(Segmenter(cam, rules_for_exposure(0.5)).segment(rgb), "vehicle")
    ref = _largest(Segmenter(cam, default_rules()).segment(rgb1), "vehicle")
    assert half is not None and ref is not None
    # the scaled rules see at half exposure what the reference rules see at the reference one
    assert half.area_px == pytest.approx(ref.area_px, rel=0.03)
    assert half.area_px == pytest.approx(truth, rel=0.06)


def test_camera_chain_segments_with_its_exposure():
    from sensors.trigger import HardwareTrigger, TriggerConfig
    from sim.chain import CameraChain

    cam = CameraModel.xcd_x710cr()
    for shutter in (0.5e-3, 1.0e-3):
        settings = CameraSettings(shutter_s=shutter)
        trig = HardwareTrigger(TriggerConfig(rate_hz=5.0), settings, np.random.default_rng(0))
        chain = CameraChain("uav1", cam, settings, trig, scene=None, known=[],
                            rng=np.random.default_rng(1))
        assert chain.segmenter.rules == rules_for_exposure(shutter / 1e-3)
