"""Benchmark of ``angprof batch``: pool speed-up, against a shell loop, Dask overhead, resume.

    python benchmarks/bench_batch.py [--runs 8] [--duration 10] [--repeat 3] [--json]

Figures (every one from commands run here, one after the other, on the same machine):

* ``speedup_2_workers``: wall time of ``angprof batch --workers 1`` over ``--workers 2`` on
  ``--runs`` runs of ``scenarios/quick.toml`` (target >= 1.7 on 2 cores);
* ``batch_vs_loop``: a sequential shell loop (bash ``for``) of ``angprof run`` over the same
  resolved scenarios, with default threading, over ``angprof batch --workers 2`` (>= 1.15);
* ``dask_overhead``: ``angprof batch --scheduler`` on a Dask ``LocalCluster`` of 2 worker
  processes (started beforehand) over the pool's time, minus 1 (target <= 0.10);
* ``resume_skip_s``: ``angprof batch`` again on the finished folder (it only checks and skips).

One round measures 1 worker, 2 workers and a fresh Dask cluster one after the other; with
``--repeat N`` (3) the ratios are the medians of the N rounds' ratios (``*_rounds`` lists each
round's), the times the medians of the rounds' times. On this 2-core machine, idle, one round's
``speedup_2_workers`` ranged 1.49-1.99 and its ``dask_overhead`` -0.15-+0.17 over four rounds,
more than the targets' margins, hence the rounds.

Each time includes the command's start-up (interpreter, imports, sweep expansion) and, for the
pool, the start of its worker processes; the Dask cluster is started before its timed command
(a cluster is a service that outlives a batch; ``dask_cluster_start_s`` gives its start-up).
The CPU time of the child processes is reported beside each wall time (for Dask: the command's
and the cluster's: its scheduler in this process, its nannies and workers through psutil;
``dask_cpu_overhead`` compares it with the pool's). On a machine shared with other work the
wall-clock ratios say little: run it on an idle machine for the real figures.

To explain the ratios, each batch's results database gives a timeline (``timeline``): per
configuration, the time from the command's start to its first run's start (``lead_s``:
interpreter, imports, sweep expansion, worker start), from the last run's end to the command's
end (``tail_s``), the runs' CPU time (``run_cpu_s``: all threads of the worker process), the
extra CPU of each worker's first run over the later runs' mean (``warmup_cpu_s``: imports, GL
and numba start in that process) and, per worker, the span from its first run's start to its
last run's end (``worker_spans_s``) and the part of it between its runs (``worker_gaps_s``:
the run's return, the next run's hand-out).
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


def _cluster_cpu() -> float:
    """CPU s (user + system) of this process (the scheduler of a ``LocalCluster`` runs in it)
    and of its live descendants (the cluster's nannies and workers)."""
    import psutil

    total = time.process_time()
    for p in psutil.Process().children(recursive=True):
        try:
            t = p.cpu_times()
        except psutil.Error:
            continue
        total += t.user + t.system
    return total


def _timeline(out: Path, t_start: float, t_end: float) -> dict[str, object]:
    """Where a batch's wall time went, from its results database (see the module notes)."""
    import sqlite3

    with sqlite3.connect(out / "results.sqlite") as db:
        rows = db.execute("SELECT worker, wall_s, cpu_s, finished FROM runs "
                          "WHERE status = 'complete' ORDER BY finished").fetchall()
    if not rows:
        return {}
    per: dict[str, list[tuple[float, float, float]]] = {}
    for worker, wall, cpu, fin in rows:
        per.setdefault(worker, []).append((fin - wall, fin, cpu))
    firsts = [min(r)[2] for r in per.values()]
    later = [x[2] for r in per.values() for x in sorted(r)[1:]]
    mean_later = sum(later) / len(later) if later else float("nan")
    return {
        "lead_s": round(min(b for r in per.values() for b, _, _ in r) - t_start, 2),
        "tail_s": round(t_end - max(f for _, _, _, f in rows), 2),
        "run_cpu_s": round(sum(r[2] for r in rows), 2),
        "later_run_cpu_s": round(mean_later, 3),
        "warmup_cpu_s": [round(f - mean_later, 2) for f in firsts],
        "worker_spans_s": [round(max(f for _, f, _ in r) - min(b for b, _, _ in r), 2)
                           for r in per.values()],
        "worker_gaps_s": [round(max(f for _, f, _ in r) - min(b for b, _, _ in r)
                                - sum(f - b for b, f, _ in r), 2) for r in per.values()],
        "runs_per_worker": [len(r) for r in per.values()],
    }


def _median(values: list[float]) -> float:
    import statistics

    return float(statistics.median(values))


def _dask_round(timed_batch, name: str) -> dict[str, float]:
    """The sweep on a fresh 2-worker ``LocalCluster`` (its start not timed); {} without Dask."""
    try:
        from distributed import LocalCluster
    except ImportError:
        return {}
    t0 = time.perf_counter()
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                      host="127.0.0.1", dashboard_address=None) as cluster:
        start = time.perf_counter() - t0
        before = _cluster_cpu()
        td, cd = timed_batch(name, "--scheduler", cluster.scheduler_address)
        cd += _cluster_cpu() - before
    return {"dask_s": td, "dask_cpu_s": cd, "dask_cluster_start_s": start}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=8, help="runs in the sweep (8)")
    ap.add_argument("--duration", type=float, default=10.0,
                    help="simulated seconds per run (10: the quick scenario as it is)")
    ap.add_argument("--repeat", type=int, default=3,
                    help="rounds of (1 worker, 2 workers, Dask); the ratios are the median of "
                         "the rounds' (3: one round's ratio varies by +-15 %% on this machine)")
    ap.add_argument("--json", action="store_true", help="last line: one JSON object")
    args = ap.parse_args()
    if args.repeat < 1:
        ap.error(f"--repeat must be >= 1; got {args.repeat}")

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
        timeline: dict[str, object] = {}

        def timed_batch(name: str, *extra: str) -> tuple[float, float]:
            t_start = time.time()
            wall, cpu = _timed([*batch, *extra, "--out", str(tmp / name)], env)
            timeline[name] = _timeline(tmp / name, t_start, time.time())
            return wall, cpu

        rounds: list[dict[str, float]] = []
        for i in range(args.repeat):
            # each round: the pool with 1 and 2 workers, then a fresh Dask cluster, one after
            # the other, so that the ratios compare configurations measured minutes apart
            suffix = "" if i == 0 else f"-{i}"
            t1, c1 = timed_batch(f"w1{suffix}", "--workers", "1")
            t2, c2 = timed_batch(f"w2{suffix}", "--workers", "2")
            rnd = {"workers_1_s": t1, "workers_1_cpu_s": c1, "workers_2_s": t2,
                   "workers_2_cpu_s": c2}
            rnd.update(_dask_round(timed_batch, f"dask{suffix}"))
            rounds.append(rnd)
        t1, c1, t2, c2 = (_median([r[k] for r in rounds]) for k in
                          ("workers_1_s", "workers_1_cpu_s", "workers_2_s", "workers_2_cpu_s"))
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
                   speedup_2_workers=round(_median([r["workers_1_s"] / r["workers_2_s"]
                                                    for r in rounds]), 3),
                   batch_vs_loop=round(t_loop / t2, 3), resume_skip_s=round(tr, 2),
                   repeat=args.repeat,
                   speedup_2_workers_rounds=[round(r["workers_1_s"] / r["workers_2_s"], 3)
                                             for r in rounds])
        if "dask_s" in rounds[0]:
            td, cd = (_median([r[k] for r in rounds]) for k in ("dask_s", "dask_cpu_s"))
            fig.update(dask_cluster_start_s=round(_median([r["dask_cluster_start_s"]
                                                           for r in rounds]), 2),
                       dask_s=round(td, 2), dask_cpu_s=round(cd, 2),
                       dask_overhead=round(_median([r["dask_s"] / r["workers_2_s"] - 1
                                                    for r in rounds]), 3),
                       dask_cpu_overhead=round(_median([r["dask_cpu_s"] / r["workers_2_cpu_s"] - 1
                                                        for r in rounds]), 3),
                       dask_overhead_rounds=[round(r["dask_s"] / r["workers_2_s"] - 1, 3)
                                             for r in rounds])
        else:
            fig["dask_overhead"] = None
        fig["timeline"] = timeline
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
