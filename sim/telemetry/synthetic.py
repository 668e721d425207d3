"""An ArduPlane-style flight log written with pymavlink (tests, the benchmark, the README).

The message mix and rates of an ArduPlane seen by a ground station: the aircraft (system 1,
HEARTBEAT fixed wing, GLOBAL_POSITION_INT and ATTITUDE at 4 Hz, VFR_HUD and SYS_STATUS at
1 Hz, HOME_POSITION), a ground station heartbeat (system 255, MAVLink 1) at 1 Hz, some of the
aircraft's messages in MAVLink 1 as well, and BAD_DATA (random bytes without a timestamp)
every few seconds. The flight: on the ground, take-off to the north, a right turn, a transit
east, ``laps`` loiter circles to the right (ArduPlane's default), a transit, a half turn back and
a landing, then on the ground again. No camera messages and no LOCAL_POSITION_NED, like a real
ArduPlane stream at default rates.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sim.telemetry.dialect import MODE_AUTO, MODE_LOITER, mavlink, new_link
from vehicles.frames import LocalFrame

_G = 9.80665
#: ArduPlane MANUAL custom mode (on the ground).
MODE_MANUAL = 0


@dataclass(frozen=True)
class Flight:
    """Parameters of the synthetic flight (SI units; angles in degrees only for the home)."""

    home_lat_deg: float = -35.363262
    home_lon_deg: float = 149.165237
    home_alt_m: float = 584.0
    epoch_usec: int = 1_700_000_000_000_000
    ground_s: float = 60.0
    climb_s: float = 30.0
    transit_s: float = 25.0
    speed: float = 20.0
    altitude: float = 100.0
    radius: float = 80.0
    laps: float = 2.0
    rate_hz: float = 4.0
    noise_pos_m: float = 0.3
    noise_att_rad: float = math.radians(0.5)
    gcs_latency_s: float = 0.02
    bad_data_every_s: float = 7.0

    @property
    def loiter_centre(self) -> tuple[float, float]:
        """ENU (m) of the loiter centre relative to home (with the default legs)."""
        return _legs(self)[1]


def _legs(f: Flight):
    """Segments ``(duration, speed, turn rate (rad/s, + right), climb (m/s), mode)`` and the
    loiter centre."""
    w = f.speed / f.radius
    climb_s = f.climb_s
    legs = [
        (f.ground_s, 0.0, 0.0, 0.0, MODE_MANUAL),
        (5.0, f.speed, 0.0, 0.0, MODE_AUTO),
        (climb_s, f.speed, 0.0, f.altitude / climb_s, MODE_AUTO),
        (0.5 * math.pi / w, f.speed, w, 0.0, MODE_AUTO),
        (f.transit_s, f.speed, 0.0, 0.0, MODE_AUTO),
        (2 * math.pi * f.laps / w, f.speed, w, 0.0, MODE_LOITER),
        (10.0, f.speed, 0.0, 0.0, MODE_AUTO),
        (math.pi / w, f.speed, w, 0.0, MODE_AUTO),
        (f.altitude / 2.5, f.speed, 0.0, -2.5, MODE_AUTO),
        (6.0, 0.5 * f.speed, 0.0, 0.0, MODE_AUTO),
        (20.0, 0.0, 0.0, 0.0, MODE_MANUAL),
    ]
    # the loiter starts after take-off (north), a quarter right turn and the transit east
    y_turn = 5.0 * f.speed + climb_s * f.speed
    x0 = f.radius + f.transit_s * f.speed
    y0 = y_turn + f.radius
    return legs, (x0, y0 - f.radius)


def flight_states(f: Flight, dt: float = 0.01):
    """Kinematic flight at ``dt``: arrays t (n,), p_enu (n, 3) relative to home, v_enu (n, 3),
    euler (n, 3) (roll, pitch, yaw rad, NED), mode (n,)."""
    legs, _ = _legs(f)
    ts, ps, vs, es, ms = [], [], [], [], []
    t = 0.0
    p = np.zeros(3)
    yaw = 0.0
    for dur, speed, w, climb, mode in legs:
        n = max(1, round(dur / dt))
        for _ in range(n):
            vh = speed
            v = np.array([vh * math.sin(yaw), vh * math.cos(yaw), climb])
            roll = math.atan2(vh * w, _G)
            pitch = math.atan2(climb, max(vh, 1e-6)) if vh > 0 else 0.0
            ts.append(t)
            ps.append(p.copy())
            vs.append(v)
            es.append((roll, pitch, yaw))
            ms.append(mode)
            # exact arc over dt
            if w != 0.0:
                y1 = yaw + w * dt
                p = p + np.array([vh / w * (math.cos(yaw) - math.cos(y1)),
                                  vh / w * (math.sin(y1) - math.sin(yaw)), climb * dt])
                yaw = y1
            else:
                p = p + v * dt
            t += dt
    return (np.array(ts), np.array(ps), np.array(vs), np.array(es), np.array(ms))


@dataclass(frozen=True)
class SyntheticLog:
    """What :func:`write_arduplane_log` wrote: the flight, messages per type, garbage bytes."""

    flight: Flight
    messages: dict
    bad_bytes: int


def write_arduplane_log(path, flight: Flight | None = None, seed: int = 0) -> SyntheticLog:
    """Write the synthetic ArduPlane flight to ``path`` (a tlog)."""
    f = flight or Flight()
    rng = np.random.default_rng(seed)
    frame = LocalFrame.from_degrees(f.home_lat_deg, f.home_lon_deg, f.home_alt_m)
    t, p, v, e, mode = flight_states(f)
    ap = new_link(1, mavlink.MAV_COMP_ID_AUTOPILOT1)
    gcs = new_link(255, mavlink.MAV_COMP_ID_MISSIONPLANNER)
    boot0_ms = 12_345  # the autopilot was powered on before the log started
    out = bytearray()
    counts: dict[str, int] = {}
    bad = 0

    def put(link, msg, t_s, v1=False):
        ts = f.epoch_usec + round((t_s + f.gcs_latency_s
                                       + rng.uniform(0, 0.01)) * 1e6)
        out.extend(ts.to_bytes(8, "big"))
        out.extend(msg.pack(link, force_mavlink1=v1))
        link.seq = (link.seq + 1) % 256
        counts[msg.get_type()] = counts.get(msg.get_type(), 0) + 1

    step = round(0.01 * 1000)
    every = round(1000 / f.rate_hz) // step
    _lat, _lon, h = frame.enu_to_geodetic(p)
    next_bad = f.bad_data_every_s
    home = (round(f.home_lat_deg * 1e7), round(f.home_lon_deg * 1e7),
            round(f.home_alt_m * 1000))
    for i in range(len(t)):
        ti = float(t[i])
        boot = boot0_ms + round(ti * 1000)
        if i % (100) == 0:  # 1 Hz
            armed = mode[i] != MODE_MANUAL or 0 < i < len(t) - 2000
            base = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (
                mavlink.MAV_MODE_FLAG_SAFETY_ARMED if armed else 0)
            put(ap, ap.heartbeat_encode(mavlink.MAV_TYPE_FIXED_WING,
                                        mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA, base, int(mode[i]),
                                        mavlink.MAV_STATE_ACTIVE), ti)
            put(gcs, gcs.heartbeat_encode(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID,
                                          0, 0, 0), ti, v1=True)
            put(ap, ap.sys_status_encode(0, 0, 0, 500, 12600, 1000, 80, 0, 0, 0, 0, 0, 0), ti,
                v1=True)
            gs = float(np.hypot(v[i, 0], v[i, 1]))
            put(ap, ap.vfr_hud_encode(gs, gs, int(math.degrees(e[i, 2])) % 360, 50,
                                      float(h[i]), float(v[i, 2])), ti)
            if i % 1000 == 0:
                put(ap, ap.home_position_encode(*home, 0.0, 0.0, 0.0, [1.0, 0, 0, 0], 0.0, 0.0,
                                                0.0, 0), ti)
        if i % every == 0:
            dn = rng.normal(0.0, f.noise_pos_m, 3)
            la, lo, hh = frame.enu_to_geodetic(p[i] + dn)
            put(ap, ap.global_position_int_encode(
                boot, round(math.degrees(la) * 1e7), round(math.degrees(lo) * 1e7),
                round(hh * 1000), round((hh - f.home_alt_m) * 1000),
                round(v[i, 1] * 100), round(v[i, 0] * 100), round(-v[i, 2] * 100),
                round(math.degrees(e[i, 2]) * 100) % 36000), ti)
            de = rng.normal(0.0, f.noise_att_rad, 3)
            put(ap, ap.attitude_encode(boot, *(float(x) for x in e[i] + de), 0.0, 0.0,
                                       float(v[i, 0] * 0 + (f.speed / f.radius
                                                            if e[i, 0] > 0.05 else 0.0))), ti)
        if ti >= next_bad:
            junk = rng.integers(0, 256, int(rng.integers(3, 40)), dtype=np.uint8).tobytes()
            out.extend(junk)
            bad += len(junk)
            next_bad += f.bad_data_every_s
    from pathlib import Path

    Path(path).parent.mkdir(parents=True, exist_ok=True)
    Path(path).write_bytes(bytes(out))
    return SyntheticLog(f, counts, bad)
