"""One mission resolution: the orbit the check approves is the orbit that is flown."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from sim.cli import main
from sim.plan import check_scenario, plan_run
from sim.poses import dynamics_poses
from sim.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[2]
SHIPPED = sorted((ROOT / "scenarios").glob("*.toml"))
TWO_UAVS = ROOT / "scenarios" / "two_uavs_ugv.toml"


def _circular_uavs():
    out = []
    for path in SHIPPED:
        plan = plan_run(load_scenario(path))
        out += [(path, v.name) for v in plan.vehicles
                if v.kind == "uav" and v.mission.radius is not None]
    return out


CIRCULAR = _circular_uavs()


def fit_circle(xy: np.ndarray) -> tuple[np.ndarray, float]:
    """Least-squares circle (Kasa): centre (2,), radius."""
    a = np.column_stack([2 * xy, np.ones(len(xy))])
    b = (xy**2).sum(axis=1)
    sol, *_ = np.linalg.lstsq(a, b, rcond=None)
    c = sol[:2]
    return c, float(math.sqrt(sol[2] + c @ c))


def fly_one_lap_after_capture(plan, vp, max_s: float = 600.0):
    """Fly the UAV's dynamics alone (no rendering) until it has held the circle for 5 s, then
    one more lap; the track (n, 3) of that lap."""
    src = dynamics_poses(plan, vp, np.random.default_rng(0))
    leg = vp.mission.legs[0]
    c, r = np.asarray(leg.center), leg.radius
    hz = vp.control_hz
    held, lap, swept, prev = 0, [], 0.0, None
    for k in range(1, round(max_s * hz) + 1):
        s = src.step(k / hz)
        d = np.asarray(s.p_enu[:2]) - c
        if not lap:
            held = held + 1 if abs(np.hypot(*d) - r) < 0.05 * r else 0
            if held < 5 * hz:
                continue
        bearing = math.atan2(d[0], d[1])
        if prev is not None:
            swept += abs((bearing - prev + math.pi) % (2 * math.pi) - math.pi)
        prev = bearing
        lap.append(np.asarray(s.p_enu))
        if swept >= 2 * math.pi:
            return np.array(lap)
    pytest.fail(f"{vp.name}: no lap after capture within {max_s} s")


@pytest.mark.parametrize(("path", "vehicle"), CIRCULAR, ids=[f"{p.stem}-{v}" for p, v in CIRCULAR])
def test_flown_orbit_radius_matches_the_resolved_plan(path, vehicle):
    plan = check_scenario(load_scenario(path))
    vp = plan.vehicle(vehicle)
    track = fly_one_lap_after_capture(plan, vp)
    centre, radius = fit_circle(track[:, :2])
    m = vp.mission
    assert radius == pytest.approx(m.radius, rel=0.03), (
        f"{path.stem}/{vehicle}: flown radius {radius:.1f} m, planned {m.radius:.1f} m")
    np.testing.assert_allclose(centre, m.legs[0].center, atol=0.05 * m.radius)
    assert float(track[:, 2].mean()) == pytest.approx(m.altitude, abs=5.0)


def test_shipped_set_has_a_planned_uav():
    assert any(plan_run(load_scenario(p)).vehicle(v).mission.plan is not None
               for p, v in CIRCULAR)


def test_planned_mission_uses_the_aircraft_limits_pins_and_aim_height():
    """The bug of issue 9: the run re-planned with default limits and no pins."""
    plan = plan_run(load_scenario(TWO_UAVS))
    m = plan.vehicle("uav2").mission
    assert m.plan is not None
    # max_bank_deg = 40 pins the limit: the planner keeps a 5 deg margin below it
    assert math.degrees(m.plan.bank_band[1]) <= 40.0 - 5.0 + 1e-6
    assert m.radius == pytest.approx(m.plan.radius)
    assert m.altitude == pytest.approx(m.plan.height + m.aim_z)
    target = plan.field.by_id(plan.ids.objects["vehicle_1"])
    assert m.aim_z == pytest.approx(float(target.centre_enu[2]))
    assert m.legs[0].direction == "ccw"


def test_check_json_prints_the_resolved_missions_a_run_records(tmp_path, capsys):
    assert main(["schema", "--check", str(TWO_UAVS), "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    missions = report[str(TWO_UAVS)]["missions"]
    assert missions == json.loads(json.dumps(plan_run(load_scenario(TWO_UAVS)).missions()))
    assert missions["uav2"]["plan"]["radius"] == pytest.approx(missions["uav2"]["radius"])
    bad = tmp_path / "bad.toml"
    bad.write_text('[[vehicles]]\ntype = "uav"\nid = "u"\nmission = { speed = 24.0 }\n')
    assert main(["schema", "--check", str(bad), "--json"]) == 2
    out = json.loads(capsys.readouterr().out)[str(bad)]
    assert out["ok"] is False and "vehicles[0].mission" in out["problems"][0]
