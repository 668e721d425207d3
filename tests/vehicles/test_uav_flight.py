"""Closed-loop flights of the JSBSim delta_pusher UAV (one flight shared by several checks)."""

import math

import numpy as np
import pymap3d
import pytest

from vehicles.aircraft import CONFIGS
from vehicles.errors import VehicleValueError
from vehicles.frames import LocalFrame
from vehicles.guidance import PathGuidance, orbit_guidance
from vehicles.mounts import CameraMount, Pinhole
from vehicles.orbit import plan_orbit
from vehicles.paths import racetrack_passes
from vehicles.uav import UAV, Turbulence

V = 35.0
FRAME = LocalFrame.from_degrees(-33.9, 151.2, 50.0)
MOUNT = CameraMount.lateral("right", math.radians(15.0), lever_arm_body=(0.8, 0.0, 0.1))
CAMERA = Pinhole.from_fov(math.radians(50.0))
LIMITS = CONFIGS["delta_pusher"].limits
STALL_ALPHA = math.radians(15.0)  # CL peak of the model is at 16 deg


def _fly(plan, wind, turbulence):
    g = orbit_guidance((0.0, 0.0), plan.radius, plan.direction, plan.height, V)
    uav = UAV(
        FRAME,
        start=(-500.0, 0.0, plan.height),
        heading=0.0,
        guidance=g,
        wind_enu=wind,
        turbulence=turbulence,
    )
    lap = 2 * math.pi * plan.radius / V
    n = int((90.0 + 3 * lap) / uav.control_dt)
    states = []
    for _ in range(n):
        uav.step()
        states.append(uav.state)
    return uav, states


def _metrics(plan, states):
    t = np.array([s.t for s in states])
    p = np.array([s.p_enu for s in states])
    d = np.hypot(p[:, 0], p[:, 1])
    err = np.abs(d - plan.radius) / plan.radius
    # captured: from then on the radius error stays within 5 %
    bad = np.nonzero(err > 0.05)[0]
    t_capture = t[bad[-1] + 1] if len(bad) else t[0]
    m = t > 90.0
    vis = np.array([CAMERA.project_enu(np.zeros((1, 3)), s, MOUNT)[1][0] for s in states])
    elev = np.degrees(np.arctan2(p[:, 2], d))
    return dict(
        t_capture=t_capture,
        radius_rms=np.sqrt(np.mean((d[m] - plan.radius) ** 2)) / plan.radius,
        alt_rms=np.sqrt(np.mean((p[m, 2] - plan.height) ** 2)),
        bank=np.array([s.bank for s in states])[m],
        in_view=vis[m].mean(),
        elev=elev[m],
        nz=np.array([s.load_factor for s in states]),
        alpha=np.array([s.alpha for s in states]),
        airspeed=np.array([s.airspeed for s in states]),
    )


@pytest.fixture(scope="module")
def calm():
    plan = plan_orbit(V, MOUNT, CAMERA, LIMITS, bank=math.radians(35.0))
    uav, states = _fly(plan, (0.0, 0.0, 0.0), None)
    return plan, uav, states, _metrics(plan, states)


@pytest.fixture(scope="module")
def windy():
    wind = (5.0, 0.0, 0.0)
    plan = plan_orbit(
        V, MOUNT, CAMERA, LIMITS, wind=wind[:2], bank=math.radians(35.0), radius_tolerance=0.08
    )
    turb = Turbulence.light(np.random.default_rng(20261213))
    uav, states = _fly(plan, wind, turb)
    return plan, uav, states, _metrics(plan, states)


def test_trim_is_steady_and_in_envelope(calm):
    _plan, uav, _s, _m = calm
    tr = uav.trim_result
    assert abs(tr["airspeed"] - V) < 0.5 and abs(tr["q"]) < 1e-3
    assert 0.0 < tr["alpha"] < STALL_ALPHA and 0.05 < tr["throttle"] < 0.95
    assert abs(tr["elevator"]) < 0.5


def test_calm_capture_and_three_laps(calm):
    plan, _uav, _states, m = calm
    assert m["t_capture"] <= 90.0
    assert m["radius_rms"] <= 0.03
    assert m["alt_rms"] <= 2.0
    assert np.max(np.abs(np.degrees(m["bank"]) - math.degrees(plan.bank))) <= 3.0
    assert m["in_view"] >= 0.99


