"""Per-leg altitude and speed, cycles, open leg starts and the final leg of a path.

The flight tests fly the JSBSim UAV (about 1 s of CPU for 300 s of flight) and the UGV; each
leg's value differs from the defaults, so guidance that ignored them would fail.
"""

from __future__ import annotations

import dataclasses
import itertools
import math

import numpy as np
import pytest

from vehicles import UAV, UGV, LocalFrame
from vehicles.errors import VehicleValueError
from vehicles.guidance import PathGuidance
from vehicles.paths import ArcLeg, LegPath, StraightLeg, racetrack_passes

FRAME = LocalFrame.from_degrees(-34.7, 150.0, 600.0)


# ------------------------------------------------------------------------- path bookkeeping


def test_cycles_then_final_leg():
    square = [StraightLeg(None, (0.0, 100.0)), StraightLeg(None, (100.0, 100.0)),
              StraightLeg(None, (100.0, 0.0)), StraightLeg(None, (0.0, 0.0))]
    loiter = ArcLeg((500.0, 0.0), 50.0)
    lp = LegPath(square, cycles=2, final=loiter)
    corners = [(0.0, 101.0), (101.0, 100.0), (100.0, -1.0), (-1.0, 0.0)]
    lp.update(0.0, 1.0)
    for cycle in range(2):
        for k, p in enumerate(corners):
            assert not lp.done
            lp.update(*p)
            assert lp.passes == cycle + (k == 3)
    assert lp.done and lp.passes == 2
    *_, leg = lp.update(-1.0, 0.0)
    assert leg is loiter
    assert lp.next_leg() is None
    # without final the last leg is held; loop=False is one cycle
    lp = LegPath(square[:1], loop=False)
    lp.update(0.0, 0.0)
    *_, leg = lp.update(0.0, 150.0)
    assert lp.done and leg.end == (0.0, 100.0)


def test_open_straight_starts_where_the_vehicle_begins_it():
    lp = LegPath([StraightLeg(None, (0.0, 100.0))])
    s, xt, crs, leg = lp.update(30.0, 0.0)
    assert leg.start == (30.0, 0.0) and s == 0.0 and xt == 0.0
    assert crs == pytest.approx(math.atan2(-30.0, 100.0))


def test_open_arc_starts_where_the_vehicle_joins_the_circle():
    lp = LegPath([ArcLeg((0.0, 0.0), 100.0, "cw", None, math.pi)], loop=False)
    # far outside: not joined, progress 0 whatever the bearing
    assert lp.update(0.0, 300.0, course=math.pi / 2)[0] == 0.0
    assert lp.update(300.0, 0.0, course=math.pi)[0] == 0.0
    # on the circle but flying across it: not joined
    assert lp.update(100.0, 0.0, course=math.pi / 2)[0] == 0.0
    # on the circle at bearing 90 deg flying along it (south, clockwise): joined there
    s, *_ , leg = lp.update(100.0, 0.0, course=math.pi)
    assert s == 0.0 and leg.start_bearing == pytest.approx(math.pi / 2)
    # 90 deg further (bearing 180) is half the sweep flown
    s, *_ = lp.update(0.0, -100.0, course=-math.pi / 2)
    assert s == pytest.approx(100.0 * math.pi / 2)
    assert not lp.done
    lp.update(-100.0, 0.0, course=0.0)  # bearing 270: the sweep of 180 deg is flown
    assert lp.done


def test_upcoming_legs_follow_cycles_and_final():
    a, b, f = StraightLeg((0, 0), (0, 1)), StraightLeg((0, 1), (1, 1)), ArcLeg((9, 9), 5.0)
    lp = LegPath([a, b], cycles=2, final=f)
    up = list(lp.upcoming())
    assert up == [b, a, b, f]
    assert lp.next_leg() is b
    endless = LegPath([a, b])
    it = endless.upcoming()
    assert [next(it) for _ in range(5)] == [b, a, b, a, b]


def test_bad_cycles_and_legs():
    leg = StraightLeg((0, 0), (0, 1))
    for bad in (0, 1.5, True):
        with pytest.raises(VehicleValueError, match="cycles"):
            LegPath([leg], cycles=bad)
    with pytest.raises(VehicleValueError, match="cycles"):
        LegPath([leg], loop=False, cycles=2)
    with pytest.raises(VehicleValueError, match="final"):
        LegPath([leg], final="loiter")
    with pytest.raises(VehicleValueError, match="altitude"):
        ArcLeg((0, 0), 10.0, altitude=math.nan)
    with pytest.raises(VehicleValueError, match="speed"):
        StraightLeg(None, (0, 1), speed=-1.0)


# ------------------------------------------------------------------------- commanded profile


