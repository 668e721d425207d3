"""Benchmark of telemetry reading and replay (MAVLink issue).

``parse``: an ArduPlane-style tlog (``sim.telemetry.synthetic``, many loiter laps, MAVLink 1
and 2 mixed, BAD_DATA between messages) read by :func:`sim.telemetry.tlog.read_tlog` and, in
the same run as the reference, by pymavlink's own ``mavutil.mavlink_connection(tlog)`` reader
(``recv_msg`` until the end). Both are timed in wall and CPU seconds, interleaved, best of
``--repeat``; ``parse_msgs_per_s`` is messages per CPU second of ``read_tlog``.

``replay``: the quick scenario (UAV and UGV, telemetry on) is run for ``--duration`` s, and its
own ``telemetry.tlog`` replayed on the same scenario; ``replay_rt_factor`` is simulated seconds
per wall second of the replay, with the live run's ``run_rt_factor`` measured in the same
process as the reference. Wall-clock figures depend on the machine's load.

Usage::

    python benchmarks/bench_replay.py [--json] [--laps N] [--duration S] [--repeat K]
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _timed(fn):
    w0, c0 = time.perf_counter(), time.process_time()
    out = fn()
    return out, time.perf_counter() - w0, time.process_time() - c0


def bench_parse(tmp: Path, laps: float, repeat: int) -> dict:
    from pymavlink import mavutil

    from sim.telemetry.synthetic import Flight, write_arduplane_log
    from sim.telemetry.tlog import read_tlog

    path = tmp / "arduplane.tlog"
    written = write_arduplane_log(path, Flight(laps=laps), seed=0)
    n_written = sum(written.messages.values())

    def ours():
        return len(read_tlog(path).records)

    def pymavlink_reader():
        conn = mavutil.mavlink_connection(str(path))
        n = 0
        while (m := conn.recv_msg()) is not None:
            if m.get_type() != "BAD_DATA":
                n += 1
        conn.close()
        return n

    best = {"ours": (None, 1e9, 1e9), "pymavlink": (None, 1e9, 1e9)}
    for _ in range(repeat):
        for key, fn in (("ours", ours), ("pymavlink", pymavlink_reader)):
            n, wall, cpu = _timed(fn)
            if cpu < best[key][2]:
                best[key] = (n, wall, cpu)
    (n_ours, w_ours, c_ours), (n_ref, w_ref, c_ref) = best["ours"], best["pymavlink"]
    return {
        "messages_written": n_written, "bytes": path.stat().st_size,
        "messages_read": n_ours, "pymavlink_messages_read": n_ref,
        "parse_msgs_per_s": n_ours / c_ours, "parse_msgs_per_wall_s": n_ours / w_ours,
        "pymavlink_msgs_per_s": n_ref / c_ref, "pymavlink_msgs_per_wall_s": n_ref / w_ref,
        "speedup_vs_pymavlink_reader": (n_ours / c_ours) / (n_ref / c_ref),
    }


def bench_replay(tmp: Path, duration: float) -> dict:
    from sim.replay import replay_log
    from sim.run import run_scenario

    text = (ROOT / "scenarios" / "quick.toml").read_text().replace(
        "telemetry = false", "telemetry = true")
    sc = tmp / "quick_telemetry.toml"
    sc.write_text(text)
    live, wall_run, _ = _timed(lambda: run_scenario(sc, out=tmp / "run", duration=duration,
                                                    save_frames=False)[0])
    rep, wall_rep, _ = _timed(lambda: replay_log(tmp / "run" / "telemetry.tlog", sc,
                                                 out=tmp / "replay", save_frames=False)[0])
    return {
        "duration_s": duration, "frames": rep["frames"],
        "replay_rt_factor": rep["sim_s"] / wall_rep, "replay_wall_s": wall_rep,
        "run_rt_factor": live["sim_s"] / wall_run, "run_wall_s": wall_run,
        "replay_over_run_speed": (rep["sim_s"] / wall_rep) / (live["sim_s"] / wall_run),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--laps", type=float, default=150.0, help="loiter laps of the parse log")
    ap.add_argument("--duration", type=float, default=4.0, help="replayed seconds")
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory(prefix="bench_replay-") as d:
        tmp = Path(d)
        parse = bench_parse(tmp, args.laps, args.repeat)
        print(f"parse: {parse['messages_read']} messages ({parse['bytes']} bytes): "
              f"{parse['parse_msgs_per_s']:.0f} msg/CPU s, pymavlink's reader "
              f"{parse['pymavlink_msgs_per_s']:.0f} msg/CPU s "
              f"(x{parse['speedup_vs_pymavlink_reader']:.2f})")
        replay = bench_replay(tmp, args.duration)
        print(f"replay: {replay['frames']} frames, rt factor {replay['replay_rt_factor']:.3f} "
              f"(live run {replay['run_rt_factor']:.3f})")
    if args.json:
        print(json.dumps({**parse, **replay}))


if __name__ == "__main__":
    main()
