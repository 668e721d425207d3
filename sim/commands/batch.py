"""``angprof batch SWEEP.toml``: every run of a sweep on a local pool or a Dask cluster."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from sim.errors import SimError


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``batch``."""
    p = subparsers.add_parser(
        "batch",
        help="run a parameter sweep (local process pool or Dask cluster), resumable",
        description="Expand a sweep file (base scenario, grid / zip of values at scenario key "
        "paths, seeds derived from the sweep seed) and validate every run, then run them on a "
        "local process pool or a Dask scheduler. Results go to OUT/results.sqlite (a row per "
        "run) with CSV (and Parquet if pyarrow is installed) exports, each run's directory to "
        "OUT/runs/KEY/, plots and OUT/report.html. Running it again skips the runs already "
        "complete. Exit status 0 when every run is complete, 1 when some failed, 2 on bad input.",
    )
    p.add_argument("sweep", type=Path, help="sweep TOML file")
    p.add_argument("--out", type=Path, default=None,
                   help="batch folder (default: batches/NAME)")
    p.add_argument("--workers", type=int, default=None,
                   help="local worker processes (default: the number of cores)")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="run on this Dask scheduler (tcp://HOST:PORT) instead of a local pool")
    p.add_argument("--threads", type=int, default=None,
                   help="renderer / numba / OpenCV threads per run (default: the worker's share "
                   "of its cores)")
    p.add_argument("--dry-run", action="store_true",
                   help="expand and validate the sweep, list the runs, run nothing")
    p.add_argument("--no-report", action="store_true", help="no plots and report.html")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    from sim.batch.execution import DATABASE, run_batch
    from sim.batch.report import write_report
    from sim.batch.store import ResultStore
    from sim.batch.sweep import expand

    if args.workers is not None and args.workers < 1:
        raise SimError(f"--workers: expected an integer >= 1, got {args.workers}")
    if args.threads is not None and args.threads < 1:
        raise SimError(f"--threads: expected an integer >= 1, got {args.threads}")
    if args.scheduler is not None and "://" not in args.scheduler:
        raise SimError(f"--scheduler: expected an address such as tcp://HOST:8786, got "
                       f"{args.scheduler!r}")
    plan = expand(args.sweep)
    out = args.out or Path("batches") / plan.name
    if args.dry_run:
        for r in plan.runs:
            print(f"{r.index:>4} {r.key} seed {r.seed:>10} {r.params}")
        print(f"{len(plan.runs)} runs, all valid")
        return 0
    summary = run_batch(plan, out, workers=args.workers, scheduler=args.scheduler,
                        threads=args.threads,
                        progress=not args.no_progress and sys.stderr.isatty())
    keys = [r.key for r in plan.runs]
    with ResultStore(out / DATABASE) as store:
        csv = store.export_csv(out / "results.csv", keys)
        parquet = store.export_parquet(out / "results.parquet", keys)
        failed = [r for r in store.runs(keys) if r["status"] != "complete"]
    if not args.no_report:
        print(f"report: {write_report(out, keys)}")
    print(f"results: {out / DATABASE}, {csv}" + (f", {parquet}" if parquet else ""))
    for r in failed:
        first = (r["error"] or "").splitlines()[0] if r["error"] else r["status"]
        print(f"failed: run {r['idx']} {r['key']} {r['params']}: {first}")
    print(f"{summary.total} runs: {summary.complete} complete ({summary.skipped} already), "
          f"{summary.failed} failed, {summary.wall_s:.1f} s")
    return 0 if summary.ok else 1
