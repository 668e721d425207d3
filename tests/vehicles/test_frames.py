"""Geodesy and attitude conversions against independent references (pymap3d, scipy)."""

import math

import numpy as np
import pymap3d
import pytest
from scipy.spatial.transform import Rotation

from vehicles.errors import VehicleValueError
from vehicles.frames import (
    LocalFrame,
    body_to_enu_matrix,
    ecef_to_geodetic,
    euler_to_quaternion_enu,
    geodetic_to_ecef,
    matrix_to_quaternion,
    quaternion_to_matrix,
)


@pytest.fixture(scope="module")
def points():
    rng = np.random.default_rng(4)
    lat0, lon0, h0 = -33.9, 151.2, 50.0
    # within 30 km and 3 km up of the origin, plus a few far points
    e = np.concatenate([rng.uniform(-3e4, 3e4, 40), [2e5, -5e5]])
    n = np.concatenate([rng.uniform(-3e4, 3e4, 40), [-3e5, 4e5]])
    u = np.concatenate([rng.uniform(-100, 3e3, 40), [1e4, 500.0]])
    return (lat0, lon0, h0), np.column_stack([e, n, u])


def test_enu_to_geodetic_matches_pymap3d_to_1mm(points):
    (lat0, lon0, h0), p = points
    fr = LocalFrame.from_degrees(lat0, lon0, h0)
    lat, lon, h = fr.enu_to_geodetic(p)
    rlat, rlon, rh = pymap3d.enu2geodetic(p[:, 0], p[:, 1], p[:, 2], lat0, lon0, h0)
    # back to metres: 1 mm on the ground is ~1.6e-10 rad
    assert np.max(np.abs(np.degrees(lat) - rlat)) * 111e3 < 1e-3
    assert np.max(np.abs(np.degrees(lon) - rlon)) * 111e3 < 1e-3
    assert np.max(np.abs(h - rh)) < 1e-3


def test_geodetic_to_enu_matches_pymap3d_to_1mm(points):
    (lat0, lon0, h0), p = points
    lat, lon, h = pymap3d.enu2geodetic(p[:, 0], p[:, 1], p[:, 2], lat0, lon0, h0)
    fr = LocalFrame.from_degrees(lat0, lon0, h0)
    ours = fr.geodetic_to_enu(np.radians(lat), np.radians(lon), h)
    ref = np.column_stack(pymap3d.geodetic2enu(lat, lon, h, lat0, lon0, h0))
    assert np.max(np.abs(ours - ref)) < 1e-3
    for i in range(0, len(p), 7):
        s = fr.geodetic_to_enu_scalar(math.radians(lat[i]), math.radians(lon[i]), float(h[i]))
        assert np.max(np.abs(np.array(s) - ref[i])) < 1e-3


def test_ecef_round_trip_and_pymap3d():
    lat = np.radians([-89.9, -45.0, 0.0, 12.3, 60.0, 89.9])
    lon = np.radians([-179.0, 10.0, 0.0, 151.2, -70.0, 45.0])
    h = np.array([0.0, 1000.0, -50.0, 3e4, 5.0, 1e5])
    p = geodetic_to_ecef(lat, lon, h)
    ref = np.column_stack(pymap3d.geodetic2ecef(np.degrees(lat), np.degrees(lon), h))
    assert np.max(np.abs(p - ref)) < 1e-3
    la, lo, hh = ecef_to_geodetic(p)
    assert np.max(np.abs(la - lat)) < 1e-12 and np.max(np.abs(hh - h)) < 1e-3
    assert np.max(np.abs(np.sin(lo - lon))) < 1e-12


def test_body_to_enu_matches_scipy_and_quaternion_round_trip():
    rng = np.random.default_rng(7)
    ned_to_enu = np.array([[0, 1, 0], [1, 0, 0], [0, 0, -1.0]])
    for _ in range(20):
        roll, pitch, yaw = rng.uniform(-1.4, 1.4), rng.uniform(-1.4, 1.4), rng.uniform(-3, 3)
        r = body_to_enu_matrix(roll, pitch, yaw)
        ref = ned_to_enu @ Rotation.from_euler("ZYX", [yaw, pitch, roll]).as_matrix()
        assert np.allclose(r, ref, atol=1e-12)
        q = matrix_to_quaternion(r)
        assert np.allclose(quaternion_to_matrix(q), r, atol=1e-12)
        assert np.allclose(euler_to_quaternion_enu(roll, pitch, yaw), q, atol=1e-12)
        assert q[0] >= 0 and abs(np.linalg.norm(q) - 1) < 1e-12


def test_frames_conventions():
    # level, heading north: body x (forward) is ENU north, body y (right) is east, z down
    r = body_to_enu_matrix(0.0, 0.0, 0.0)
    assert np.allclose(r @ [1, 0, 0], [0, 1, 0]) and np.allclose(r @ [0, 1, 0], [1, 0, 0])
    assert np.allclose(r @ [0, 0, 1], [0, 0, -1])
    # heading east, right wing down 30 deg: the right wing points south-east-down
    r = body_to_enu_matrix(math.radians(30), 0.0, math.pi / 2)
    assert np.allclose(r @ [0, 1, 0], [0, -math.cos(math.radians(30)), -0.5])


def test_bad_inputs():
    with pytest.raises(VehicleValueError, match="lat0"):
        LocalFrame(100.0, 0.0)
    with pytest.raises(VehicleValueError, match="finite"):
        LocalFrame(0.1, math.nan)
    fr = LocalFrame.from_degrees(0, 0, 0)
    with pytest.raises(VehicleValueError, match=r"p_enu must have shape"):
        fr.enu_to_geodetic(np.zeros((4, 2)))
    with pytest.raises(VehicleValueError, match="p_ecef"):
        ecef_to_geodetic([1.0, 2.0])
