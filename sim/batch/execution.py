"""Run an expanded sweep on a local process pool or a Dask cluster, with resume.

The caller's process owns the batch folder and the results database; workers only compute
(:func:`sim.batch.runone.execute`) and send their run directory back as bytes. For each run:

1. skipped when the database says ``complete`` and its folder exists (resume);
2. marked ``running`` (with its attempt count) when handed to a worker;
3. when it comes back, its files are written to ``runs/.partial-KEY`` and renamed to
   ``runs/KEY``, then the row becomes ``complete`` or ``failed`` in one transaction.

So a batch killed at any point (kill -9 included) leaves nothing marked complete that is not on
disk; rows left ``running`` are run again on resume. A worker process that dies (killed,
crashed) breaks the local pool: the runs it held go back to the queue of a new pool, once; a
run lost twice is recorded as failed. On Dask the scheduler reschedules a lost worker's tasks
itself (``distributed.scheduler.allowed-failures``) and a run it gives up on is recorded failed.
"""

from __future__ import annotations

import multiprocessing
import os
import shutil
import time
from collections import deque
from collections.abc import Callable
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from sim.batch.errors import BatchError
from sim.batch.resolve import scenario_toml
from sim.batch.runone import RunOutcome, RunTask, configure_worker, execute, thread_share
from sim.batch.store import ResultStore
from sim.batch.sweep import RunSpec, SweepPlan

#: Times a run may be lost with its worker before it is recorded as failed.
MAX_LOST = 2
#: Name of the results database in a batch folder.
DATABASE = "results.sqlite"


@dataclass(frozen=True)
class BatchSummary:
    """What a batch did."""

    out: Path
    total: int
    skipped: int
    complete: int
    failed: int
    wall_s: float

    @property
    def ok(self) -> bool:
        """Every run complete."""
        return self.complete == self.total


class Progress:
    """A tqdm bar over runs: done (complete + failed), with failed and running counts; ETA."""

    def __init__(self, total: int, initial: int, enabled: bool, file: Any = None) -> None:
        from tqdm import tqdm

        self.bar = tqdm(total=total, initial=initial, unit="run", disable=not enabled,
                        dynamic_ncols=True, desc="batch", file=file)
        self.failed = 0
        self.running = 0
        self.update(0)

    def update(self, done: int = 0) -> None:
        """Advance by ``done`` finished runs and refresh the counts."""
        self.bar.set_postfix(failed=self.failed, running=self.running, refresh=False)
        self.bar.update(done)

    def close(self) -> None:
        """Close the bar."""
        self.bar.close()


def _task(spec: RunSpec, save_frames: bool, threads: int | None) -> RunTask:
    return RunTask(key=spec.key, name=spec.scenario.name, toml=scenario_toml(spec.scenario),
                   save_frames=save_frames, threads=threads)


def _write_run(out: Path, outcome: RunOutcome) -> str | None:
    """Put a run's files in ``runs/KEY`` (atomically replacing an older attempt)."""
    if not outcome.files:
        return None
    runs = out / "runs"
    partial = runs / f".partial-{outcome.key}"
    final = runs / outcome.key
    shutil.rmtree(partial, ignore_errors=True)
    for rel, data in outcome.files.items():
        p = partial / rel
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_bytes(data)
    if final.exists():
        shutil.rmtree(final)
    os.replace(partial, final)
    return str(final.relative_to(out))


def _finish(out: Path, store: ResultStore, outcome: RunOutcome, progress: Progress) -> None:
    run_dir = _write_run(out, outcome)
    if outcome.status == "complete" and run_dir is None:
        outcome.status, outcome.error = "failed", "the run wrote no files"
    store.record(outcome, run_dir)
    progress.running -= 1
    progress.failed += outcome.status != "complete"
    progress.update(1)


def _lost(key: str, why: str) -> RunOutcome:
    return RunOutcome(key=key, status="failed", error=why)


def _top_up(pool: ProcessPoolExecutor, queue: deque, running: dict[Any, RunTask], workers: int,
            store: ResultStore, progress: Progress) -> None:
    """Hand out runs until each worker holds one."""
    while queue and len(running) < workers:
        task = queue[0]
        fut = pool.submit(execute, task)
        queue.popleft()
        running[fut] = task
        store.mark_running(task.key)
        progress.running += 1
        progress.update(0)


def _run_pool(todo: list[RunTask], workers: int, threads: int, finish: Callable,
              store: ResultStore, progress: Progress) -> None:
    queue = deque(todo)
    lost: dict[str, int] = {}
    ctx = multiprocessing.get_context("spawn")  # a fresh interpreter: no inherited GL or threads
    while queue:
        with ProcessPoolExecutor(max_workers=workers, mp_context=ctx,
                                 initializer=configure_worker, initargs=(threads,)) as pool:
            running: dict[Any, RunTask] = {}
            back: list[RunOutcome] = []  # returned, not yet written
            try:
                while queue or running:
                    _top_up(pool, queue, running, workers, store, progress)
                    done, _ = wait(running, return_when=FIRST_COMPLETED)
                    for fut in done:
                        task = running[fut]
                        try:
                            outcome = fut.result()
                        except BrokenProcessPool:  # a worker died: handled below
                            raise
                        except Exception as exc:  # e.g. an outcome that cannot be sent back
                            outcome = _lost(task.key, f"the worker could not return the run: "
                                            f"{exc!r}")
                        del running[fut]
                        back.append(outcome)
                    # the freed worker gets its next run before the files are written
                    _top_up(pool, queue, running, workers, store, progress)
                    while back:
                        finish(back.pop(0))
            except BrokenProcessPool:
                while back:
                    finish(back.pop(0))
                for fut, task in running.items():
                    if fut.done() and not fut.cancelled() and fut.exception() is None:
                        finish(fut.result())  # finished before the pool broke
                        continue
                    lost[task.key] = lost.get(task.key, 0) + 1
                    if lost[task.key] >= MAX_LOST:
                        finish(_lost(task.key, f"its worker process died {MAX_LOST} times "
                                     "(killed, or crashed)"))
                    else:
                        progress.running -= 1
                        store.mark_pending(task.key)
                        queue.appendleft(task)
                progress.update(0)


