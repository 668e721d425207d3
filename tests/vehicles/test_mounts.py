"""Camera mounts and the pinhole projection (reference: OpenCV)."""

import math

import cv2
import numpy as np
import pytest

from vehicles.errors import VehicleValueError
from vehicles.frames import body_to_enu_matrix, matrix_to_quaternion
from vehicles.mounts import CameraMount, Pinhole
from vehicles.state import VehicleState


def _state(roll=0.0, pitch=0.0, yaw=0.0, p=(0.0, 0.0, 100.0)):
    r = body_to_enu_matrix(roll, pitch, yaw)
    return VehicleState(
        0.0,
        0.0,
        0.0,
        0.0,
        p,
        (0, 0, 0),
        matrix_to_quaternion(r),
        (roll, pitch, yaw),
        (0, 0, 0),
        30.0,
        roll,
        1.0,
    )


@pytest.mark.parametrize("side", ["right", "left"])
def test_lateral_axis_geometry(side):
    d = math.radians(20)
    m = CameraMount.lateral(side, d)
    assert np.allclose(m.cam_to_body @ m.cam_to_body.T, np.eye(3))
    assert abs(np.linalg.det(m.cam_to_body) - 1) < 1e-12
    axis = m.cam_to_body @ [0, 0, 1]
    sgn = 1 if side == "right" else -1
    assert np.allclose(axis, [0, sgn * math.cos(d), math.sin(d)])
    # image y (down) has a positive body-down component: image is upright in level flight
    assert (m.cam_to_body @ [0, 1, 0])[2] > 0.9
    # heading north, level: right camera looks east and down by the depression
    rc, _ = m.cam_to_enu(_state())
    a = rc @ [0, 0, 1]
    assert np.allclose(a, [sgn * math.cos(d), 0, -math.sin(d)])
    assert m.orbit_direction == ("cw" if side == "right" else "ccw")


def test_point_on_axis_projects_to_centre_and_bank_adds_to_depression():
    cam = Pinhole.from_fov(math.radians(50))
    m = CameraMount.lateral("right", math.radians(15), lever_arm_body=(0.8, 0.0, 0.1))
    st = _state(roll=math.radians(35))
    rc, c = m.cam_to_enu(st)
    target = c + 250.0 * (rc @ [0, 0, 1])
    uv, ok = cam.project_enu(target[None], st, m)
    assert ok[0] and np.allclose(uv[0], [cam.cx, cam.cy], atol=1e-6)
    # with pitch 0 the axis depression is bank + depression (50 deg)
    a = rc @ [0, 0, 1]
    assert abs(math.degrees(math.asin(-a[2])) - 50.0) < 1e-9


def test_pinhole_matches_opencv():
    rng = np.random.default_rng(3)
    cam = Pinhole(900.0, 910.0, 500.0, 390.0)
    p = np.column_stack([rng.uniform(-5, 5, 30), rng.uniform(-5, 5, 30), rng.uniform(2, 50, 30)])
    uv, _ = cam.project(p)
    k = np.array([[cam.fx, 0, cam.cx], [0, cam.fy, cam.cy], [0, 0, 1]])
    ref, _ = cv2.projectPoints(p, np.zeros(3), np.zeros(3), k, np.zeros(5))
    assert np.allclose(uv, ref[:, 0, :], atol=1e-6)
    _, ok = cam.project([[0, 0, -1.0], [0, 0, 1.0], [10, 0, 1.0]])
    assert ok.tolist() == [False, True, False]


def test_bad_mounts_and_cameras():
    with pytest.raises(VehicleValueError, match="side"):
        CameraMount.lateral("up")
    with pytest.raises(VehicleValueError, match="depression"):
        CameraMount.lateral("right", 2.0)
    with pytest.raises(VehicleValueError, match="cam_to_body"):
        CameraMount(np.zeros(3), np.diag([1.0, 1.0, 2.0]))
    with pytest.raises(VehicleValueError, match="proper rotation"):
        CameraMount(np.zeros(3), np.diag([1.0, 1.0, -1.0]))
    with pytest.raises(VehicleValueError, match="lever_arm_body"):
        CameraMount(np.zeros(2), np.eye(3))
    with pytest.raises(VehicleValueError, match="hfov"):
        Pinhole.from_fov(4.0)
    with pytest.raises(VehicleValueError, match="fx"):
        Pinhole(-1.0, 1.0, 0, 0)
