"""Candidate orbits: feasibility, cost, and predicted views against the planner's geometry."""

import math

import numpy as np
import pytest

from vehicles.aircraft import AircraftLimits
from vehicles.candidates import (
    lap_time,
    predict_lap,
    transit_time,
    uav_candidates,
    ugv_candidates,
)
from vehicles.errors import VehicleValueError
from vehicles.mounts import CameraMount, Pinhole

MOUNT = CameraMount.lateral("right", math.radians(10.0), (0.3, 0.0, 0.0))
CAM = Pinhole.from_fov(math.radians(22.4))
TARGETS = {"a": (0.0, 0.0), "b": (40.0, 10.0)}


def test_uav_candidates_cover_targets_radii_and_reject_the_wrong_sense():
    cands, rejected = uav_candidates(TARGETS, (-400.0, 0.0, 131.0), 30.0, MOUNT, CAM,
                                     radii=[60.0, 130.0, 250.0, 500.0], wind=(2.0, 1.0))
    # 60 m needs a bank above the 45 deg limit at 30 m/s: infeasible, as is every ccw orbit
    assert {(c.target, round(c.radius)) for c in cands} == {
        (t, r) for t in TARGETS for r in (130, 250, 500)}
    assert all(c.direction == "cw" for c in cands)
    assert sum("ccw" in r for r in rejected) == 2
    assert sum("R60" in r and "bank" in r for r in rejected) == 2
    # larger radius: lower bank, lower elevation (elevation ~ bank + depression)
    els = [c.elevation for c in cands if c.target == "a"]
    assert els == sorted(els, reverse=True)
    for c in cands:
        b = math.atan(30.0**2 / (9.80665 * c.radius))
        assert c.elevation == pytest.approx(b + MOUNT.depression, abs=1e-6)
        assert c.lap_s > 2 * math.pi * c.radius / 33.0  # at most ~ airspeed + wind
        assert c.lap_s == lap_time(30.0, c.radius, (2.0, 1.0), c.direction)  # shared per radius
        assert c.cost_s == pytest.approx(c.lap_s + c.transit_s)
    a130 = next(c for c in cands if c.target == "a" and round(c.radius) == 130)
    assert a130.transit_s == pytest.approx(max(270.0 / 30.0, 0.0), abs=1.0)


def test_transit_time_climb_or_distance():
    assert transit_time((0, 100, 100), (0, 0), 100.0, 100.0, 20.0, 2.0) == 0.0
    assert transit_time((300, 0, 100), (0, 0), 100.0, 100.0, 20.0, 2.0) == pytest.approx(10.0)
    assert transit_time((100, 0, 100), (0, 0), 100.0, 160.0, 20.0, 2.0) == pytest.approx(30.0)
    with pytest.raises(VehicleValueError, match="climb_rate"):
        transit_time((0, 0, 0), (0, 0), 1.0, 1.0, 1.0, 0.0)


def test_predicted_views_follow_the_planner_in_view_fraction():
    cands, _ = uav_candidates({"a": (0.0, 0.0)}, (0.0, 0.0, 100.0), 30.0, MOUNT, CAM,
                              radii=[130.0], wind=(3.0, -1.0), limits=AircraftLimits())
    c = cands[0]
    lap = predict_lap(c, [[0.0, 0.0, 0.0], [500.0, 0.0, 0.0]], MOUNT, CAM, rate_hz=10.0,
                      wind=(3.0, -1.0))
    assert lap.t.size == math.ceil(c.lap_s * 10.0)
    assert lap.visible[:, 0].mean() == pytest.approx(c.plan.fraction_in_view, abs=0.05)
    assert not lap.visible[:, 1].any()  # far outside the field of view
    # the camera flies the circle at the planned height (plus the lever arm)
    rng = np.hypot(lap.camera_enu[:, 0], lap.camera_enu[:, 1])
    np.testing.assert_allclose(rng, c.radius, atol=0.5)
    np.testing.assert_allclose(lap.camera_enu[:, 2], c.height, atol=0.5)
    el = np.arctan2(lap.camera_enu[:, 2], rng)
    assert np.all(np.abs(el - c.elevation) < math.radians(0.5))
    # sampled in the flown (clockwise) sense: the bearing increases
    b = np.unwrap(np.arctan2(lap.camera_enu[:, 0], lap.camera_enu[:, 1]))
    assert np.all(np.diff(b) > 0)


def test_ugv_circle_views_at_camera_height():
    mount = CameraMount.lateral("right", math.radians(2.0), (0.0, 0.0, -1.25))
    cam = Pinhole.from_fov(math.radians(42.0))
    cands, rejected = ugv_candidates({"a": (0.0, 0.0)}, (0.0, -15.0), 3.0, [2.0, 10.0, 20.0],
                                     1.25, "cw", {"a": 1.25})
    assert [c.radius for c in cands] == [10.0, 20.0] and len(rejected) == 1
    assert cands[0].elevation == 0.0 and cands[0].transit_s == pytest.approx(5.0 / 3.0)
    lap = predict_lap(cands[0], [[0.0, 0.0, 1.25]], mount, cam, rate_hz=5.0)
    assert lap.visible.all()
    np.testing.assert_allclose(lap.camera_enu[:, 2], 1.25)
    assert lap.t.size == math.ceil(2 * math.pi * 10.0 / 3.0 * 5.0)


