"""A scenario's per-leg altitude / speed, ``cycles`` and ``laps`` are resolved and flown.

Each test resolves a small scenario with :func:`sim.plan.check_scenario` and flies the
resolved mission with the vehicle dynamics alone (:func:`sim.poses.dynamics_poses`, JSBSim UAV
about 900x real time), then checks the flight against the file's values, which differ from
the defaults (a setting that was ignored fails).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from sim.plan import check_scenario
from sim.poses import dynamics_poses
from sim.scenario import validate_scenario

SITE = [15.0, 5.0]


def _scenario(vehicle: dict, **top) -> dict:
    return {"name": "legs", "duration": 600.0, "world": {"size": [2000.0, 2000.0]},
            "vehicles": [vehicle], **top}


def _fly(data: dict, seconds: float):
    plan = check_scenario(validate_scenario(data))
    vp = plan.vehicles[0]
    src = dynamics_poses(plan, vp, np.random.default_rng(0))
    path = src.vehicle.path if vp.kind == "ugv" else src.vehicle.guidance.path
    hz = vp.control_hz
    rows = []
    for k in range(1, round(seconds * hz) + 1):
        s = src.step(k / hz)
        rows.append((s.t, path.index, path.passes, path.done, *s.p_enu, s.airspeed))
    return vp.mission, np.array(rows, dtype=float)


def _swept(xy: np.ndarray, centre) -> float:
    """Angle (rad) swept about ``centre`` by the track ``xy`` (n, 2)."""
    b = np.unwrap(np.arctan2(xy[:, 0] - centre[0], xy[:, 1] - centre[1]))
    return float(abs(b[-1] - b[0]))


def test_arcs_legs_fly_their_altitude_and_speed_for_the_cycles_then_loiter():
    uav = {"type": "uav", "id": "uav1",
           "start": {"position": [-400.0, -130.0, 131.0], "heading_deg": 90.0},
           "mission": {"kind": "arcs", "altitude": 131.0, "speed": 32.0, "cycles": 2, "legs": [
               {"kind": "arc", "center": SITE, "radius": 130.0, "sweep_deg": 150.0,
                "altitude": 120.0, "speed": 29.0},
               {"kind": "straight", "to": [600.0, 600.0], "altitude": 160.0, "speed": 33.0},
               {"kind": "straight", "to": [-500.0, 600.0]}]}}
    m, a = _fly(_scenario(uav), 420.0)
    assert [(leg.altitude, leg.speed) for leg in m.legs] == [(120.0, 29.0), (160.0, 33.0),
                                                              (131.0, 32.0)]
    assert m.cycles == 2 and m.final is not None
    assert m.final.center == (-400.0, -130.0) and m.final.radius == 130.0
    arcs = [a[(a[:, 1] == 0) & (a[:, 2] == p) & (a[:, 3] == 0)] for p in range(3)]
    assert len(arcs[2]) == 0 and a[-1, 3] == 1  # two cycles, then done
    for arc in arcs[:2]:
        on = arc[np.abs(np.hypot(arc[:, 4] - SITE[0], arc[:, 5] - SITE[1]) - 130.0) < 13.0]
        assert _swept(on[:, 4:6], SITE) == pytest.approx(math.radians(150.0), abs=0.05)
        inner = on[len(on) // 5:]
        assert np.abs(inner[:, 6] - 120.0).max() < 3.0
        # the autopilot's speed loop sags about 1 m/s below the command in a banked arc
        assert np.median(inner[:, 7]) == pytest.approx(29.0, abs=1.2)
    climb = a[(a[:, 1] == 1) & (a[:, 2] == 1)]
    assert climb[:, 6].max() == pytest.approx(160.0, abs=4.0)
    assert np.median(climb[len(climb) // 2:, 7]) == pytest.approx(33.0, abs=1.0)
    late = a[a[:, 3] == 1]
    late = late[late[:, 0] > late[0, 0] + 60.0]
    d = np.hypot(late[:, 4] + 400.0, late[:, 5] + 130.0)
    assert np.abs(d - 130.0).max() < 6.0  # loitering over the start point


def test_orbit_laps_then_return_to_the_start_and_loiter():
    uav = {"type": "uav", "id": "uav1",
           "start": {"position": [-400.0, 0.0, 131.0], "heading_deg": 90.0},
           "mission": {"center": SITE, "radius": 130.0, "altitude": 131.0, "laps": 1.5}}
    m, a = _fly(_scenario(uav), 200.0)
    assert m.cycles == 1 and m.final.center == (-400.0, 0.0)
    on = a[a[:, 3] == 0]
    joined = on[np.abs(np.hypot(on[:, 4] - SITE[0], on[:, 5] - SITE[1]) - 130.0) < 13.0]
    # 1.5 laps from where it joined (the joining run-in is a fraction of a lap more)
    assert _swept(joined[:, 4:6], SITE) == pytest.approx(3 * math.pi, abs=0.4)
    late = a[a[:, 3] == 1]
    late = late[late[:, 0] > late[0, 0] + 45.0]
    assert len(late) > 0
    d = np.hypot(late[:, 4] + 400.0, late[:, 5])
    assert np.abs(d - 130.0).max() < 6.0


def test_ugv_laps_and_leg_speeds():
    ugv = {"type": "ugv", "id": "ugv1", "start": {"position": [0.0, -15.0]},
           "mission": {"kind": "circle", "radius": 15.0, "speed": 3.0, "laps": 2.0}}
    _m, a = _fly(_scenario(ugv), 90.0)
    moving = a[a[:, 3] == 0]
    assert _swept(moving[:, 4:6], (0.0, 0.0)) == pytest.approx(4 * math.pi, abs=0.3)
    assert a[-1, 7] == 0.0  # stopped after its laps
    ugv["mission"] = {"kind": "arcs", "speed": 3.0, "legs": [
        {"kind": "straight", "to": [0.0, 40.0], "speed": 6.0},
        {"kind": "straight", "to": [0.0, -15.0], "speed": 2.0}]}
    _m, a = _fly(_scenario(ugv), 60.0)
    for leg, want in ((0, 6.0), (1, 2.0)):
        r = a[(a[:, 1] == leg) & (a[:, 2] == 0)]
        assert np.median(r[len(r) // 2:, 7]) == pytest.approx(want, abs=0.05)


def test_ugv_leg_speed_above_max_speed_is_refused():
    ugv = {"type": "ugv", "id": "ugv1", "max_speed": 5.0, "mission": {
        "kind": "arcs", "legs": [{"kind": "straight", "to": [0.0, 40.0], "speed": 6.0}]}}
    with pytest.raises(Exception, match=r"vehicles\[0\]\.mission\.legs\[0\]\.speed = 6"):
        validate_scenario(_scenario(ugv))


def test_ugv_start_speed_is_flown_and_bounded_by_max_speed():
    ugv = {"type": "ugv", "id": "ugv1", "start": {"position": [0.0, -15.0], "speed": 3.0},
           "mission": {"kind": "circle", "radius": 15.0, "speed": 3.0}}
    plan = check_scenario(validate_scenario(_scenario(ugv)))
    src = dynamics_poses(plan, plan.vehicles[0], np.random.default_rng(0))
    assert src.state.airspeed == 3.0
    ugv["start"]["speed"], ugv["max_speed"] = 6.0, 5.0
    with pytest.raises(Exception, match=r"vehicles\[0\]\.start\.speed = 6"):
        validate_scenario(_scenario(ugv))


def test_ugv_arcs_mission_altitude_is_refused():
    ugv = {"type": "ugv", "id": "ugv1", "mission": {
        "kind": "arcs", "altitude": 50.0, "legs": [{"kind": "straight", "to": [0.0, 40.0]}]}}
    with pytest.raises(Exception, match=r"vehicles\[0\]\.mission\.altitude = 50\.0: .*ground"):
        validate_scenario(_scenario(ugv))
