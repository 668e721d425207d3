"""``angprof plan-coverage``: predicted coverage and entropy of a scenario's missions."""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

from sim.errors import SimError


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``plan-coverage`` subcommand."""
    p = subparsers.add_parser(
        "plan-coverage",
        help="predict, before flight, the coverage and entropy a scenario's missions reach",
        description="Fly the scenario's missions on paper (fixed orbits, sweeps, or the adaptive "
        "missions' greedy decisions by expected information gain per second) with the planner "
        "of the adaptive mission, and predict each profiled object's sigma map, its coverage "
        "(fraction of upper-hemisphere nodes with sigma <= 10 %% of the object's mean true "
        "area) and entropy. With --out: predicted_sigma.png, predicted_entropy.png and "
        "prediction.json.",
    )
    p.add_argument("scenario", help="scenario TOML file")
    p.add_argument("--duration", type=float, help="flight time, s (default the scenario's)")
    p.add_argument("--sensing", choices=("windows", "full_frame", "analytic"), default=None,
                   help="predict for this sensing instead of the scenario's (as `angprof run "
                   "--sensing`): the predicted blobs' boundary, hence which views the area "
                   "calibration's domain keeps, follows it")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--out", help="directory for the PNG maps and prediction.json")
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    from sim.coverage import plot_entropy, plot_sigma_maps, predict_missions
    from sim.plan import check_scenario
    from sim.planner import PlanningModel
    from sim.scenario import load_scenario

    if args.duration is not None and not (math.isfinite(args.duration) and args.duration > 0):
        raise SimError(f"--duration: expected a positive number of seconds, got {args.duration}")
    sc = load_scenario(args.scenario)
    if args.sensing is not None:
        sc = sc.replaced(sensing=args.sensing)
    plan = check_scenario(sc)
    model = PlanningModel(plan)
    pred = predict_missions(plan, args.duration, model)
    out = pred.to_dict()
    out["scenario"] = sc.name
    out["sensing"] = plan.sensing
    if args.out:
        d = Path(args.out)
        try:
            d.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise SimError(f"--out {d}: cannot create the directory: {exc}") from exc
        plot_sigma_maps(model, pred.sigma, d / "predicted_sigma.png",
                        title=f"{sc.name}: predicted sigma after {pred.duration:.0f} s")
        plot_entropy({sc.name: pred.entropy_t}, d / "predicted_entropy.png",
                     title=f"{sc.name}: predicted entropy")
        (d / "prediction.json").write_text(json.dumps(out, indent=1))
        out["files"] = [str(d / n) for n in
                        ("predicted_sigma.png", "predicted_entropy.png", "prediction.json")]
    if args.json:
        print(json.dumps(out))
        return 0
    print(f"{sc.name}: predicted after {pred.duration:.0f} s")
    for name, c in pred.coverage.items():
        print(f"  {name:14s} coverage {c:5.3f}  entropy {pred.entropy[name]:9.1f} nats")
    print(f"  coverage summed over objects: {pred.coverage_sum:.3f}")
    if out["band_overlap"] is not None:
        print(f"  UAV elevation-band overlap: {out['band_overlap']:.2f} of the flight time")
    for s in pred.segments:
        o = s.candidate
        print(f"  {s.t_start:6.1f}-{s.t_end:6.1f} s {s.vehicle:5s} {o.label} "
              f"({s.n_views} views)")
    return 0