def _run_dask(todo: list[RunTask], scheduler: Any, threads: int | None, finish: Callable,
              store: ResultStore, progress: Progress) -> None:
    try:
        from distributed import Client, as_completed
    except ImportError as exc:  # pragma: no cover - depends on the installation
        raise BatchError("--scheduler needs dask.distributed: pip install 'angprof[cluster]'"
                         ) from exc
    own = not hasattr(scheduler, "submit")
    try:
        client = Client(scheduler, timeout="20s") if own else scheduler
    except (OSError, TimeoutError, ValueError) as exc:
        raise BatchError(f"--scheduler {scheduler}: cannot reach the Dask scheduler: {exc}"
                         ) from None
    try:
        from sim.batch.cluster import setup_workers

        setup_workers(client, threads)
        futures = {}
        for task in todo:
            store.mark_running(task.key)
            progress.running += 1
            futures[client.submit(execute, task, key=f"angprof-run-{task.key}", pure=False,
                                  retries=0)] = task
        progress.update(0)
        for fut in as_completed(futures):
            task = futures[fut]
            try:
                finish(fut.result())
            except Exception as exc:  # KilledWorker, lost scheduler: recorded, batch goes on
                finish(_lost(task.key, f"Dask could not run it: {exc!r}"))
    finally:
        if own:
            client.close()


def longest_first(specs: list[RunSpec]) -> list[RunSpec]:
    """The runs in the order they are handed out: the longest first (simulated duration, then
    vehicles), ties in sweep order, so that no long run is left to finish alone at the end."""
    return sorted(specs, key=lambda r: (-r.scenario.duration, -len(r.scenario.vehicles)))


def _is_done(store: ResultStore, out: Path, key: str) -> bool:
    return store.status(key) == "complete" and (out / "runs" / key / "summary.json").is_file()


def run_batch(
    plan: SweepPlan,
    out: str | Path,
    *,
    workers: int | None = None,
    scheduler: Any = None,
    threads: int | None = None,
    progress: bool = False,
) -> BatchSummary:
    """Run (or resume) every run of an expanded sweep.

    Parameters
    ----------
    plan : SweepPlan
        From :func:`sim.batch.sweep.expand`.
    out : path-like
        Batch folder: ``results.sqlite`` and ``runs/KEY/`` per run.
    workers : int, optional
        Local worker processes (default: the number of cores). Ignored with ``scheduler``.
    scheduler : str or distributed.Client, optional
        A Dask scheduler address (``tcp://HOST:PORT``) or a client: run there instead.
    threads : int, optional
        Threads per run (renderer, numba, OpenCV); default the worker's share of its cores.
    progress : bool
        Show the progress bar.

    Returns
    -------
    BatchSummary
    """
    out = Path(out)
    workers = workers or os.cpu_count() or 1
    if workers < 1:
        raise BatchError(f"--workers: expected an integer >= 1, got {workers}")
    if threads is not None and threads < 1:
        raise BatchError(f"--threads: expected an integer >= 1, got {threads}")
    try:
        (out / "runs").mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise BatchError(f"{out}: cannot create the batch folder: {exc}") from None
    t0 = time.perf_counter()
    keys = [r.key for r in plan.runs]
    with ResultStore(out / DATABASE) as store:
        store.set_meta(sweep=plan.name, sweep_file=str(plan.path), swept=list(plan.sweep.swept),
                       version=plan.version)
        store.add_runs(plan.runs, plan.sweep.swept, plan.version)
        todo_specs = [r for r in plan.runs if not _is_done(store, out, r.key)]
        skipped = len(plan.runs) - len(todo_specs)
        bar = Progress(len(plan.runs), skipped, progress)
        try:
            if todo_specs:
                share = threads if threads is not None else (
                    None if scheduler is not None else thread_share(workers))
                todo = [_task(r, plan.sweep.save_frames, share)
                        for r in longest_first(todo_specs)]

                def finish(outcome: RunOutcome) -> None:
                    _finish(out, store, outcome, bar)

                if scheduler is not None:
                    _run_dask(todo, scheduler, share, finish, store, bar)
                else:
                    _run_pool(todo, min(workers, len(todo)), share or 1, finish, store, bar)
        finally:
            bar.close()
        counts = store.counts(keys)
    return BatchSummary(out=out, total=len(keys), skipped=skipped, complete=counts["complete"],
                        failed=counts["failed"], wall_s=time.perf_counter() - t0)