def test_straight_before_an_arc_ramps_to_the_arc_values_by_its_end():
    straight = StraightLeg((0.0, -1000.0), (0.0, 0.0), altitude=100.0, speed=30.0)
    arc = ArcLeg((100.0, 0.0), 100.0, "cw", None, math.pi, altitude=160.0, speed=25.0)
    g = PathGuidance(LegPath([straight, arc]), 131.0, 28.0, climb_rate=2.0, accel=0.4)
    assert not g.constant
    # climbing 60 m while slowing by 5 m/s: 60 m at 2 m/s (30 s) is the longer of the two, so
    # both ramp together over the last 30 s = 900 m at 30 m/s
    for left in (1000.0, 900.0, 450.0, 375.0, 150.0, 0.0):
        h, v = g.profile(1000.0 - left, straight)
        f = min(1.0, left / 30.0 / 30.0)
        assert h == pytest.approx(160.0 - 60.0 * f)
        assert v == pytest.approx(25.0 + 5.0 * f)
    assert g.profile(50.0, arc) == (160.0, 25.0)


def test_commands_are_rate_limited_and_constant_without_leg_values():
    plain = PathGuidance(LegPath([StraightLeg((0, 0), (0, 500)), ArcLeg((0, 600), 100.0)]),
                         120.0, 30.0)
    assert plain.constant
    assert plain.commands(0.0, 10.0, 30.0, 0.0, 0.0, 0.025)[1:] == (120.0, 30.0, 0.0)
    # two arcs: the change is made at the start of the second, at the climb rate
    a1 = ArcLeg((0.0, 0.0), 100.0, "cw", 0.0, math.pi / 2, altitude=100.0, speed=30.0)
    a2 = ArcLeg((0.0, 0.0), 100.0, "cw", math.pi / 2, math.pi / 2, altitude=120.0, speed=34.0)
    g = PathGuidance(LegPath([a1, a2], loop=False), 131.0, 28.0, climb_rate=2.0, accel=0.4)
    _b, h, v, climb = g.commands(0.0, 100.0, 0.0, 30.0, math.pi / 2, 0.5)
    assert (h, v, climb) == (100.0, 30.0, 0.0)
    out = [g.commands(100.0, -1.7, -0.5, -30.0, math.pi, 0.5)[1:] for _ in range(40)]
    hs, vs, climbs = np.array(out).T  # at bearing 90 deg + 1 deg: on the second arc
    # climbing 20 m and speeding up 4 m/s at once share the climb's specific-energy rate:
    # T = (g 20 + 34 x 4) / (g x 2) s (longer than 20 / 2 and 4 / 0.4)
    g0 = 9.80665
    t_ramp = (g0 * 20.0 + 34.0 * 4.0) / (g0 * 2.0)
    f = np.minimum(1.0, 0.5 * np.arange(1, 41) / t_ramp)
    np.testing.assert_allclose(hs, 100.0 + 20.0 * f)
    np.testing.assert_allclose(vs, 30.0 + 4.0 * f)
    np.testing.assert_allclose(climbs, np.diff(np.r_[100.0, hs]) / 0.5, atol=1e-9)
    assert climbs[0] == pytest.approx(20.0 / t_ramp) and climbs[-1] == 0.0


# ------------------------------------------------------------------------- flight


def _record(vehicle, path: LegPath, steps: int) -> np.ndarray:
    """(steps, 8): t, leg index, passes, done, ENU position (3), airspeed, each control step."""
    rows = []
    for _ in range(steps):
        vehicle.step()
        s = vehicle.state
        rows.append((s.t, path.index, path.passes, path.done, *s.p_enu, s.airspeed))
    return np.array(rows, dtype=float)


@pytest.fixture(scope="module")
def racetrack_flight():
    """Two cycles of banked passes: the viewing arc low and slow, the far side high and fast,
    then the loiter circle."""
    rt = racetrack_passes((0.0, 0.0), 150.0, "cw", math.pi, 900.0)
    values = [(120.0, 28.0), (150.0, 34.0), (150.0, 34.0), (120.0, 28.0)]
    legs = [dataclasses.replace(leg, altitude=a, speed=v)
            for leg, (a, v) in zip(rt.legs, values, strict=True)]
    loiter = ArcLeg((-400.0, 0.0), 150.0, "cw", altitude=135.0, speed=30.0)
    path = LegPath(legs, cycles=2, final=loiter)
    g = PathGuidance(path, 131.0, 30.0)  # defaults differ from every leg's values
    x0, y0 = legs[0].point_at(0.0)
    uav = UAV(FRAME, start=(x0 - 1.0, y0, 120.0), heading=math.pi / 2, guidance=g,
              airspeed=28.0)
    return _record(uav, path, 300 * 40), values, loiter


def _segments(a):
    key = a[:, 1] + 10 * a[:, 2] + 100 * a[:, 3]
    cut = np.r_[0, np.flatnonzero(np.diff(key)) + 1, len(a)]
    return [a[i0:i1] for i0, i1 in itertools.pairwise(cut)]