def test_calm_envelope(calm):
    _plan, _uav, _s, m = calm
    assert np.max(m["alpha"]) < STALL_ALPHA
    assert np.min(m["airspeed"]) > LIMITS.stall_margin * LIMITS.stall_speed
    assert np.max(m["nz"]) <= LIMITS.max_load_factor and np.min(m["nz"]) > 0.0


def test_planner_elevation_band_matches_flight(calm, windy):
    for plan, _u, _s, m in (calm, windy):
        lo, hi = np.degrees(plan.elevation_band)
        flo, fhi = np.percentile(m["elev"], [1, 99])
        assert abs(flo - lo) <= 3.0 and abs(fhi - hi) <= 3.0, (lo, hi, flo, fhi)


def test_wind_and_turbulence(windy):
    _plan, _uav, _states, m = windy
    assert m["radius_rms"] <= 0.08
    assert m["in_view"] >= 0.95
    assert np.max(m["alpha"]) < STALL_ALPHA
    assert np.max(m["nz"]) <= LIMITS.max_load_factor
    # the turbulence is really on: the bank wanders more than in calm air
    assert np.std(m["bank"]) > math.radians(0.5)
    # the wind is really on: ground speed swings by about twice the wind around the lap
    vg = np.array([s.ground_speed for s in _states if s.t > 90.0])
    assert 8.0 < vg.max() - vg.min() < 13.0
    assert np.mean(np.abs(m["airspeed"][-len(vg):] - V)) < 1.0


def test_wind_initial_condition_is_in_the_air_mass():
    uav = UAV(FRAME, start=(0.0, 0.0, 200.0), heading=0.0, wind_enu=(5.0, 0.0, 0.0))
    s = uav.state
    assert s.airspeed == pytest.approx(V, abs=0.3)
    assert s.v_enu[0] == pytest.approx(5.0, abs=0.3) and s.v_enu[1] == pytest.approx(V, abs=0.3)


@pytest.mark.parametrize(
    "start, heading",
    [((0.0, 0.0), 0.0), ((600.0, 0.0), math.pi / 2), ((0.0, 120.0), -math.pi / 2)],
)
def test_capture_from_any_start(start, heading):
    """From the centre, from outside flying away, and inside against the orbit sense."""
    plan = plan_orbit(V, MOUNT, CAMERA, LIMITS)
    g = orbit_guidance((0.0, 0.0), plan.radius, plan.direction, plan.height, V)
    uav = UAV(FRAME, start=(*start, plan.height), heading=heading, guidance=g)
    d = []
    for _ in range(int(120.0 / uav.control_dt)):
        uav.step()
        s = uav.state
        d.append((s.t, math.hypot(s.p_enu[0], s.p_enu[1])))
    d = np.array(d)
    late = d[d[:, 0] > 75.0, 1]
    assert np.max(np.abs(late - plan.radius)) < 0.03 * plan.radius


def test_state_is_consistent_with_pymap3d(calm):
    _plan, _uav, states, _m = calm
    for s in states[::500]:
        e, n, u = pymap3d.geodetic2enu(
            math.degrees(s.lat), math.degrees(s.lon), s.alt, -33.9, 151.2, 50.0
        )
        assert np.max(np.abs(np.array([e, n, u]) - s.p_enu)) < 1e-3
        assert np.allclose(s.body_to_enu @ s.body_to_enu.T, np.eye(3), atol=1e-9)
        # velocity along the body forward axis roughly (no large sideslip)
        fwd = s.body_to_enu @ [1.0, 0.0, 0.0]
        assert fwd @ s.v_enu / np.linalg.norm(s.v_enu) > 0.95
    assert states[-1].t > 90.0 and states[0].t == pytest.approx(1 / 40)


def test_open_loop_stability_across_envelope():
    """From trim, controls frozen: the airframe alone stays near level (stable modes)."""
    for v in (26.0, 35.0, 45.0):
        uav = UAV(FRAME, start=(0.0, 0.0, 200.0), airspeed=v)
        assert abs(uav.trim_result["airspeed"] - v) < 0.6
        st = []
        for _ in range(int(15.0 / uav.physics_dt)):
            uav.fdm.run()
        st = uav.state
        # the lightly damped phugoid may oscillate but must not diverge
        assert abs(st.airspeed - v) < 0.1 * v, v
        assert abs(math.degrees(st.euler[1] - uav.trim_result["theta"])) < 10.0, v
        assert abs(math.degrees(st.bank)) < 5.0, v
        assert np.max(np.abs(st.omega_body)) < 0.1, v


