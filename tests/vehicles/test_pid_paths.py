"""PID anti-windup and path geometry."""

import math

import numpy as np
import pytest

from vehicles.errors import VehicleValueError
from vehicles.paths import ArcLeg, LegPath, StraightLeg, circle, racetrack_passes
from vehicles.pid import PID


def test_pid_first_order_plant_tracks_and_integrator_does_not_wind_up():
    pid = PID(2.0, 1.0, 0.0, -1.0, 1.0, i_limit=1.0)
    x, dt = 0.0, 0.01
    # unreachable set point: the output saturates and the integral must stay bounded
    for _ in range(5000):
        u = pid.update(10.0 - x, dt)
        x += dt * (-x + u)
    assert u == 1.0 and pid.integral <= 1.0
    # reachable set point: with the integrator it settles with no steady error
    for _ in range(3000):
        u = pid.update(0.5 - x, dt)
        x += dt * (-x + u)
    assert abs(x - 0.5) < 1e-3
    # closed-form check: x -> setpoint for plant x' = -x + u, so u -> 0.5
    assert abs(u - 0.5) < 1e-2


def test_pid_bad_limits():
    with pytest.raises(VehicleValueError, match="out_min"):
        PID(1.0, out_min=1.0, out_max=0.0)


def test_arc_projection_and_cross_track_sign():
    arc = ArcLeg((0.0, 0.0), 100.0, "cw")
    _s, xt, crs, k = arc.project(0.0, 110.0)  # north of centre, outside
    assert abs(xt + 10.0) < 1e-9  # outside a cw circle is left of travel
    assert crs == pytest.approx(math.pi / 2)  # heading east at the north point of a cw circle
    assert k == pytest.approx(0.01)
    arc2 = ArcLeg((0.0, 0.0), 100.0, "ccw")
    _, xt2, crs2, _ = arc2.project(0.0, 110.0)
    assert abs(xt2 - 10.0) < 1e-9 and abs(math.cos(crs2 + math.pi / 2) - 1) < 1e-9


def test_racetrack_is_closed_and_tangent():
    lp = racetrack_passes((0.0, 0.0), 150.0, "cw", math.pi, 300.0)
    legs = lp.legs
    ends = [legs[0].end_point(), legs[1].end, legs[2].end_point(), legs[3].end]
    starts = [legs[1].start, legs[2].point_at(0.0), legs[3].start, legs[0].point_at(0.0)]
    for a, b in zip(ends, starts, strict=True):
        assert math.dist(a, b) < 1e-6
    assert lp.legs[3].length == pytest.approx(300.0)


def test_legpath_advances_and_loops():
    lp = LegPath([StraightLeg((0, 0), (0, 100)), StraightLeg((0, 100), (100, 100))])
    lp.update(0.0, 50.0)
    assert lp.index == 0
    lp.update(0.0, 101.0)
    assert lp.index == 1
    lp.update(101.0, 100.0)
    assert lp.index == 0 and lp.passes == 1
    p = circle((0, 0), 50, "ccw").lookahead(0.0, 50 * math.pi / 2)
    assert np.allclose(p, (-50.0, 0.0), atol=1e-9)


def test_bad_paths():
    with pytest.raises(VehicleValueError, match="direction"):
        ArcLeg((0, 0), 10.0, "left")
    with pytest.raises(VehicleValueError, match="radius"):
        ArcLeg((0, 0), -1.0)
    with pytest.raises(VehicleValueError, match="coincide"):
        StraightLeg((1, 1), (1, 1))
    with pytest.raises(VehicleValueError, match=r"legs\[1\]"):
        LegPath([StraightLeg((0, 0), (0, 1)), "arc"])
    with pytest.raises(VehicleValueError, match="arc_sweep"):
        racetrack_passes((0, 0), 100.0, arc_sweep=4.0)
