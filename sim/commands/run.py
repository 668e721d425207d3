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
    p.add_argument("--out", type=Path, default=None,
                   help="run directory (default: runs/NAME-seedN)")
    p.add_argument("--seed", type=int, default=None, help="override the scenario's seed")
    p.add_argument("--duration", type=float, default=None,
                   help="override the scenario's duration (s)")
    p.add_argument("--no-frames", action="store_true", help="do not save frame images")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    from sim.run import run_scenario

    path = args.scenario or DEFAULT_SCENARIO
    if args.duration is not None and not (args.duration > 0 and args.duration < float("inf")):
        raise ScenarioError(f"--duration: expected a finite number of seconds > 0, got "
                            f"{args.duration}")
    if args.seed is not None and args.seed < 0:
        raise ScenarioError(f"--seed: expected an integer >= 0, got {args.seed}")
    summary, out = run_scenario(path, out=args.out, seed=args.seed, duration=args.duration,
                                save_frames=not args.no_frames,
                                progress=not args.no_progress and sys.stderr.isatty())
    print(f"run directory: {out}")
    print(f"{'object':<16} {'obs':>6} {'nodes':>6} {'cover':>6} {'RMSE %':>8} {'in 2σ':>7} "
          f"{'NEES':>7}")
    for name, o in summary["objects"].items():
        def fmt(v, spec):
            return format(v, spec) if isinstance(v, int | float) else "-"
        print(f"{name:<16} {o['observations']:>6} {fmt(o.get('nodes_scored'), '6d'):>6} "
              f"{fmt(o.get('coverage'), '6.2f'):>6} "
              f"{fmt(None if o.get('rmse_rel') is None else 100 * o['rmse_rel'], '8.2f'):>8} "
              f"{fmt(o.get('within_2sigma'), '7.3f'):>7} {fmt(o.get('nees'), '7.2f'):>7}")
    t = summary["timing"]
    print(json.dumps({"sim_s": summary["sim_s"], "wall_s": round(t["wall_s"], 2),
                      "rt_factor": round(t["rt_factor"], 3), "frames": summary["frames"],
                      "ddf_max_rel_diff": summary["ddf_max_rel_diff"]}))
    return 0
