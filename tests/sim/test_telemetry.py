"""MAVLink telemetry: encoder conventions and rates, the tlog writer and robust reader, live
sending, trajectories, circling fit, anchoring and the automatic mount (no renderer)."""

import math
import socket
from pathlib import Path

import numpy as np
import pymap3d
import pytest
from pymavlink import mavutil
from scipy.spatial.transform import Rotation

from sim.telemetry.anchor import auto_mount, parse_anchor, place
from sim.telemetry.circling import fit_circle
from sim.telemetry.dialect import COMP_CAMERA, mavlink, new_link
from sim.telemetry.encode import TelemetryRates, VehicleInfo, VehicleTelemetry
from sim.telemetry.errors import TelemetryError, TelemetryLogError
from sim.telemetry.live import LiveSender, is_loopback, parse_connection
from sim.telemetry.synthetic import Flight, write_arduplane_log
from sim.telemetry.tlog import TlogWriter, read_tlog
from sim.telemetry.trajectory import extract_track, list_systems
from vehicles.frames import LocalFrame, euler_to_quaternion_enu
from vehicles.mounts import CameraMount
from vehicles.state import VehicleState

FRAME = LocalFrame.from_degrees(-34.70, 150.0, 600.0)
EPOCH = 1_142_384_400_000_000


def _state(t, p=(10.0, -130.0, 131.0), v=(30.0, 0.0, 0.5), euler=(0.3, 0.05, 1.2),
           omega=(0.01, -0.02, 0.2)):
    lat, lon, h = FRAME.enu_to_geodetic(np.asarray(p, dtype=float))
    return VehicleState(t=t, lat=float(lat), lon=float(lon), alt=float(h), p_enu=p, v_enu=v,
                        q_body_to_enu=euler_to_quaternion_enu(*euler), euler=euler,
                        omega_body=omega, airspeed=30.0, bank=euler[0], load_factor=1.0)


def _encoder(rates=None, kind="uav", system=3):
    mount = CameraMount.lateral("right", math.radians(30))
    info = VehicleInfo("uav1", system, kind, mount.cam_to_body, mount.lever_arm_body, 12.0,
                       (3.0, -4.0, 0.0))
    return VehicleTelemetry(info, FRAME, EPOCH, rates)


def _write(path, records):
    w = TlogWriter(path)
    w.write(records)
    w.close()
    return path


# ---------------------------------------------------------------- encoder
def test_messages_follow_mavlink_conventions_against_independent_references(tmp_path):
    enc = _encoder()
    s = _state(0.0)
    log = read_tlog(_write(tmp_path / "a.tlog", enc.state(s)))
    msgs = {m.get_type(): m for _, m in log.records}
    assert {m.get_srcSystem() for _, m in log.records} == {3}
    hb = [m for _, m in log.records if m.get_type() == "HEARTBEAT"]
    assert {(m.get_srcComponent(), m.type) for m in hb} == {
        (1, mavlink.MAV_TYPE_FIXED_WING), (COMP_CAMERA, mavlink.MAV_TYPE_CAMERA)}
    assert mavutil.mode_string_v10(next(m for m in hb if m.get_srcComponent() == 1)) == "AUTO"
    # geodetic position against pymap3d
    lat, lon, h = pymap3d.enu2geodetic(10.0, -130.0, 131.0, -34.70, 150.0, 600.0)
    g = msgs["GLOBAL_POSITION_INT"]
    assert g.lat == round(lat * 1e7) and g.lon == round(lon * 1e7)
    assert g.alt == round(h * 1000) and g.relative_alt == round((h - 600.0) * 1000)
    assert (g.vx, g.vy, g.vz) == (0, 3000, -50)  # NED cm/s of ENU (30, 0, 0.5)
    # local NED and the body->NED quaternion / Euler angles against scipy
    lp = msgs["LOCAL_POSITION_NED"]
    assert (lp.x, lp.y, lp.z) == pytest.approx((-130.0, 10.0, -131.0), abs=1e-4)
    ref = Rotation.from_euler("ZYX", [1.2, 0.05, 0.3])
    q = msgs["ATTITUDE_QUATERNION"]
    got = Rotation.from_quat([q.q1, q.q2, q.q3, q.q4], scalar_first=True)
    assert (got.inv() * ref).magnitude() < 1e-6
    a = msgs["ATTITUDE"]
    assert (a.roll, a.pitch, a.yaw) == pytest.approx((0.3, 0.05, 1.2), abs=1e-6)
    assert msgs["SYSTEM_TIME"].time_unix_usec == EPOCH
    # WIND: the direction the wind comes from; air moving to (3, -4) comes from the north-west
    w = msgs["WIND"]
    assert w.speed == pytest.approx(5.0) and w.direction == pytest.approx(
        math.degrees(math.atan2(-3.0, 4.0)) % 360, abs=1e-4)
    assert msgs["GPS_GLOBAL_ORIGIN"].latitude == -347000000


