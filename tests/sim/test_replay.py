"""Telemetry of a real run (pymavlink's mavlogdump and a live UDP client agree with the run),
the replay round trip of a run's own log, and the replay of an ArduPlane-style log."""

import json
import math
import socket
import subprocess
import sys
import threading
import time
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
from pymavlink import mavutil

from fusion.io import load_profile
from sim.cli import main
from sim.replay import replay_log
from sim.run import run_scenario
from sim.telemetry.dialect import mavlink, new_link
from sim.telemetry.synthetic import Flight, write_arduplane_log

QUICK = Path(__file__).resolve().parents[2] / "scenarios" / "quick.toml"


def _scenario(tmp_path, uav_camera="", outputs="", ugv=True, duration=2.0):
    text = QUICK.read_text()
    text = text.replace("duration = 10.0", f"duration = {duration}")
    text = text.replace('mission = { target = "cylinder_1", radius = 130.0, altitude = 131.0, '
                        'speed = 30.0 }',
                        'mission = { target = "cylinder_1", radius = 130.0, altitude = 131.0, '
                        f'speed = 30.0 }}\n{uav_camera}')
    text = text.replace("telemetry = false", f"telemetry = true\n{outputs}")
    if not ugv:
        i = text.index('[[vehicles]]\ntype = "ugv"')
        j = text.index("[outputs]")
        text = text[:i] + text[j:]
    p = tmp_path / "scenario.toml"
    p.write_text(text)
    return p


def _free_port():
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _mavlogdump_counts(tlog: Path) -> Counter:
    tool = Path(sys.executable).parent / "mavlogdump.py"
    out = subprocess.run([sys.executable, str(tool), str(tlog)], capture_output=True, text=True,
                         check=True)
    assert "BAD_DATA" not in out.stdout
    counts = Counter()
    for line in out.stdout.splitlines():
        parts = line.split()
        if len(parts) >= 4 and parts[3].startswith("{"):
            counts[parts[2]] += 1
    return counts


@pytest.mark.slow
def test_run_telemetry_matches_the_run_and_replays_to_the_same_profiles(tmp_path):
    # a 40 Hz trigger on a 30 fps camera drops pulses; non-default rates must be honoured
    d = 1.5
    sc = _scenario(tmp_path, uav_camera="camera = { trigger = { rate_hz = 40.0 } }",
                   outputs="telemetry_rates = { heartbeat_hz = 2.0, attitude_hz = 8.0, "
                           "position_hz = 4.0 }", duration=d)
    port = _free_port()
    client = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}")
    live = Counter()
    done = threading.Event()

    def listen():  # a ground station reading as the run goes
        while not done.is_set():
            m = client.recv_match(blocking=True, timeout=0.2)
            if m is not None:
                live[m.get_type()] += 1

    reader = threading.Thread(target=listen)
    reader.start()
    try:
        summary, out = run_scenario(sc, out=tmp_path / "run", save_frames=False,
                                    mavlink=f"udpout:127.0.0.1:{port}")
        time.sleep(1.0)
    finally:
        done.set()
        reader.join()
        client.close()
    tel = summary["telemetry"]
    tlog = out / "telemetry.tlog"
    dump = _mavlogdump_counts(tlog)
    assert dump == Counter(tel["messages"])
    assert live == dump and tel["live"]["loopback"] and tel["live"]["send_errors"] == 0
    # the run's own counts: frames, dropped pulses, the configured rates (2 s, 2 vehicles)
    assert summary["dropped_frames"] > 0
    assert dump["CAMERA_TRIGGER"] == summary["frames"] + summary["dropped_frames"]
    conn = mavutil.mavlink_connection(str(tlog))
    flags = Counter()
    while (m := conn.recv_match(type="CAMERA_FEEDBACK")) is not None:
        flags[m.flags] += 1
    assert flags[mavlink.CAMERA_FEEDBACK_BADEXPOSURE] == summary["dropped_frames"]
    assert flags[mavlink.CAMERA_FEEDBACK_PHOTO] == summary["frames"]
    def n(rate):  # floor(d * rate) + 1 per vehicle, from t = 0
        return math.floor(d * rate + 1e-9) + 1

    assert dump["HEARTBEAT"] == 2 * 2 * n(2.0)  # two vehicles, autopilot + camera
    assert dump["SYSTEM_TIME"] == 2 * n(2.0)
    assert dump["ATTITUDE"] == 2 * n(8.0)
    assert dump["GLOBAL_POSITION_INT"] == 2 * n(4.0) and dump["WIND"] == n(4.0)
    assert dump["LOCAL_POSITION_NED"] == n(40.0) + n(20.0)  # every state (40 / 20 Hz)
    # the replay of that log on the same scenario reproduces the run
    rsum, rout = replay_log(tlog, sc, out=tmp_path / "replay", save_frames=False)
    rep = rsum["replay"]
    assert {s["vehicle"] for s in rep["systems"].values()} == {"uav1", "ugv1"}
    assert all(s["anchor"]["mode"] == "field" and s["sources"]["precision"] == "ANGPROF_HP"
               and s["pulses_on_schedule"] for s in rep["systems"].values())
    assert rsum["frames"] == summary["frames"]
    assert rsum["dropped_frames"] == summary["dropped_frames"]
    for name, o in summary["objects"].items():
        assert rsum["objects"][name]["observations"] == o["observations"]
    worst = 0.0
    for f in sorted((out / "profiles").glob("*_fused.h5")):
        _, a = load_profile(f)
        _, b = load_profile(rout / "profiles" / f.name)
        worst = max(worst, float(np.max(np.abs(a.mean - b.mean) / np.abs(a.mean))))
    assert worst <= 1e-4, worst


