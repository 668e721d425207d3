"""Benchmark of the information-driven orbit planner (fusion.planning, sim.planner, sim.coverage).

Figures:

- ``decision_s``: CPU seconds of one UAV decision on the paper field's six profiled objects at
  icosphere level 4 (N = 2562), with ``n_candidates`` >= 200 candidate orbits (6 centres x 34
  radii), on profiles that already hold one fixed orbit's predicted observations (median of
  ``--repeat``; ``decision_s_all`` lists them). ``gains_s`` is the part spent in the gain
  evaluation (factor, covariance solves, determinant lemma), ``views_s`` the rest (candidates,
  predicted views and variances). Target: <= 0.5 s.
- ``union_nodes``: nodes of the covariance block solved per object (max over objects).
- ``coverage_*``: coverage summed over the profiled objects, predicted by ``plan-coverage``
  for ``fixed_coverage``, ``sweep_coverage``, ``adaptive_coverage``, ``sweep_two_uavs`` and
  ``adaptive_two_uavs``; ``coverage_ratio_fixed`` = adaptive / fixed,
  ``coverage_ratio_sweep`` = adaptive / sweep, ``coverage_ratio_two_uncoordinated`` =
  adaptive_two_uavs / sweep_two_uavs; ``band_overlap`` = fraction of the two adaptive UAVs'
  common orbit time in overlapping elevation bands about the same centre. These are
  predictions (the same machinery as the runs); ``--runs DIR`` reads ``DIR/NAME/summary.json``
  of runs that exist and adds the realised ``run_coverage_*`` and ratios.

Usage: ``python benchmarks/bench_planner.py [--json] [--quick] [--runs DIR]``. ``--quick``
skips the scenario predictions. The machine may be loaded: CPU time is reported.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
from pathlib import Path

import numpy as np

from sim.coverage import predict_missions
from sim.plan import plan_run
from sim.planner import PlanningModel
from sim.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ("fixed_coverage", "sweep_coverage", "adaptive_coverage", "sweep_two_uavs",
             "adaptive_two_uavs")


def _decision(repeat: int) -> dict:
    sc = load_scenario(ROOT / "scenarios" / "adaptive_coverage.toml")
    sc = sc.replaced(fusion={"level": 4})
    model = PlanningModel(plan_run(sc))
    pv = model.vehicles["uav1"]
    radii = tuple(float(r) for r in np.geomspace(pv.radii[0], 4.0 * pv.radii[0], 34))
    pv = dataclasses.replace(pv, radii=radii)
    # profiles holding the paper orbit's predicted observations (one lap)
    profiles = model.new_profiles()
    first = model.orbit(pv, (15.0, 5.0), 130.0, 131.0)
    from fusion.planning import with_views

    for name, v in model.views(pv, first).items():
        profiles[name] = with_views(profiles[name], [v])
    pos = (-400.0, 5.0, 131.0)
    model.decide(pv, pos, 0.0, profiles)  # compile / warm caches
    times, gains_s = [], []
    n = 0
    union = 0
    from fusion import planning

    orig = planning.GainEvaluator.gains_packed

    def timed(self, *args):
        c0 = time.process_time()
        out = orig(self, *args)
        timed.total += time.process_time() - c0
        timed.union = max(timed.union, self.last_union)
        return out

    planning.GainEvaluator.gains_packed = timed
    try:
        for _ in range(repeat):
            timed.total, timed.union = 0.0, 0
            c0 = time.process_time()
            d = model.decide(pv, pos, 0.0, profiles)
            times.append(time.process_time() - c0)
            gains_s.append(timed.total)
            n = len(d.candidates)
            union = timed.union
    finally:
        planning.GainEvaluator.gains_packed = orig
    k = int(np.argsort(times)[len(times) // 2])
    return {"decision_s": times[k], "decision_s_all": times, "gains_s": gains_s[k],
            "views_s": times[k] - gains_s[k], "n_candidates": n, "mesh_nodes": model.mesh.N,
            "objects": len(model.objects), "union_nodes": union, "chosen": d.chosen.label}


def _coverage(runs: Path | None) -> dict:
    out: dict = {}
    pred = {}
    for name in SCENARIOS:
        plan = plan_run(load_scenario(ROOT / "scenarios" / f"{name}.toml"))
        c0 = time.process_time()
        p = predict_missions(plan)
        pred[name] = p
        out[f"coverage_{name}"] = p.coverage_sum
        out[f"predict_s_{name}"] = time.process_time() - c0
    out["coverage_ratio_fixed"] = pred["adaptive_coverage"].coverage_sum / \
        pred["fixed_coverage"].coverage_sum
    out["coverage_ratio_sweep"] = pred["adaptive_coverage"].coverage_sum / \
        pred["sweep_coverage"].coverage_sum
    out["coverage_ratio_two_uncoordinated"] = pred["adaptive_two_uavs"].coverage_sum / \
        pred["sweep_two_uavs"].coverage_sum
    out["band_overlap"] = pred["adaptive_two_uavs"].band_overlap()
    out["coverage_source"] = "predicted (plan-coverage)"
    if runs is not None:
        real = {}
        for name in SCENARIOS:
            f = runs / name / "summary.json"
            if f.exists():
                cov = json.loads(f.read_text()).get("coverage") or {}
                real[name] = float(sum(cov.values()))
                out[f"run_coverage_{name}"] = real[name]
        for key, (a, b) in {"fixed": ("adaptive_coverage", "fixed_coverage"),
                            "sweep": ("adaptive_coverage", "sweep_coverage"),
                            "two_uncoordinated": ("adaptive_two_uavs", "sweep_two_uavs")
                            }.items():
            if a in real and b in real and real[b] > 0:
                out[f"run_coverage_ratio_{key}"] = real[a] / real[b]
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true", help="print one JSON object last")
    ap.add_argument("--quick", action="store_true", help="decision timing only")
    ap.add_argument("--repeat", type=int, default=3, help="decisions timed (3)")
    ap.add_argument("--runs", type=Path, help="directory of run directories named by scenario")
    args = ap.parse_args()
    res = _decision(max(1, args.repeat))
    if not args.quick:
        res.update(_coverage(args.runs))
    for k, v in res.items():
        if not args.json:
            print(f"{k:36s} {v}")
    if args.json:
        print(json.dumps(res))


if __name__ == "__main__":
    main()
