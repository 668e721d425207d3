"""Benchmark of the information-driven orbit planner (fusion.planning, sim.planner, sim.coverage).

Figures:

- ``decision_s``: CPU seconds of one UAV decision on the paper field's six profiled objects at
  icosphere level 4 (N = 2562), with ``n_candidates`` >= 200 candidate orbits (6 centres x 34
  radii), on profiles that already hold one fixed orbit's predicted observations (median of
  ``--repeat``; ``decision_s_all`` lists them). ``gains_s`` is the part spent in the gain
  evaluation (views located, covariance solves, determinant lemma), ``views_s`` the rest
  (candidates, predicted views and variances, planning factors). Target: <= 0.5 s.
  ``decision_s_lu`` and ``gains_s_lu``: the same decisions, same run, with the capacitance
  determinants by LU (``GainEvaluator(capacitance="lu")``, the previous form) instead of the
  symmetric Cholesky form; ``gains_ratio_lu`` = ``gains_s_lu / gains_s``; ``lu_fallbacks``:
  candidate-object pairs of one decision evaluated by LU because their ``dY_UU`` is singular
  to working precision.  The two forms' gains are checked equal.
- ``union_nodes``: nodes of the covariance block solved per object (max over objects).
- ``coverage_NAME``: coverage summed over the profiled objects, from ``summary.json`` of a
  complete 300 s ``angprof run NAME --no-frames`` of ``fixed_coverage``, ``sweep_coverage``,
  ``adaptive_coverage``, ``sweep_two_uavs`` and ``adaptive_two_uavs``;
  ``coverage_ratio_fixed`` = adaptive / fixed, ``coverage_ratio_sweep`` = adaptive / sweep,
  ``coverage_ratio_two_uncoordinated`` = adaptive_two_uavs / sweep_two_uavs; ``band_overlap``
  = fraction of the two adaptive UAVs' common orbit time (from the run's decision log) spent
  about the same centre in overlapping elevation bands.  A figure whose runs are missing is
  left out (``missing_runs`` names them); it is never filled from a prediction.
- ``predicted_*``: the same figures predicted by ``plan-coverage`` before flight, and
  ``prediction_error_NAME`` = predicted / realised - 1.
- ``fidelity_NAME``: the run's fused profiles on their covered (scored) nodes, against the
  fidelity issue's bounds: ``within_2sigma`` and ``nees`` pooled over the objects (weighted by
  scored nodes), and per object ``rmse_rel``, ``within_2sigma``, ``nees``.
- ``revisions``: decisions of the two-UAV adaptive run revised on a higher-priority vehicle's
  intention (``reason = "revise"``, :mod:`sim.adaptive`).

Usage: ``python benchmarks/bench_planner.py [--json] [--quick] [--runs DIR [--reuse-only]]
[--sensing S]``.  ``--quick``: the decision timing only.  ``--runs DIR``: run directories
``DIR/NAME``; complete runs there are reused, missing ones are run into it (``--reuse-only``:
none is started).  The machine may be loaded: CPU time is reported for the decision.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from sim.coverage import predict_missions, run_band_overlap
from sim.plan import plan_run
from sim.planner import PlanningModel
from sim.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ("fixed_coverage", "sweep_coverage", "adaptive_coverage", "sweep_two_uavs",
             "adaptive_two_uavs")
RATIOS = {"fixed": ("adaptive_coverage", "fixed_coverage"),
          "sweep": ("adaptive_coverage", "sweep_coverage"),
          "two_uncoordinated": ("adaptive_two_uavs", "sweep_two_uavs")}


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
    from fusion import planning

    def timed_decisions(capacitance: str) -> dict:
        """``repeat`` decisions with the capacitance determinants in the given form."""
        orig, init = planning.GainEvaluator.gains_packed, planning.GainEvaluator.__init__
        acc = {"gains_s": 0.0, "union": 0, "fallbacks": 0}

        def timed(self, *args):
            c0 = time.process_time()
            out = orig(self, *args)
            acc["gains_s"] += time.process_time() - c0
            acc["union"] = max(acc["union"], self.last_union)
            acc["fallbacks"] += self.last_fallbacks
            return out

        def init_with(self, *args, **kw):
            init(self, *args, **{**kw, "capacitance": capacitance})

        planning.GainEvaluator.gains_packed = timed
        planning.GainEvaluator.__init__ = init_with
        try:
            model.decide(pv, pos, 0.0, profiles)  # compile / warm caches
            times, gains_s = [], []
            for _ in range(repeat):
                acc.update(gains_s=0.0, fallbacks=0)
                c0 = time.process_time()
                d = model.decide(pv, pos, 0.0, profiles)
                times.append(time.process_time() - c0)
                gains_s.append(acc["gains_s"])
        finally:
            planning.GainEvaluator.gains_packed = orig
            planning.GainEvaluator.__init__ = init
        k = int(np.argsort(times)[len(times) // 2])
        return {"decision_s": times[k], "decision_s_all": times, "gains_s": gains_s[k],
                "views_s": times[k] - gains_s[k], "union": acc["union"],
                "fallbacks": acc["fallbacks"], "decision": d}

    new = timed_decisions("cholesky")
    ref = timed_decisions("lu")  # the LU form of the same determinants, same run
    d = new["decision"]
    if not np.allclose(d.gains, ref["decision"].gains, rtol=1e-9, atol=1e-9):
        raise SystemExit("bench_planner: the Cholesky and LU gains differ")
    return {"decision_s": new["decision_s"], "decision_s_all": new["decision_s_all"],
            "gains_s": new["gains_s"], "views_s": new["views_s"],
            "decision_s_lu": ref["decision_s"], "gains_s_lu": ref["gains_s"],
            "gains_ratio_lu": ref["gains_s"] / new["gains_s"],
            "lu_fallbacks": new["fallbacks"], "n_candidates": len(d.candidates),
            "mesh_nodes": model.mesh.N, "objects": len(model.objects),
            "union_nodes": new["union"], "chosen": d.chosen.label}


def _run(name: str, out: Path, sensing: str | None) -> None:
    """``angprof run SCENARIO --no-frames`` into ``out`` (a subprocess, as a user runs it)."""
    cmd = [sys.executable, "-m", "sim.cli", "run", str(ROOT / "scenarios" / f"{name}.toml"),
           "--out", str(out), "--no-frames", "--no-progress"]
    if sensing:
        cmd += ["--sensing", sensing]
    subprocess.run(cmd, check=True, cwd=ROOT)


def _summary(d: Path, name: str) -> dict | None:
    """The summary of a complete run of scenario ``name`` in ``d`` (None: none there)."""
    f = d / "summary.json"
    if not f.exists():
        return None
    s = json.loads(f.read_text())
    if s.get("scenario") != name:
        raise SystemExit(f"bench_planner: {f}: a run of {s.get('scenario')!r}, not {name!r}")
    return s if s.get("complete") and s.get("coverage") else None


def _sensing(d: Path) -> str | None:
    f = d / "scenario.resolved.json"
    return json.loads(f.read_text()).get("sensing") if f.exists() else None


def _fidelity(s: dict) -> dict:
    """Scores of a run's fused profiles on their covered nodes (``summary.json`` ``objects``)."""
    objs = {n: o for n, o in (s.get("objects") or {}).items() if o.get("nodes_scored")}
    w = np.array([o["nodes_scored"] for o in objs.values()], dtype=float)
    out: dict = {n: {k: o[k] for k in ("rmse_rel", "within_2sigma", "nees")}
                 for n, o in objs.items()}
    if w.sum() > 0:
        for k in ("within_2sigma", "nees"):
            out[f"pooled_{k}"] = float(np.dot(w, [o[k] for o in objs.values()]) / w.sum())
    return out