@pytest.mark.slow
def test_arduplane_log_replay_finds_the_loiter_and_profiles_the_field(tmp_path, capsys):
    f = Flight(ground_s=5.0, climb_s=10.0, transit_s=2.0, laps=1.0)
    w = write_arduplane_log(tmp_path / "ap.tlog", f, seed=2)
    sc = _scenario(tmp_path, uav_camera="camera = { trigger = { rate_hz = 2.0 } }")
    assert main(["replay", str(tmp_path / "ap.tlog"), "--scenario", str(sc), "--out",
                 str(tmp_path / "r"), "--duration", "40", "--no-frames", "--no-progress"]) == 0
    text = capsys.readouterr().out
    assert "circling" in text and "--mount auto: lateral right camera" in text
    s = json.loads((tmp_path / "r" / "summary.json").read_text())
    rep = s["replay"]
    assert list(rep["systems"]) == ["1"]  # the ground station (255) is not replayed
    sys1 = rep["systems"]["1"]
    assert sys1["vehicle"] == "uav1" and sys1["sources"] == {
        "position": "GLOBAL_POSITION_INT", "attitude": "ATTITUDE"}
    assert sys1["frame_times"].startswith("trigger rate 2")
    assert rep["skipped"]["garbage bytes"] == w.bad_bytes
    [c] = sys1["circling"]
    assert sys1["anchor"]["mode"] == "orbit"
    assert c["centre_enu_m"] == pytest.approx([0.0, 0.0], abs=1e-3)  # on cylinder_1
    assert c["radius_m"] == pytest.approx(f.radius, abs=1.0) and c["direction"] == "cw"
    m = rep["mount"]["uav1"]
    assert m["mode"] == "auto" and m["side"] == "right"
    assert m["depression_deg"] == pytest.approx(
        math.degrees(math.atan2(f.altitude, f.radius)
                     - math.atan(f.speed**2 / (9.80665 * f.radius))), abs=1.5)
    resolved = json.loads((tmp_path / "r" / "scenario.resolved.json").read_text())
    assert [v["id"] for v in resolved["vehicles"]] == ["uav1"]  # the UGV has no log
    assert s["objects"]["cylinder_1"]["observations"] > 10
    _, est = load_profile(tmp_path / "r" / "profiles" / "cylinder_1_fused.h5")
    assert est is not None and np.isfinite(est.mean).all()