def test_batched_rotations_match_the_scalar_ones():
    from vehicles.candidates import body_to_enu_matrices
    from vehicles.frames import body_to_enu_matrix

    rng = np.random.default_rng(0)
    a = rng.uniform(-3, 3, (20, 3))
    got = body_to_enu_matrices(a[:, 0], a[:, 1], a[:, 2])
    for k in range(20):
        np.testing.assert_allclose(got[k], body_to_enu_matrix(*a[k]), atol=1e-14)


def _reference_lap(candidate, pts, mount, camera, rate_hz, wind, start_bearing, ground_height,
                   duration):
    """One candidate's lap sampled on its own, every trigger's attitude computed directly
    (the per-candidate implementation :func:`predict_laps` replaced)."""
    from vehicles.candidates import LAP_SAMPLES, body_to_enu_matrices
    from vehicles.orbit import _lap

    lam = 1.0 if candidate.direction == "cw" else -1.0
    r = candidate.radius
    if candidate.vehicle == "uav":
        bearing, _chi, psi, vg, bank = _lap(candidate.speed, r, np.asarray(wind, float), lam,
                                            LAP_SAMPLES)
        pitch = candidate.plan.pitch if candidate.plan is not None else 0.0
        z = candidate.height
    else:
        bearing = np.linspace(0.0, 2 * math.pi, LAP_SAMPLES, endpoint=False)
        psi = bearing + lam * 0.5 * math.pi
        vg = np.full(LAP_SAMPLES, candidate.speed)
        bank = np.zeros(LAP_SAMPLES)
        pitch, z = 0.0, ground_height
    step = 2 * math.pi / LAP_SAMPLES
    order = np.mod(np.round((start_bearing + lam * step * np.arange(LAP_SAMPLES)) / step),
                   LAP_SAMPLES).astype(int)
    dt = r * step / vg[order]
    t_fine = np.concatenate([[0.0], np.cumsum(dt)[:-1]])
    lap_s = float(np.sum(dt))
    t = np.arange(0.0, lap_s if duration is None else duration, 1.0 / rate_hz)
    pick = order[np.minimum(np.searchsorted(t_fine, np.mod(t, lap_s), side="right") - 1,
                            LAP_SAMPLES - 1)]
    b2e = body_to_enu_matrices(bank[pick], np.full(pick.size, pitch), psi[pick])
    cx, cy = candidate.center
    cam = np.column_stack([cx + r * np.sin(bearing[pick]), cy + r * np.cos(bearing[pick]),
                           np.full(pick.size, z)]) + b2e @ mount.lever_arm_body
    rot = b2e @ mount.cam_to_body
    vis = np.array([[camera.project((p - c) @ R)[1][0] for p in pts]
                    for c, R in zip(cam, rot, strict=True)]).reshape(t.size, len(pts))
    return t, cam, vis


@pytest.mark.parametrize("duration", [None, 47.3])
def test_packed_laps_match_each_lap_predicted_alone(duration):
    """Candidates about several centres, radii and start bearings (shared orbit shapes), in
    wind: the packed prediction is each candidate's lap computed on its own."""
    from vehicles.candidates import predict_laps

    wind = (3.0, -1.0)
    cands, _ = uav_candidates(TARGETS, (-300.0, 50.0, 120.0), 30.0, MOUNT, CAM,
                              radii=[130.0, 180.0], wind=wind, limits=AircraftLimits())
    cands = cands + cands[:1]  # a repeated candidate with another start bearing
    pts = np.array([[0.0, 0.0, 0.0], [40.0, 10.0, 1.0], [500.0, 0.0, 0.0]])
    bearings = np.linspace(-3.0, 3.0, len(cands))
    got = predict_laps(cands, pts, MOUNT, CAM, 4.0, wind, bearings, duration=duration)
    assert got.counts.sum() == len(got.t) == len(got.camera_enu) == len(got.visible)
    for i, c in enumerate(cands):
        t, cam, vis = _reference_lap(c, pts, MOUNT, CAM, 4.0, wind, bearings[i], 0.0, duration)
        lap = got.lap(i)
        np.testing.assert_array_equal(lap.t, t)
        np.testing.assert_allclose(lap.camera_enu, cam, rtol=0, atol=1e-9)
        np.testing.assert_array_equal(lap.visible, vis)
        one = predict_lap(c, pts, MOUNT, CAM, 4.0, wind, start_bearing=bearings[i],
                          duration=duration)
        np.testing.assert_array_equal(one.camera_enu, lap.camera_enu)
    assert got.visible[:, 0].any() and got.visible[:, 1].any()
    # a UGV's circles, at the given ground height
    mount = CameraMount.lateral("right", math.radians(2.0), (0.0, 0.0, -1.25))
    cam = Pinhole.from_fov(math.radians(42.0))
    ugv, _ = ugv_candidates(TARGETS, (0.0, -15.0), 3.0, [10.0, 20.0], 1.25, "cw")
    got = predict_laps(ugv, pts, mount, cam, 2.0, start_bearings=[0.3] * len(ugv),
                       ground_height=2.0, duration=duration)
    for i, c in enumerate(ugv):
        t, cp, vis = _reference_lap(c, pts, mount, cam, 2.0, (0.0, 0.0), 0.3, 2.0, duration)
        np.testing.assert_allclose(got.lap(i).camera_enu, cp, rtol=0, atol=1e-9)
        np.testing.assert_array_equal(got.lap(i).visible, vis)
    none = predict_laps([], pts, mount, cam, 2.0)
    assert none.counts.size == 0 and none.visible.shape == (0, 3)
    with pytest.raises(VehicleValueError, match="start_bearings: expected 2"):
        predict_laps(ugv[:2], pts, mount, cam, 2.0, start_bearings=[0.0])
