"""Orbit planner against closed forms, and the plan-orbit CLI."""

import json
import math

import numpy as np
import pytest

from sim.cli import main
from vehicles.aircraft import AircraftLimits
from vehicles.errors import InfeasibleOrbitError, VehicleValueError
from vehicles.mounts import CameraMount, Pinhole
from vehicles.orbit import plan_orbit

G = 9.80665
MOUNT = CameraMount.lateral("right", math.radians(15.0))
CAM = Pinhole.from_fov(math.radians(50.0))


def test_matched_orbit_closed_form():
    p = plan_orbit(35.0, MOUNT, CAM, bank=math.radians(35.0))
    r = 35.0**2 / (G * math.tan(math.radians(35.0)))
    assert p.radius == pytest.approx(r, rel=1e-12)
    # at zero pitch the line of sight depression is bank + camera depression
    assert p.height == pytest.approx(r * math.tan(math.radians(50.0)), rel=1e-9)
    assert math.degrees(p.elevation) == pytest.approx(50.0)
    assert p.direction == "cw" and p.bank > 0
    assert p.object_px == pytest.approx(CAM.fx / math.hypot(p.radius, p.height))
    assert p.fraction_in_view == 1.0
    assert p.load_factor == pytest.approx(1 / math.cos(math.radians(35.0)))


def test_radius_and_height_modes_agree():
    p1 = plan_orbit(30.0, MOUNT, CAM, radius=200.0)
    assert math.tan(abs(p1.bank)) == pytest.approx(30.0**2 / (G * 200.0))
    p2 = plan_orbit(30.0, MOUNT, CAM, height=p1.height)
    assert p2.height == pytest.approx(p1.height, rel=1e-6)
    # h(R) is not monotonic; any returned orbit must satisfy both equations
    b = math.atan(30.0**2 / (G * p2.radius))
    assert math.atan2(p2.height, p2.radius) == pytest.approx(b + MOUNT.depression, abs=1e-6)


def test_left_mount_flies_counter_clockwise():
    p = plan_orbit(35.0, CameraMount.lateral("left", math.radians(15.0)), CAM)
    assert p.direction == "ccw" and p.bank < 0


def test_default_is_smallest_feasible_radius():
    lim = AircraftLimits(max_bank=math.radians(40.0))
    p = plan_orbit(35.0, MOUNT, CAM, lim)
    # the default 5 deg margin below max bank is left for the guidance
    assert math.degrees(abs(p.bank)) == pytest.approx(35.0, abs=1e-3)
    assert math.degrees(abs(p.bank)) <= 35.0 + 1e-6
    p0 = plan_orbit(35.0, MOUNT, CAM, lim, bank_margin=0.0)
    assert math.degrees(abs(p0.bank)) == pytest.approx(40.0, abs=1e-3)
    # in wind the largest bank of the lap obeys the margin
    pw = plan_orbit(35.0, MOUNT, CAM, lim, wind=(5.0, 0.0))
    assert math.degrees(pw.bank_band[1]) <= 35.0 + 1e-6
    assert math.degrees(pw.bank_band[1]) == pytest.approx(35.0, abs=0.05)


def test_wind_band_and_fov():
    p = plan_orbit(35.0, MOUNT, CAM, wind=(5.0, 0.0), bank=math.radians(30.0))
    g0, g1 = p.ground_speed_band
    assert g0 == pytest.approx(30.0, abs=0.05) and g1 == pytest.approx(40.0, abs=0.05)
    assert p.bank_band[0] < math.radians(30.0) < p.bank_band[1]
    # a very narrow field of view loses the target over part of the lap in wind
    narrow = Pinhole.from_fov(math.radians(12.0))
    q = plan_orbit(35.0, MOUNT, narrow, wind=(5.0, 0.0), bank=math.radians(30.0))
    assert 0.0 < q.fraction_in_view < 1.0
    wide = Pinhole.from_fov(math.radians(20.0))
    assert (
        plan_orbit(35.0, MOUNT, wide, wind=(5.0, 0.0), bank=math.radians(30.0)).fraction_in_view
        == 1.0
    )


def test_infeasible_requests_say_why():
    with pytest.raises(InfeasibleOrbitError, match=r"bank 52 deg exceeds max 45 deg at 35 m/s"):
        plan_orbit(35.0, MOUNT, CAM, bank=math.radians(52.0))
    with pytest.raises(InfeasibleOrbitError, match="stall"):
        plan_orbit(22.0, MOUNT, CAM)
    with pytest.raises(InfeasibleOrbitError, match="load factor"):
        plan_orbit(
            35.0,
            MOUNT,
            CAM,
            AircraftLimits(max_bank=math.radians(60), max_load_factor=1.2),
            bank=math.radians(45.0),
        )
    with pytest.raises(InfeasibleOrbitError, match="exceeds max altitude"):
        plan_orbit(35.0, MOUNT, CAM, AircraftLimits(max_alt=100.0), radius=200.0)
    with pytest.raises(InfeasibleOrbitError, match="wind"):
        plan_orbit(35.0, MOUNT, CAM, wind=(30.0, 0.0))
    with pytest.raises(VehicleValueError, match="at most one"):
        plan_orbit(35.0, MOUNT, CAM, radius=100.0, bank=0.5)
    with pytest.raises(VehicleValueError, match="airspeed"):
        plan_orbit(-1.0, MOUNT, CAM)
    with pytest.raises(VehicleValueError, match="wind"):
        plan_orbit(35.0, MOUNT, CAM, wind=(1.0, 2.0, 3.0, 4.0))


def test_cli_json_and_error(capsys):
    assert main(["plan-orbit", "--airspeed", "35", "--bank", "35", "--json"]) == 0
    d = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert d["radius"] == pytest.approx(35.0**2 / (G * math.tan(math.radians(35.0))))
    assert d["elevation_deg"] == pytest.approx(50.0)
    assert np.isfinite(d["object_px"]) and 0.0 <= d["fraction_in_view"] <= 1.0
    assert main(["plan-orbit", "--bank", "52"]) == 2
    assert "bank 52 deg exceeds max 45 deg at 35 m/s" in capsys.readouterr().err
    assert main(["plan-orbit", "--wind-speed", "5", "--wind-from", "90"]) == 0
    assert "ground speed 30.0..40.0" in capsys.readouterr().out