def test_replay_of_a_log_without_vehicles_is_one_clear_error(tmp_path, capsys):
    g = new_link(255, 190)
    data = b"".join((1_700_000_000_000_000 + k).to_bytes(8, "big")
                    + g.heartbeat_encode(mavlink.MAV_TYPE_GCS, 8, 0, 0, 0).pack(g)
                    for k in range(3))
    (tmp_path / "gcs.tlog").write_bytes(data)
    assert main(["replay", str(tmp_path / "gcs.tlog"), "--no-progress"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("angprof replay: error: ") and "gcs.tlog" in err
    assert "no system whose HEARTBEAT says it is a vehicle (systems: 255 (MAV_TYPE_GCS))" in err
    assert len(err.splitlines()) == 1
    assert main(["replay", str(tmp_path / "gcs.tlog"), "--system", "255"]) == 2
    assert "no usable position" in capsys.readouterr().err
    assert main(["replay", str(tmp_path / "missing.tlog")]) == 2
    assert "missing.tlog: cannot read" in capsys.readouterr().err
    assert main(["replay", str(tmp_path / "gcs.tlog"), "--anchor", "nowhere"]) == 2
    assert "--anchor 'nowhere'" in capsys.readouterr().err


def test_run_refuses_a_file_as_mavlink_connection_and_realtime_alone(tmp_path, capsys):
    assert main(["run", str(QUICK), "--mavlink", "out.tlog", "--duration", "0.1",
                 "--out", str(tmp_path / "o"), "--no-progress"]) == 2
    assert "--mavlink 'out.tlog'" in capsys.readouterr().err
    assert main(["run", str(QUICK), "--realtime", "--duration", "0.1"]) == 2
    assert "--realtime paces the live telemetry stream" in capsys.readouterr().err


def test_replay_choices_anchor_mount_and_system_without_rendering(tmp_path):
    from sim.replay import prepare_replay

    f = Flight(ground_s=5.0, climb_s=10.0, transit_s=2.0, laps=1.0)
    write_arduplane_log(tmp_path / "ap.tlog", f, seed=4)
    sc = _scenario(tmp_path)
    auto = prepare_replay(tmp_path / "ap.tlog", sc)
    assert auto.report["mount"]["uav1"]["mode"] == "auto"
    assert auto.scenario.vehicles[0].mount.side == "right"
    assert [v.id for v in auto.scenario.vehicles] == ["uav1"]
    kept = prepare_replay(tmp_path / "ap.tlog", sc, mount="scenario")
    assert kept.report["mount"]["uav1"] == {"mode": "scenario", "side": "right",
                                            "depression_deg": 10.0, "in_view": 0.0}
    assert auto.report["mount"]["uav1"]["scenario_mount_in_view"] == 0.0
    assert kept.scenario.vehicles[0].mount.depression_deg == 10.0
    # a scenario mount that sees the circle centre is kept
    text = sc.read_text().replace(
        'mission = { target = "cylinder_1", radius = 130.0, altitude = 131.0, speed = 30.0 }',
        'mission = { kind = "arcs", legs = [{ kind = "straight", to = [500.0, 0.0] }] }\n'
        'mount = { side = "right", depression_deg = 25.0 }')
    (tmp_path / "sees.toml").write_text(text)
    sees = prepare_replay(tmp_path / "ap.tlog", tmp_path / "sees.toml")
    assert sees.report["mount"]["uav1"]["mode"] == "scenario"
    assert sees.report["mount"]["uav1"]["in_view"] > 0.9
    home = prepare_replay(tmp_path / "ap.tlog", sc, anchor="home")
    [c] = home.report["systems"]["1"]["circling"]
    cx, cy = f.loiter_centre
    assert c["centre_enu_m"] == pytest.approx([cx, cy], abs=1.0)  # home on the cylinder
    point = prepare_replay(tmp_path / "ap.tlog", sc, anchor=(f.home_lat_deg, f.home_lon_deg))
    assert point.report["systems"]["1"]["anchor"]["mode"] == "point"
    assert point.report["systems"]["1"]["circling"][0]["centre_enu_m"] == pytest.approx(
        [cx, cy], abs=1.0)
    # t = 0 is the whole second before take-off; the default duration runs to the last sample
    assert auto.t0_us == (f.epoch_usec + int((f.ground_s + 5.0) * 1e6)) // 10**6 * 10**6
    with pytest.raises(Exception, match="--system 9: no messages from that system"):
        prepare_replay(tmp_path / "ap.tlog", sc, system=9)
    with pytest.raises(Exception, match="no usable position"):
        prepare_replay(tmp_path / "ap.tlog", sc, system=255)


def test_logged_trigger_on_and_off_the_scenario_schedule():
    from sensors.camera import CameraSettings
    from sensors.trigger import TriggerConfig
    from sim.replay import LoggedTrigger

    cfg = TriggerConfig(rate_hz=10.0, latency_s=1e-5)
    on = LoggedTrigger(cfg, CameraSettings(), [(0.100004, 1, 0, False), (0.2, 2, 1, True),
                                               (0.299998, 3, 1, False)])
    assert on.on_schedule
    evs = on.advance(0.25)
    assert [(e.seq, e.pulse_index, e.t_trigger) for e in evs] == [(0, 1, 0.1)]
    assert evs[0].t_stamp == 0.100004 and evs[0].t_exposure_start == pytest.approx(0.10001)
    assert on.stats.n_dropped == 1 and on.stats.dropped_pulses == [2]
    assert [e.t_trigger for e in on.advance(1.0)] == [cfg.start_s + 3 * cfg.period_s]
    off = LoggedTrigger(cfg, CameraSettings(), [(0.137, 0, 0, False), (0.611, 1, 1, False)])
    assert not off.on_schedule
    assert [e.t_trigger for e in off.advance(1.0)] == [0.137, 0.611]


def test_telemetry_setting_and_rates_reach_the_observer(tmp_path):
    from sim.run import telemetry_observer
    from sim.scenario import load_scenario

    sc = load_scenario(QUICK)
    assert telemetry_observer(sc, tmp_path) is None  # quick: telemetry = false
    on = sc.replaced(outputs={"telemetry": True,
                              "telemetry_rates": {"attitude_hz": 2.0, "local_hz": 8.0}})
    obs = telemetry_observer(on, tmp_path)
    assert obs.path == tmp_path / "telemetry.tlog"
    assert (obs.rates.attitude_hz, obs.rates.position_hz, obs.rates.local_hz) == (2.0, 5.0, 8.0)


def test_a_project_log_keeps_its_clock_with_a_fractional_epoch(tmp_path):
    from sim.replay import prepare_replay
    from sim.telemetry.encode import TelemetryRates, VehicleInfo, VehicleTelemetry
    from sim.telemetry.tlog import TlogWriter
    from vehicles.frames import LocalFrame, euler_to_quaternion_enu
    from vehicles.mounts import CameraMount
    from vehicles.state import VehicleState

    frame = LocalFrame.from_degrees(-34.70, 150.0, 600.0)
    epoch = 1_142_384_400_500_000  # half a second past the minute
    m = CameraMount.lateral("right", 0.2)
    enc = VehicleTelemetry(VehicleInfo("uav1", 1, "uav", m.cam_to_body, m.lever_arm_body),
                           frame, epoch, TelemetryRates())
    w = TlogWriter(tmp_path / "own.tlog")
    for k in range(81):
        t = k / 40
        p = np.array([30.0 * t, -130.0, 131.0])
        lat, lon, h = frame.enu_to_geodetic(p)
        w.write(enc.state(VehicleState(t, float(lat), float(lon), float(h), p, (30.0, 0, 0),
                                       euler_to_quaternion_enu(0, 0, math.pi / 2),
                                       (0, 0, math.pi / 2), (0, 0, 0), 30.0, 0.0, 1.0)))
    w.close()
    inp = prepare_replay(tmp_path / "own.tlog", _scenario(tmp_path, ugv=False))
    assert inp.t0_us == epoch and inp.duration == pytest.approx(2.0)
    with pytest.raises(Exception, match=r"--duration 3 s runs past the end of the log \(2.000"):
        prepare_replay(tmp_path / "own.tlog", _scenario(tmp_path, ugv=False), duration=3.0)
    traj = inp.placed["uav1"].trajectory
    assert traj.start == 0.0
    assert traj.state_at(1.0).p_enu == pytest.approx([30.0, -130.0, 131.0], abs=1e-9)