def _coverage(runs: Path, reuse_only: bool, sensing: str | None) -> dict:
    """Realised coverage of the five scenarios' runs (run where missing), and predictions."""
    out: dict = {}
    pred = {}
    for name in SCENARIOS:
        plan = plan_run(load_scenario(ROOT / "scenarios" / f"{name}.toml"))
        c0 = time.process_time()
        p = predict_missions(plan)
        pred[name] = p
        out[f"predicted_coverage_{name}"] = p.coverage_sum
        out[f"predict_s_{name}"] = time.process_time() - c0
    for key, (a, b) in RATIOS.items():
        out[f"predicted_coverage_ratio_{key}"] = pred[a].coverage_sum / pred[b].coverage_sum
    out["predicted_band_overlap"] = pred["adaptive_two_uavs"].band_overlap()
    real, sources = {}, {}
    for name in SCENARIOS:
        d = runs / name
        s = _summary(d, name)
        if s is None and not reuse_only:
            w0 = time.perf_counter()
            _run(name, d, sensing)
            out[f"run_wall_s_{name}"] = time.perf_counter() - w0
            s = _summary(d, name)
        if s is None:
            continue
        real[name] = s
        sources[name] = {"dir": d.name, "sensing": _sensing(d), "sim_s": s.get("sim_s")}
        out[f"coverage_{name}"] = float(sum(s["coverage"].values()))
        out[f"fidelity_{name}"] = _fidelity(s)
        out[f"prediction_error_{name}"] = pred[name].coverage_sum / out[f"coverage_{name}"] - 1
    for key, (a, b) in RATIOS.items():
        if a in real and b in real and out[f"coverage_{b}"] > 0:
            out[f"coverage_ratio_{key}"] = out[f"coverage_{a}"] / out[f"coverage_{b}"]
    if "adaptive_two_uavs" in real:
        model = PlanningModel(plan_run(load_scenario(ROOT / "scenarios" /
                                                     "adaptive_two_uavs.toml")))
        s = real["adaptive_two_uavs"]
        out["band_overlap"] = run_band_overlap(model, s.get("decisions") or [])
        out["intentions"] = (s.get("network") or {}).get("intentions")
        out["revisions"] = sum(d.get("reason") == "revise" for d in s.get("decisions") or [])
    out["runs"] = sources
    out["missing_runs"] = [n for n in SCENARIOS if n not in real]
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true", help="print one JSON object last")
    ap.add_argument("--quick", action="store_true", help="decision timing only")
    ap.add_argument("--repeat", type=int, default=3, help="decisions timed (3)")
    ap.add_argument("--runs", type=Path,
                    help="directory of run directories named by scenario: complete runs there "
                         "are reused, missing ones are run into it (default: a temporary one)")
    ap.add_argument("--reuse-only", action="store_true",
                    help="never start a run: report the complete runs found under --runs")
    ap.add_argument("--sensing", choices=("windows", "full_frame", "analytic"),
                    help="sensing of the runs started (default: the scenarios')")
    args = ap.parse_args()
    if args.reuse_only and args.runs is None:
        ap.error("--reuse-only needs --runs DIR")
    res = _decision(max(1, args.repeat))
    if not args.quick:
        if args.runs is not None:
            res.update(_coverage(args.runs, args.reuse_only, args.sensing))
        else:
            with tempfile.TemporaryDirectory(prefix="bench_planner-") as tmp:
                res.update(_coverage(Path(tmp), False, args.sensing))
    for k, v in res.items():
        if not args.json:
            print(f"{k:36s} {v}")
    if args.json:
        print(json.dumps(res))


if __name__ == "__main__":
    main()