def test_rates_are_honoured_and_counted():
    enc = _encoder(TelemetryRates(heartbeat_hz=0.5, attitude_hz=4.0, position_hz=2.0,
                                  local_hz=10.0))
    for k in range(0, 401):  # 10 s at 40 Hz
        enc.state(_state(k / 40))
    c = enc.counts
    assert c["HEARTBEAT"] == 2 * 6 and c["SYSTEM_TIME"] == 6  # t = 0, 2, ..., 10
    assert c["ATTITUDE"] == 41 and c["GLOBAL_POSITION_INT"] == 21 and c["WIND"] == 21
    assert c["LOCAL_POSITION_NED"] == 101 and c["DEBUG_FLOAT_ARRAY"] == 101
    default = _encoder()
    for k in range(0, 401):
        default.state(_state(k / 40))
    assert default.counts["ATTITUDE"] == 101 and default.counts["GLOBAL_POSITION_INT"] == 51
    assert default.counts["LOCAL_POSITION_NED"] == 401 and default.counts["HEARTBEAT"] == 22


@pytest.mark.parametrize("bad", [0.0, -1.0, math.inf, math.nan, 2000.0, True])
def test_bad_rates_are_refused(bad):
    with pytest.raises(TelemetryError, match="attitude_hz"):
        TelemetryRates(attitude_hz=bad)


def test_ground_vehicle_has_no_wind_and_is_a_rover(tmp_path):
    enc = _encoder(kind="ugv")
    log = read_tlog(_write(tmp_path / "g.tlog", enc.state(_state(0.0))))
    types = log.counts()
    assert "WIND" not in types
    assert list_systems(log)[3].kind == "ugv"


def test_camera_messages_flag_dropped_pulses(tmp_path):
    enc = _encoder()
    recs = enc.state(_state(0.0))
    pose = np.eye(4)
    pose[:3, 3] = (1.0, 2.0, 100.0)
    recs += enc.frame_taken(0.1, 0, 0, 0.05, pose)
    recs += enc.pulse_dropped(0.2, 1, 0.15)
    recs += enc.frame_taken(0.3, 1, 2, 0.25, pose)
    log = read_tlog(_write(tmp_path / "c.tlog", recs))
    trig = [m for _, m in log.records if m.get_type() == "CAMERA_TRIGGER"]
    fb = [m for _, m in log.records if m.get_type() == "CAMERA_FEEDBACK"]
    assert [m.seq for m in trig] == [0, 1, 2]
    assert [m.time_usec - EPOCH for m in trig] == [50_000, 150_000, 250_000]
    assert [m.flags for m in fb] == [mavlink.CAMERA_FEEDBACK_PHOTO,
                                     mavlink.CAMERA_FEEDBACK_BADEXPOSURE,
                                     mavlink.CAMERA_FEEDBACK_PHOTO]
    assert [m.img_idx for m in fb] == [0, 1, 1] and fb[-1].completed_captures == 2
    assert {m.get_srcComponent() for m in trig + fb} == {COMP_CAMERA}
    tr = extract_track(log, 3)
    assert [(k, img, f) for _, k, img, f in tr.camera] == [(0, 0, 0), (1, 1, 2), (2, 1, 0)]