def test_arcs_are_flown_at_their_altitude_and_speed(racetrack_flight):
    a, values, _ = racetrack_flight
    segs = _segments(a)
    legs = [(int(r[0, 1]), int(r[0, 2])) for r in segs if not r[0, 3]]
    assert legs == [(i, p) for p in range(2) for i in range(4)]  # 2 cycles of 4 legs
    for r in segs[4:8]:  # the second cycle: every leg entered from the one before
        i = int(r[0, 1])
        if i not in (0, 2):
            continue  # straights carry the transitions
        alt, spd = values[i]
        inner = r[len(r) // 5:]  # the first fifth: settling after the turn-in
        assert np.abs(inner[:, 6] - alt).max() < 3.0, (i, inner[:, 6].min(), inner[:, 6].max())
        assert np.abs(np.median(inner[:, 6]) - alt) < 1.5
        # the speed loop sags by about 1 m/s into the 47 deg banked far turn at 34 m/s
        assert np.abs(np.median(inner[:, 7]) - spd) < 1.5, (i, np.median(inner[:, 7]))


def test_straights_reach_their_own_values(racetrack_flight):
    a, values, _ = racetrack_flight
    seg = _segments(a)[5]  # second cycle, leg 1: the climb-out to 150 m at 34 m/s
    assert int(seg[0, 1]) == 1
    assert seg[:, 6].max() == pytest.approx(values[1][0], abs=4.0)
    assert seg[:, 7].max() == pytest.approx(values[1][1], abs=2.5)
    assert seg[0, 6] < 125.0  # it started from the viewing arc's altitude


def test_after_the_last_cycle_it_loiters_on_the_final_circle(racetrack_flight):
    a, _, loiter = racetrack_flight
    done = a[a[:, 3] == 1]
    assert len(done) > 0
    late = done[done[:, 0] > done[0, 0] + 60.0]
    d = np.hypot(late[:, 4] - loiter.center[0], late[:, 5] - loiter.center[1])
    assert np.abs(d - loiter.radius).max() < 0.03 * loiter.radius
    assert np.abs(late[:, 6] - loiter.altitude).max() < 2.0
    assert np.abs(np.median(late[:, 7]) - loiter.speed) < 0.5


def test_ugv_drives_each_leg_at_its_speed_and_stops_after_its_cycles():
    legs = [StraightLeg(None, (0.0, 60.0), speed=2.0),
            ArcLeg((20.0, 60.0), 20.0, "cw", None, math.pi, speed=5.0),
            StraightLeg(None, (40.0, 0.0), speed=3.0),
            ArcLeg((20.0, 0.0), 20.0, "cw", None, math.pi, speed=5.0)]
    path = LegPath(legs, cycles=2)
    ugv = UGV(FRAME, path, start=(0.0, 0.0), heading=0.0, speed=4.0, physics_hz=100,
              control_hz=20)
    a = _record(ugv, path, 200 * 20)
    segs = _segments(a)
    assert [(int(r[0, 1]), int(r[0, 2])) for r in segs if not r[0, 3]] == [
        (i, p) for p in range(2) for i in range(4)]
    for r in segs[:8]:
        want = legs[int(r[0, 1])].speed
        late = r[len(r) // 2:]
        assert np.median(late[:, 7]) == pytest.approx(want, abs=0.05)
    stop = a[a[:, 3] == 1]
    assert stop[-1, 7] == 0.0
    assert np.ptp(stop[-20:, 4:6], axis=0).max() < 1e-9  # parked


def test_an_arc_may_sweep_more_than_one_turn():
    lp = LegPath([ArcLeg((0.0, 0.0), 100.0, "cw", 0.0, 2.5 * 2 * math.pi)], loop=False)
    for k in range(1, 5 * 36 + 1):  # 5 half-turns in 5 deg steps
        b = math.radians(5.0 * k)
        s, *_ = lp.update(100.0 * math.sin(b), 100.0 * math.cos(b))
        assert lp.done == (k >= 5 * 36) or s == pytest.approx(100.0 * b)
    assert lp.done


def test_ugv_start_speed():
    path = LegPath([StraightLeg(None, (0.0, 500.0))])
    moving = UGV(FRAME, path, start=(0.0, 0.0), heading=0.0, speed=3.0, start_speed=3.0)
    assert moving.state.airspeed == 3.0 and moving.state.v_enu[1] == pytest.approx(3.0)
    moving.step(1.0)
    assert moving.state.p_enu[1] == pytest.approx(3.0, abs=1e-9)  # 1 s at 3 m/s
    still = UGV(FRAME, LegPath([StraightLeg(None, (0.0, 500.0))]), start=(0.0, 0.0), speed=3.0)
    still.step(1.0)
    # from rest at 1.5 m/s^2, speed updated before each 0.01 s step: 1.5 dt^2 n (n + 1) / 2
    assert still.state.p_enu[1] == pytest.approx(1.5 * 0.01**2 * 100 * 101 / 2)
    with pytest.raises(VehicleValueError, match="start_speed"):
        UGV(FRAME, path, speed=3.0, max_speed=5.0, start_speed=6.0)
