"""``angprof run``: run a scenario end to end into a run directory."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from sim.errors import ScenarioError

#: The scenario ``angprof run`` runs with no argument.
DEFAULT_SCENARIO = Path(__file__).resolve().parents[2] / "scenarios" / "paper_field.toml"


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``run``."""
    p = subparsers.add_parser(
        "run",
        help="run a scenario (default: the paper's field trial)",
        description="Fly the scenario's vehicles, emulate their cameras, fuse the observed "
        "areas into angular profiles over the DDF network and write a run directory.",
    )
    p.add_argument("scenario", nargs="?", type=Path, default=None,
                   help=f"scenario TOML (default: scenarios/{DEFAULT_SCENARIO.name})")
    add_output_options(p, "runs/NAME-seedN", "override the scenario's duration (s)")
    p.add_argument("--sensing", choices=("windows", "full_frame", "analytic"), default=None,
                   help="override the scenario's sensing: windows around the known objects "
                   "(default), whole frames (to see unexpected blobs), or analytic (no pixels, "
                   "for sweeps)")
    p.set_defaults(func=_run)


def add_output_options(p: argparse.ArgumentParser, default_out: str, duration_help: str) -> None:
    """The output options of ``run`` and ``replay``: ``--out``, ``--seed``, ``--duration``,
    ``--no-frames``, ``--no-progress``, ``--mavlink [CONN]``, ``--realtime``."""
    from sim.telemetry.live import DEFAULT_CONNECTION

    p.add_argument("--out", type=Path, default=None,
                   help=f"run directory (default: {default_out})")
    p.add_argument("--seed", type=int, default=None, help="override the scenario's seed")
    p.add_argument("--duration", type=float, default=None, help=duration_help)
    p.add_argument("--no-frames", action="store_true", help="do not save frame images")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")

    p.add_argument("--mavlink", nargs="?", const=DEFAULT_CONNECTION, default=None,
                   metavar="CONN",
                   help="send the telemetry live over a pymavlink connection string "
                   f"(default {DEFAULT_CONNECTION}: loopback; another address only when given)")
    p.add_argument("--realtime", action="store_true",
                   help="pace the run at wall-clock speed (for a live ground-control view)")


def print_telemetry(summary: dict) -> None:
    """One line on the telemetry written / sent."""
    tel = summary.get("telemetry")
    if not tel:
        return
    n = sum(tel["messages"].values())
    where = [tel["file"]] if tel.get("file") else []
    if tel.get("live"):
        lv = tel["live"]
        where.append(f"{lv['connection']}" + ("" if lv["loopback"] else " (not loopback)"))
    print(f"telemetry: {n} MAVLink messages -> {', '.join(where)}")


def check_output_options(args: argparse.Namespace) -> None:
    """Refuse a bad ``--duration`` / ``--seed`` (ScenarioError)."""
    if args.duration is not None and not (args.duration > 0 and args.duration < float("inf")):
        raise ScenarioError(f"--duration: expected a finite number of seconds > 0, got "
                            f"{args.duration}")
    if args.seed is not None and args.seed < 0:
        raise ScenarioError(f"--seed: expected an integer >= 0, got {args.seed}")
    if args.realtime and args.mavlink is None:
        raise ScenarioError("--realtime paces the live telemetry stream: give --mavlink too "
                            "(e.g. --mavlink for udpout:127.0.0.1:14550)")


def _interval(iv) -> str:
    """``lo-hi`` of an honest NEES's 95 % range (``sim.nees``), or ``-``."""
    if not iv or any(v is None for v in iv):
        return "-"
    return f"{iv[0]:.2f}-{iv[1]:.2f}"


def _run(args: argparse.Namespace) -> int:
    from sim.run import run_scenario

    path = args.scenario or DEFAULT_SCENARIO
    check_output_options(args)
    summary, out = run_scenario(path, out=args.out, seed=args.seed, duration=args.duration,
                                save_frames=not args.no_frames,
                                progress=not args.no_progress and sys.stderr.isatty(),
                                mavlink=args.mavlink, realtime=args.realtime,
                                sensing=args.sensing)
    print(f"run directory: {out}")
    print_telemetry(summary)
    print(f"{'object':<16} {'obs':>6} {'nodes':>6} {'cover':>6} {'RMSE %':>8} {'in 2σ':>7} "
          f"{'NEES':>7} {'honest 95 %':>12}")
    for name, o in summary["objects"].items():
        def fmt(v, spec):
            return format(v, spec) if isinstance(v, int | float) else "-"
        print(f"{name:<16} {o['observations']:>6} {fmt(o.get('nodes_scored'), '6d'):>6} "
              f"{fmt(o.get('coverage'), '6.2f'):>6} "
              f"{fmt(None if o.get('rmse_rel') is None else 100 * o['rmse_rel'], '8.2f'):>8} "
              f"{fmt(o.get('within_2sigma'), '7.3f'):>7} {fmt(o.get('nees'), '7.2f'):>7} "
              f"{_interval(o.get('nees_interval')):>12}")
    t = summary["timing"]
    print(json.dumps({"sim_s": summary["sim_s"], "wall_s": round(t["wall_s"], 2),
                      "rt_factor": round(t["rt_factor"], 3), "frames": summary["frames"],
                      "ddf_max_rel_diff": summary["ddf_max_rel_diff"]}))
    return 0