# ---------------------------------------------------------------- tlog
def _flight_log(tmp_path, seconds=20.0, **kw):
    enc = _encoder(**kw)
    recs = []
    for k in range(int(seconds * 40) + 1):
        t = k / 40
        recs += enc.state(_state(t, p=(30.0 * t, -130.0, 131.0), v=(30.0, 0.0, 0.0)))
    return _write(tmp_path / "f.tlog", recs), enc


def test_pymavlink_reads_our_tlog_with_the_same_counts(tmp_path):
    path, enc = _flight_log(tmp_path, 5.0)
    conn = mavutil.mavlink_connection(str(path))
    counts = {}
    while (m := conn.recv_match()) is not None:
        assert m.get_type() != "BAD_DATA"
        counts[m.get_type()] = counts.get(m.get_type(), 0) + 1
    assert counts == enc.counts
    assert read_tlog(path).counts() == enc.counts


def test_writer_flushes_so_an_interrupted_run_leaves_a_readable_log(tmp_path):
    enc = _encoder()
    w = TlogWriter(tmp_path / "live.tlog")
    w.write(enc.state(_state(0.0)))
    w.write(enc.state(_state(0.1)))
    # not closed: what is on disk already parses, to the last whole message
    log = read_tlog(tmp_path / "live.tlog")
    assert sum(log.counts().values()) == w.records and not log.skipped
    w.close()
    data = (tmp_path / "live.tlog").read_bytes()
    (tmp_path / "cut.tlog").write_bytes(data[:-5])
    cut = read_tlog(tmp_path / "cut.tlog")
    assert sum(cut.counts().values()) == w.records - 1 and cut.skipped["truncated end"] == 1


def test_reader_skips_garbage_bad_crc_unknown_and_reads_mavlink1(tmp_path):
    a = new_link(7, 1)
    hb = a.heartbeat_encode(1, 3, 0, 0, 4)
    v1 = a.heartbeat_encode(1, 3, 0, 0, 4).pack(a, force_mavlink1=True)
    good = hb.pack(a)
    bad = bytearray(a.attitude_encode(0, 0.1, 0.2, 0.3, 0, 0, 0).pack(a))
    bad[-1] ^= 0xFF  # CRC
    unknown = bytearray(good)
    unknown[7:10] = (60000).to_bytes(3, "little")  # a message id nobody knows
    ts = (1).to_bytes(8, "big")
    junk = b"\x00garbage!!\x07"
    data = (ts + good + junk + ts + v1 + ts + bytes(bad) + ts + good
            + ts + bytes(unknown) + ts + good)
    (tmp_path / "x.tlog").write_bytes(data)
    log = read_tlog(tmp_path / "x.tlog")
    assert log.counts()["HEARTBEAT"] == 4
    assert [m.get_header().mlen for _, m in log.records][1] == 9  # the MAVLink 1 frame
    assert log.skipped["bad CRC"] == 1 and log.skipped["unknown message id"] == 1
    assert log.skipped["garbage bytes"] == len(junk) + 8 + len(bad)
    # garbage holding a frame marker where a record's would be: nothing good is lost
    (tmp_path / "y.tlog").write_bytes(ts + good + b"\x00garbage\xfd\x01" + ts + v1 + ts + good)
    assert read_tlog(tmp_path / "y.tlog").counts()["HEARTBEAT"] == 3


def test_missing_file_is_one_clear_error(tmp_path):
    with pytest.raises(TelemetryLogError, match="nope.tlog: cannot read"):
        read_tlog(tmp_path / "nope.tlog")


