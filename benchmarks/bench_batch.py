"""Benchmark of ``angprof batch``: pool speed-up, against a shell loop, Dask overhead, resume.

    python benchmarks/bench_batch.py [--runs 8] [--duration 10] [--json]

Figures (every one from commands run here, one after the other, on the same machine):

* ``speedup_2_workers``: wall time of ``angprof batch --workers 1`` over ``--workers 2`` on
  ``--runs`` runs of ``scenarios/quick.toml`` (target >= 1.7 on 2 cores);
* ``batch_vs_loop``: a sequential shell loop (bash ``for``) of ``angprof run`` over the same
  resolved scenarios, with default threading, over ``angprof batch --workers 2`` (>= 1.15);
* ``dask_overhead``: ``angprof batch --scheduler`` on a Dask ``LocalCluster`` of 2 worker
  processes (started beforehand) over the pool's time, minus 1 (target <= 0.10);
* ``resume_skip_s``: ``angprof batch`` again on the finished folder (it only checks and skips).

Each time includes the command's start-up (interpreter, imports, sweep expansion). The CPU time of
the child processes is reported beside each wall time. On a machine shared with other work the
wall-clock ratios say little: run it on an idle machine for the real figures.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def _timed(cmd: list[str], env: dict[str, str]) -> tuple[float, float]:
    """(wall s, CPU s of the children) of one command, which must succeed."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    done = subprocess.run(cmd, env=env, cwd=ROOT, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if done.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)} failed ({done.returncode}):\n{done.stderr[-2000:]}")
    return wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=8, help="runs in the sweep (8)")
    ap.add_argument("--duration", type=float, default=10.0,
                    help="simulated seconds per run (10: the quick scenario as it is)")
    ap.add_argument("--json", action="store_true", help="last line: one JSON object")
    args = ap.parse_args()

    from sim.batch.resolve import scenario_toml
    from sim.batch.sweep import expand

    py = sys.executable
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    cli = [py, "-m", "sim.cli"]
    fig: dict[str, object] = {"runs": args.runs, "duration_s": args.duration,
                              "cores": os.cpu_count(), "load_avg_1min": os.getloadavg()[0]}
    with tempfile.TemporaryDirectory(prefix="bench-batch-") as tmp:
        tmp = Path(tmp)
        sweep = tmp / "bench.toml"
        sweep.write_text(f'base = "{(ROOT / "scenarios" / "quick.toml").as_posix()}"\nseed = 1\n'
                         f"replicates = {args.runs}\n[set]\nduration = {args.duration}\n")
        plan = expand(sweep)
        batch = [*cli, "batch", str(sweep), "--no-progress", "--no-report"]
        t1, c1 = _timed([*batch, "--workers", "1", "--out", str(tmp / "w1")], env)
        t2, c2 = _timed([*batch, "--workers", "2", "--out", str(tmp / "w2")], env)
        tr, _ = _timed([*batch, "--workers", "2", "--out", str(tmp / "w2")], env)
        loop_dir = tmp / "loop"
        loop_dir.mkdir()
        for r in plan.runs:
            (loop_dir / f"{r.key}.toml").write_text(scenario_toml(r.scenario))
        loop = ('for f in "$0"/*.toml; do "$1" -m sim.cli run "$f" --out "${f%.toml}" '
                '--no-frames --no-progress > /dev/null || exit 1; done')
        t_loop, c_loop = _timed(["bash", "-c", loop, str(loop_dir), py], env)
        fig.update(workers_1_s=round(t1, 2), workers_1_cpu_s=round(c1, 2),
                   workers_2_s=round(t2, 2), workers_2_cpu_s=round(c2, 2),
                   loop_s=round(t_loop, 2), loop_cpu_s=round(c_loop, 2),
                   speedup_2_workers=round(t1 / t2, 3), batch_vs_loop=round(t_loop / t2, 3),
                   resume_skip_s=round(tr, 2))
        try:
            from distributed import LocalCluster
        except ImportError:
            fig["dask_overhead"] = None
        else:
            with LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                              host="127.0.0.1", dashboard_address=None) as cluster:
                td, _ = _timed([*batch, "--scheduler", cluster.scheduler_address, "--out",
                                str(tmp / "dask")], env)
            fig.update(dask_s=round(td, 2), dask_overhead=round(td / t2 - 1, 3))
    fig["note"] = ("wall-clock figures on a shared, loaded machine are not the real ones; rerun "
                   "on an idle machine") if fig["load_avg_1min"] > 0.5 * (os.cpu_count() or 1) \
        else "idle machine"
    if args.json:
        print(json.dumps(fig))
    else:
        for k, v in fig.items():
            print(f"{k:>20}: {v}")


if __name__ == "__main__":
    main()
