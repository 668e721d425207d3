"""Benchmark of whole runs (scenario runner issue): quick and paper_field, frames not saved.

For each scenario: wall time, simulated seconds per wall second (``rt_factor``), frames per
second and a breakdown by stage (vehicle dynamics, the camera chain's render / remap / isp /
demosaic / segment / observe, fusion, network, recording). The runs use the scenario files as
shipped (their documented trigger rates: paper_field's UAV camera 10 Hz, UGV camera 5 Hz) with
no run directory observers, so the figures are the simulation itself.

Usage::

    python benchmarks/bench_run.py [--json] [--duration S] [--only NAME]

With ``--json`` the last line printed is one JSON object: ``{"quick": {...}, "paper_field":
{...}}``, each with ``rt_factor``, ``fps``, ``wall_s``, ``sim_s``, ``frames``, ``stage_s``
and ``device`` (the GL renderer).
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

from sim.plan import plan_run
from sim.runner import Runner
from sim.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[1]


def bench(name: str, duration: float | None) -> dict:
    """Run one shipped scenario and return its figures."""
    sc = load_scenario(ROOT / "scenarios" / f"{name}.toml")
    t0 = time.perf_counter()
    runner = Runner(plan_run(sc), [], keep_images=False)
    build_s = time.perf_counter() - t0
    try:
        res = runner.run(duration)
    finally:
        device = runner.scene.renderer_string
        runner.close()
    return {
        "sim_s": res.sim_s,
        "wall_s": res.wall_s,
        "build_s": build_s,
        "rt_factor": res.sim_s / res.wall_s,
        "frames": res.frames,
        "fps": res.frames / res.wall_s,
        "stage_s": res.stage_s,
        "stage_ms_per_frame": {k: 1e3 * v / max(res.frames, 1) for k, v in res.stage_s.items()},
        "device": device,
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--json", action="store_true", help="print one JSON object last")
    ap.add_argument("--duration", type=float, default=None,
                    help="simulated seconds per scenario (default: the scenario's own)")
    ap.add_argument("--only", choices=("quick", "paper_field"), default=None)
    args = ap.parse_args(argv)
    out = {}
    load = os.getloadavg()[0]
    for name in ("quick", "paper_field"):
        if args.only and name != args.only:
            continue
        r = bench(name, args.duration)
        out[name] = r
        print(f"{name:12s} sim {r['sim_s']:7.1f} s  wall {r['wall_s']:7.1f} s  "
              f"rt {r['rt_factor']:6.2f}x  {r['fps']:6.1f} frames/s", flush=True)
        for k, v in r["stage_ms_per_frame"].items():
            print(f"    {k:10s} {v:8.2f} ms/frame")
    out["load_avg_1min"] = [load, os.getloadavg()[0]]
    if args.json:
        print(json.dumps(out))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