@pytest.mark.slow
def test_fuzzed_logs_raise_nothing_but_the_documented_error(tmp_path):
    # the start of an ArduPlane-style log (about 200 messages): 1000 damaged copies
    w = write_arduplane_log(tmp_path / "ap.tlog", Flight(ground_s=1.0, climb_s=2.0,
                                                        transit_s=1.0, laps=0.05, radius=40.0,
                                                        altitude=20.0, bad_data_every_s=2.0),
                            seed=1)
    assert w.messages
    # and a log of our own (local positions, residual arrays, camera messages)
    enc = _encoder()
    pose = np.eye(4)
    own = []
    for k in range(41):
        own += enc.state(_state(k / 40, p=(30.0 * k / 40, -130.0, 131.0), v=(30.0, 0.0, 0.0)))
        if k % 4 == 0:
            own += (enc.frame_taken(k / 40, k // 4, k // 4, k / 40, pose) if k % 8
                    else enc.pulse_dropped(k / 40, k // 4, k / 40))
    bases = [(tmp_path / "ap.tlog").read_bytes()[:6000],
             _write(tmp_path / "own.tlog", own).read_bytes()[:6000]]
    rng = np.random.default_rng(1234)
    p = tmp_path / "fuzz.tlog"
    outcomes = {"ok": 0, "error": 0}
    for case in range(1000):
        buf = bytearray(bases[case % 2])
        kind = (case // 2) % 4
        if kind == 0:  # byte flips
            for i in rng.integers(0, len(buf), int(rng.integers(1, 200))):
                buf[i] = int(rng.integers(0, 256))
        elif kind == 1:  # a cut
            buf = buf[:int(rng.integers(0, len(buf)))]
        elif kind == 2:  # a slice removed
            i = int(rng.integers(0, len(buf)))
            del buf[i:i + int(rng.integers(1, 5000))]
        else:  # random bytes inserted
            i = int(rng.integers(0, len(buf)))
            buf[i:i] = rng.integers(0, 256, int(rng.integers(1, 300)), dtype=np.uint8).tobytes()
        p.write_bytes(bytes(buf))
        log = read_tlog(p)
        try:
            for s, info in list_systems(log).items():
                if info.kind is not None:
                    tr = extract_track(log, s)
                    assert np.all(np.diff(tr.t_pos) > 0)
                    assert np.all(np.isfinite(tr.lat)) and np.all(np.isfinite(tr.q_b2n))
                    placed = place(tr, FRAME, (0.0, 0.0), int(tr.t_pos[0]) // 10**6 * 10**6)
                    st = placed.trajectory.state_at(1.0)
                    assert np.all(np.isfinite(st.p_enu)) and np.all(np.isfinite(st.q_body_to_enu))
            outcomes["ok"] += 1
        except TelemetryLogError:
            outcomes["error"] += 1
    assert outcomes["ok"] > 500  # most damaged logs stay usable


# ---------------------------------------------------------------- time and missing types
def _ap_messages(path, pieces):
    """pieces: list of (tlog_us, boot_ms, x_east_m) for GLOBAL_POSITION_INT + ATTITUDE."""
    a = new_link(1, 1)
    out = bytearray()
    hb = a.heartbeat_encode(mavlink.MAV_TYPE_FIXED_WING, 3, 0, 0, 4)
    out += (pieces[0][0]).to_bytes(8, "big") + hb.pack(a)
    home = LocalFrame.from_degrees(-35.0, 149.0, 500.0)
    for ts, boot, x in pieces:
        lat, lon, h = home.enu_to_geodetic(np.array([x, 0.0, 100.0]))
        m = a.global_position_int_encode(boot, round(math.degrees(lat) * 1e7),
                                         round(math.degrees(lon) * 1e7), round(h * 1000),
                                         100000, 0, 2000, 0, 9000)
        out += ts.to_bytes(8, "big") + m.pack(a)
        m = a.attitude_encode(boot, 0.0, 0.0, math.pi / 2, 0, 0, 0)
        out += ts.to_bytes(8, "big") + m.pack(a)
    Path(path).write_bytes(bytes(out))


def test_reboot_backwards_and_jumping_timestamps(tmp_path):
    t0 = 1_700_000_000_000_000
    pieces = []
    for k in range(200):  # 4 Hz, 50 s; the autopilot reboots at k = 120 (boot time restarts)
        boot = 5000 + 250 * k if k < 120 else 250 * (k - 120)
        ts = t0 + 250_000 * k + 20_000
        if k in (30, 31):
            ts -= 100_000_000  # the ground station's clock went back
        if k == 60:
            ts += 10**12  # and jumped
        pieces.append((ts, boot, 20.0 * 0.25 * k))
    pieces[90] = (pieces[90][0], pieces[90][1] + 10**6, pieces[90][2])  # a boot-time glitch
    _ap_messages(tmp_path / "r.tlog", pieces)
    tr = extract_track(read_tlog(tmp_path / "r.tlog"), 1)
    assert tr.skipped["reboots (boot time restarted)"] == 1
    # the bad stamps (k = 30, 31, 60) and the boot-time glitch (k = 90), in both streams
    assert tr.skipped["position: time jump"] == 4 and tr.skipped["attitude: time jump"] == 4
    assert np.all(np.diff(tr.t_pos) > 0)
    # the common clock follows the ground station's across the reboot: 250 ms per sample
    d = np.diff(tr.t_pos)
    assert np.median(d) == 250_000 and d.max() <= 3 * 250_000
    assert len(tr.t_pos) >= 195


def test_missing_attitude_comes_from_the_velocity_and_no_position_is_one_error(tmp_path):
    pieces = [(1_700_000_000_000_000 + 250_000 * k, 250 * k, 5.0 * k) for k in range(40)]
    _ap_messages(tmp_path / "p.tlog", pieces)
    data = (tmp_path / "p.tlog").read_bytes()
    log = read_tlog(tmp_path / "p.tlog")
    log.records = [(t, m) for t, m in log.records if m.get_type() != "ATTITUDE"]
    tr = extract_track(log, 1)
    assert tr.sources["attitude"] == "velocity"
    yaw = Rotation.from_quat(tr.q_b2n, scalar_first=True).as_euler("ZYX")[:, 0]
    assert yaw == pytest.approx(np.full(len(yaw), math.pi / 2), abs=1e-6)  # flying east
    (tmp_path / "nopos.tlog").write_bytes(data)
    log = read_tlog(tmp_path / "nopos.tlog")
    log.records = [(t, m) for t, m in log.records if m.get_type() != "GLOBAL_POSITION_INT"]
    with pytest.raises(TelemetryLogError, match=r"nopos.tlog: MAVLink system 1 has no usable "
                                                r"position \(no GLOBAL_POSITION_INT"):
        extract_track(log, 1)


# ---------------------------------------------------------------- ArduPlane-style flight
def test_arduplane_log_finds_the_loiter_and_fits_it(tmp_path):
    f = Flight()
    w = write_arduplane_log(tmp_path / "ap.tlog", f, seed=3)
    log = read_tlog(tmp_path / "ap.tlog")
    assert log.counts() == w.messages
    assert log.skipped["garbage bytes"] == w.bad_bytes
    systems = list_systems(log)
    assert systems[1].kind == "uav" and systems[255].kind is None  # the ground station
    assert any(m.get_header().mlen and m.get_srcSystem() == 255 for _, m in log.records)
    tr = extract_track(log, 1)
    field = LocalFrame.from_degrees(-34.70, 150.0, 600.0)
    t0 = int(tr.t_pos[0]) // 1_000_000 * 1_000_000
    placed = place(tr, field, (25.0, -40.0), t0)
    assert placed.anchor["mode"] == "orbit"
    [c] = placed.circles  # take-off, the quarter turn and the half turn are not circling
    assert c.centre == pytest.approx((25.0, -40.0), abs=1e-6)
    assert c.radius == pytest.approx(f.radius, abs=1.0)
    assert c.height == pytest.approx(f.altitude, abs=1.0)
    assert c.direction == "cw" and c.laps == pytest.approx(f.laps, abs=0.15)
    assert c.bank == pytest.approx(math.atan(f.speed**2 / (9.80665 * f.radius)), abs=0.02)
    # the loiter centre the log was flown around (home ENU, closed form of the ideal flight;
    # the synthetic one integrates its legs in 10 ms steps, 0.4 m off) went to the target
    cx, cy = f.loiter_centre
    lat, lon, _ = pymap3d.enu2geodetic(cx, cy, 0.0, f.home_lat_deg, f.home_lon_deg,
                                       f.home_alt_m)
    assert placed.anchor["log_point_deg"] == pytest.approx([lat, lon], abs=1e-5)  # 1.1 m
    # the automatic mount: right side, depression of the line of sight less the bank
    m = auto_mount(placed.trajectory, c, (25.0, -40.0, 0.0))
    want = math.atan2(f.altitude, f.radius) - math.atan(f.speed**2 / (9.80665 * f.radius))
    assert m.side == "right" and m.depression == pytest.approx(want, abs=math.radians(1.5))
    # home anchoring puts home at the target instead
    home = place(tr, field, (25.0, -40.0), t0, "home")
    assert home.anchor["mode"] == "home"
    assert home.circles[0].centre == pytest.approx((25.0 + cx, -40.0 + cy), abs=0.5)


def test_circle_fit_against_a_known_circle():
    rng = np.random.default_rng(0)
    th = np.linspace(0, 1.6 * math.pi, 200)
    xy = np.column_stack([3.0 + 50 * np.cos(th), -7.0 + 50 * np.sin(th)])
    c, r, rms = fit_circle(xy + rng.normal(0, 0.2, xy.shape))
    assert c == pytest.approx((3.0, -7.0), abs=0.1) and r == pytest.approx(50.0, abs=0.1)
    assert rms == pytest.approx(0.2, rel=0.2)


@pytest.mark.parametrize("text,want", [("orbit", "orbit"), ("HOME", "home"),
                                       ("-35.1, 149.2", (-35.1, 149.2))])
def test_parse_anchor(text, want):
    assert parse_anchor(text) == want


@pytest.mark.parametrize("text", ["middle", "95,10", "1,2,3", "a,b", "nan,1"])
def test_parse_anchor_refuses(text):
    with pytest.raises(TelemetryError, match="--anchor"):
        parse_anchor(text)


# ---------------------------------------------------------------- live
def _free_port():
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_live_stream_reaches_a_pymavlink_client_on_loopback():
    port = _free_port()
    client = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}")
    try:
        sender = LiveSender(f"udpout:127.0.0.1:{port}")
        assert sender.loopback
        enc = _encoder()
        for k in range(41):
            sender.send(k / 40, enc.state(_state(k / 40)))
        sender.close()
        got = {}
        while (m := client.recv_match(blocking=True, timeout=1.0)) is not None:
            got[m.get_type()] = got.get(m.get_type(), 0) + 1
            if sum(got.values()) == sum(enc.counts.values()):
                break
        assert got == enc.counts
    finally:
        client.close()


def test_realtime_pacing_follows_the_simulation_clock():
    now = [100.0]
    slept = []

    def sleep(dt):
        slept.append(dt)
        now[0] += dt

    sender = LiveSender(f"udpout:127.0.0.1:{_free_port()}", realtime=True,
                        clock=lambda: now[0], sleep=sleep)
    for t in (0.0, 0.5, 1.0, 1.0):
        sender.send(t, [])
        now[0] += 0.1  # the run itself takes 0.1 s per call
    sender.close()
    assert slept == pytest.approx([0.4, 0.4])


@pytest.mark.parametrize("conn", ["/dev/ttyUSB0", "flight.tlog", "udpout:127.0.0.1",
                                  "udpout:127.0.0.1:0", "udpout:127.0.0.1:x", "serial:a:1"])
def test_only_network_connections_are_accepted(conn):
    with pytest.raises(TelemetryError, match="--mavlink"):
        parse_connection(conn)


def test_loopback_detection():
    assert is_loopback("127.0.0.1") and is_loopback("::1") and is_loopback("localhost")
    assert not is_loopback("192.168.1.20") and not is_loopback("10.0.0.1")
