"""``angprof replay``: a MAVLink telemetry log through the camera and estimation pipeline."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from sim.commands.run import (
    DEFAULT_SCENARIO,
    add_output_options,
    check_output_options,
    print_telemetry,
)
from sim.errors import ScenarioError


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``replay``."""
    p = subparsers.add_parser(
        "replay",
        help="replay a MAVLink telemetry log (.tlog) through the cameras and the estimator",
        description="Read the vehicles' poses from a ground-station telemetry log (this "
        "project's, ArduPilot's or PX4's), re-anchor them over the scenario's field, render "
        "each camera frame and run segmentation, observations and fusion as a live run does.",
    )
    p.add_argument("tlog", type=Path, help="telemetry log (.tlog)")
    p.add_argument("--scenario", type=Path, default=None,
                   help=f"scenario giving the field, cameras and fusion "
                   f"(default: scenarios/{DEFAULT_SCENARIO.name})")
    p.add_argument("--system", type=int, default=None,
                   help="MAVLink system id to replay (default: every system whose HEARTBEAT "
                   "says it is a vehicle)")
    p.add_argument("--anchor", default=None,
                   help="where the log goes on the field: orbit (the longest circling "
                   "segment's centre on the first profiled object; default when the log "
                   "circles), home, field (as flown; default for a log over this field) or "
                   "LAT,LON in degrees")
    p.add_argument("--mount", default=None, choices=("auto", "scenario"),
                   help="camera mount: auto (a lateral camera pointed at the circle centre; "
                   "default when the scenario's mount would not see it) or scenario")
    add_output_options(p, "runs/replay-LOGNAME",
                       "seconds to replay (default: to the end of the log)")
    p.set_defaults(func=_replay)


def _replay(args: argparse.Namespace) -> int:
    from sim.replay import replay_log, skipped_total
    from sim.telemetry.anchor import parse_anchor

    check_output_options(args)
    if args.system is not None and not 0 <= args.system <= 255:
        raise ScenarioError(f"--system: expected a MAVLink system id 0 .. 255, got "
                            f"{args.system}")
    anchor = parse_anchor(args.anchor) if args.anchor is not None else None
    summary, out = replay_log(args.tlog, args.scenario or DEFAULT_SCENARIO, out=args.out,
                              system=args.system, anchor=anchor, mount=args.mount,
                              seed=args.seed, duration=args.duration,
                              save_frames=not args.no_frames,
                              progress=not args.no_progress and sys.stderr.isatty(),
                              mavlink_conn=args.mavlink, realtime=args.realtime)
    rep = summary["replay"]
    print(f"run directory: {out}")
    print(f"log: {rep['log']} ({rep['messages']} messages)")
    for sysid, s in rep["systems"].items():
        a = s["anchor"]
        print(f"system {sysid} ({s['type']}) -> {s['vehicle']}: position from "
              f"{s['sources']['position']}, attitude from {s['sources']['attitude']}, frames "
              f"from {s['frame_times']}; anchor {a['mode']}"
              + (f" at {a['log_point_deg'][0]:.6f},{a['log_point_deg'][1]:.6f}"
                 if "log_point_deg" in a else ""))
        for c in s["circling"]:
            print(f"  circling {c['t_start_s']:.1f}-{c['t_end_s']:.1f} s: centre "
                  f"({c['centre_enu_m'][0]:.1f}, {c['centre_enu_m'][1]:.1f}) m, radius "
                  f"{c['radius_m']:.1f} m, height {c['height_m']:.1f} m, {c['direction']}, "
                  f"bank {c['mean_bank_deg']:.1f} deg, {c['laps']:.2f} laps")
    for name, m in rep["mount"].items():
        text = m.get("text") or (f"the scenario's ({m['side']}, depression "
                                 f"{m['depression_deg']} deg)")
        print(f"mount of {name}: {text}")
    skipped = skipped_total(rep)
    print("skipped: " + (", ".join(f"{k} {v}" for k, v in sorted(skipped.items()))
                         if skipped else "nothing"))
    print_telemetry(summary)
    print(f"{'object':<16} {'obs':>6} {'RMSE %':>8}")
    for name, o in summary["objects"].items():
        r = o.get("rmse_rel")
        print(f"{name:<16} {o['observations']:>6} "
              f"{'-' if r is None else format(100 * r, '8.2f'):>8}")
    t = summary["timing"]
    print(json.dumps({"sim_s": summary["sim_s"], "wall_s": round(t["wall_s"], 2),
                      "rt_factor": round(t["rt_factor"], 3), "frames": summary["frames"]}))
    return 0
