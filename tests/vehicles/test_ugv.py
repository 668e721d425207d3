"""Ground vehicle: bicycle model limits and pure-pursuit circling."""

import math

import numpy as np
import pytest

from vehicles.errors import VehicleValueError
from vehicles.frames import LocalFrame
from vehicles.mounts import CameraMount, Pinhole
from vehicles.paths import circle, racetrack_passes
from vehicles.ugv import UGV

FRAME = LocalFrame.from_degrees(-33.9, 151.2, 50.0)


@pytest.fixture(scope="module")
def run():
    u = UGV(FRAME, circle((0.0, 0.0), 20.0, "cw"), start=(-60.0, -10.0), heading=0.3, speed=4.0)
    states, steers, speeds = [], [], []
    for _ in range(int(150.0 / u.control_dt)):
        u.step()
        states.append(u.state)
        steers.append(u.steer)
        speeds.append(u.v)
    return u, states, np.array(steers), np.array(speeds)


def test_radius_rms_after_capture(run):
    _u, states, _s, _v = run
    t = np.array([s.t for s in states])
    d = np.array([math.hypot(*s.p_enu[:2]) for s in states])
    err = np.abs(d - 20.0)
    bad = np.nonzero(err > 0.5)[0]
    t_cap = t[bad[-1] + 1]
    assert t_cap < 60.0
    m = t > t_cap
    assert np.sqrt(np.mean(err[m] ** 2)) <= 0.2


def test_limits_hold(run):
    u, states, steers, speeds = run
    assert np.max(np.abs(steers)) <= u.max_steer + 1e-12
    dt = u.control_dt
    assert np.max(np.abs(np.diff(speeds))) <= u.max_accel * dt + 1e-9
    assert np.max(np.abs(np.diff(steers))) <= u.max_steer_rate * dt + 1e-9
    assert np.max(speeds) <= u.max_speed
    # clockwise seen from above: yaw rate positive, i.e. heading increasing
    assert states[-1].omega_body[2] > 0


def test_lateral_camera_keeps_centre_in_view(run):
    _u, states, _s, _v = run
    mount = CameraMount.lateral("right", math.radians(5.0), lever_arm_body=(0.0, 0.0, -1.8))
    cam = Pinhole.from_fov(math.radians(50.0))
    late = [s for s in states if s.t > 60.0]
    vis = [cam.project_enu(np.zeros((1, 3)), s, mount)[1][0] for s in late]
    assert np.mean(vis) == 1.0
    # camera height above the ground
    _r, c = mount.cam_to_enu(late[0])
    assert c[2] == pytest.approx(1.8)


def test_arc_legs():
    path = racetrack_passes((0.0, 0.0), 15.0, "ccw", math.pi, 30.0)
    start = path.legs[0].point_at(0.0)
    u = UGV(FRAME, path, start=start, heading=-math.pi / 2, speed=3.0)
    d = []
    for _ in range(int(120.0 / u.control_dt)):
        u.step()
        if path.index == 0 and u.t > 30.0:
            d.append(math.hypot(u.x, u.y))
    assert path.passes >= 1 and len(d) > 10
    assert np.sqrt(np.mean((np.array(d) - 15.0) ** 2)) < 0.5


def test_bad_ugv_inputs():
    p = circle((0, 0), 10.0)
    with pytest.raises(VehicleValueError, match="wheelbase"):
        UGV(FRAME, p, wheelbase=0.0)
    with pytest.raises(VehicleValueError, match="path"):
        UGV(FRAME, "circle")
    with pytest.raises(VehicleValueError, match="whole number"):
        UGV(FRAME, p, physics_hz=100.0, control_hz=30.0)
    u = UGV(FRAME, p)
    with pytest.raises(VehicleValueError, match="control_dt"):
        u.step(0.01)