def test_banked_passes_racetrack():
    path = racetrack_passes((0.0, 0.0), 180.0, "cw", math.pi, 400.0)
    plan = plan_orbit(V, MOUNT, CAMERA, LIMITS, radius=180.0)
    g = PathGuidance(path, plan.height, V)
    start = path.legs[0].point_at(0.0)
    uav = UAV(FRAME, start=(start[0] - 50, start[1], plan.height), heading=math.pi / 2, guidance=g)
    seen, t_seen = [], []
    for _ in range(int(300.0 / uav.control_dt)):
        uav.step()
        s = uav.state
        seen.append(CAMERA.project_enu(np.zeros((1, 3)), s, MOUNT)[1][0])
        t_seen.append(s.t)
    seen = np.array(seen)
    passes = np.sum(np.diff(seen.astype(int)) == 1)
    assert path.passes >= 2 and passes >= 2  # several separate passes past the target
    assert 0.15 < seen.mean() < 0.6


def test_c172p_by_name_holds_level():
    uav = UAV(FRAME, start=(0.0, 0.0, 500.0), aircraft="c172p", airspeed=50.0)
    uav.step(20.0)
    s = uav.state
    assert abs(s.airspeed - 50.0) < 3.0 and abs(s.p_enu[2] - 500.0) < 15.0
    assert abs(math.degrees(s.bank)) < 5.0


def test_turbulence_is_seeded():
    def run(seed):
        u = UAV(FRAME, start=(0.0, 0.0, 200.0), turbulence=Turbulence("milspec", 7.7, 1, seed))
        u.step(5.0)
        return u.state.p_enu

    assert np.array_equal(run(5), run(5))
    assert not np.array_equal(run(5), run(6))


def test_bad_uav_inputs():
    with pytest.raises(VehicleValueError, match="did you mean.*'c172p'"):
        UAV(FRAME, aircraft="c172")
    with pytest.raises(VehicleValueError, match="physics_hz must be >= 120"):
        UAV(FRAME, physics_hz=60.0)
    with pytest.raises(VehicleValueError, match="whole number"):
        UAV(FRAME, physics_hz=120.0, control_hz=50.0)
    with pytest.raises(VehicleValueError, match="start"):
        UAV(FRAME, start=(0.0, 0.0))
    with pytest.raises(VehicleValueError, match="wind_enu"):
        UAV(FRAME, wind_enu=(1.0, math.nan, 0.0))
    with pytest.raises(VehicleValueError, match="kind"):
        Turbulence("gusty")
    uav = UAV(FRAME)
    with pytest.raises(VehicleValueError, match="control_dt"):
        uav.step(1.0 / 120.0)
    with pytest.raises(VehicleValueError, match="physics_dt"):
        uav.step(0.001)


def test_autopilot_state_persists_and_envelope_protection():
    uav = UAV(FRAME, start=(0.0, 0.0, 200.0))
    ap = uav.autopilot
    pids = (ap.roll, ap.pitch, ap.alt, ap.speed)
    uav.step(2.0)
    assert (ap.roll, ap.pitch, ap.alt, ap.speed) == pids  # same objects, not rebuilt
    assert ap.speed.integral == pytest.approx(uav.trim_result["throttle"], abs=0.1)
    # commanded far below the protection speed: the bank stays limited, the aircraft does
    # not stall and keeps flying
    g = orbit_guidance((0.0, 0.0), 60.0, "cw", 200.0, 18.0)  # 18 m/s is below stall
    uav.set_guidance(g)
    alphas, banks, speeds = [], [], []
    for _ in range(int(45.0 / uav.control_dt)):
        uav.step()
        s = uav.state
        alphas.append(s.alpha)
        banks.append(abs(s.bank))
        speeds.append(s.airspeed)
    assert max(alphas) < math.radians(16.0)  # below the CL peak
    assert min(speeds) > LIMITS.stall_speed
    assert max(banks) < LIMITS.max_bank + math.radians(3.0)
    # settled at the minimum commanded speed 1.15 x 1.1 x Vs = 25.3 m/s, where 60 m would need
    # 47 deg but the protection allows acos((1.1 Vs / V)^2) = 41 deg
    assert np.mean(speeds[-40:]) == pytest.approx(1.15 * 1.1 * LIMITS.stall_speed, abs=0.5)
    lim = math.acos((1.1 * LIMITS.stall_speed / np.mean(speeds[-40:])) ** 2)
    assert max(banks[-40:]) < lim + math.radians(1.0)
