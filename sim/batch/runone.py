"""One run of a batch, as a worker process executes it, and the per-worker thread budget.

:func:`execute` is what a pool or Dask worker calls: it writes the run's resolved scenario as
TOML into a scratch folder of the worker, runs it there (:func:`run_scenario_file`, the one call
site of :func:`sim.run.run_scenario` for batch and golden), and returns the run directory's files
as bytes with the figures the results database keeps. So workers need no shared filesystem: the
results come back through the pool or Dask, and the caller writes them.

Each worker process owns its own GL context (the renderer is created in the run, inside the
process). A worker is set up once, before its first run (:func:`configure_worker`: the pool's
initializer, a Dask worker plugin): its share of the cores (:func:`configure_threads`:
llvmpipe's rasteriser threads, ``LP_NUM_THREADS``, read when the GL driver loads, numba's and
OpenCV's) and the C allocator's thresholds (:func:`configure_allocator`).
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os
import platform
import tempfile
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

#: Environment variables set to a worker's thread count before any heavy import.
THREAD_ENV = ("LP_NUM_THREADS", "NUMBA_NUM_THREADS", "OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS",
              "MKL_NUM_THREADS")
#: Metrics kept per object (``summary.json`` names).
METRICS = ("observations", "nodes_scored", "rmse_rel", "within_2sigma", "nees", "coverage")


def thread_share(workers: int, cores: int | None = None) -> int:
    """Threads for each of ``workers`` processes sharing ``cores`` (default: this machine's)."""
    cores = cores or os.cpu_count() or 1
    return max(1, cores // max(1, workers))


def configure_threads(threads: int) -> int:
    """Give this process ``threads`` renderer, numba and OpenCV threads; returns ``threads``.

    Call it before the first run in the process (a pool's initializer, a Dask worker's first
    task): ``LP_NUM_THREADS`` and ``NUMBA_NUM_THREADS`` only count before GL and numba start.
    Where numba or OpenCV are already loaded their thread counts are set directly.
    """
    import sys

    threads = max(1, int(threads))
    for name in THREAD_ENV:
        os.environ[name] = str(threads)
    if "numba" in sys.modules:
        import numba

        numba.set_num_threads(min(threads, numba.config.NUMBA_NUM_THREADS))
    import cv2

    cv2.setNumThreads(threads)
    return threads


#: glibc ``mallopt`` parameters (malloc.h) and the values a worker gives them.
_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3
#: Blocks below this are taken from the heap and reused (glibc's ceiling for its own dynamic
#: mmap threshold on 64-bit systems).
MMAP_THRESHOLD = 32 * 2**20
#: Free memory kept at the top of the heap before it is given back (twice the mmap threshold,
#: as glibc's dynamic rule keeps it).
TRIM_THRESHOLD = 2 * MMAP_THRESHOLD


def configure_allocator() -> bool:
    """Let glibc's allocator reuse freed blocks below 32 MiB in this process; True if it did.

    A run allocates and frees arrays of a few hundred KiB to a few MiB per frame (images, masks,
    windows). glibc's default thresholds adapt to that and keep such blocks for reuse. Any fixed
    setting turns that adaptation off: Dask's nanny starts its workers with
    ``MALLOC_TRIM_THRESHOLD_=65536`` (``distributed.nanny.pre-spawn-environ``), after which
    every block above 128 KiB is mapped from the kernel and page-faulted in anew (about
    400 000 page faults and 30-50 % more CPU per quick run). This sets the two thresholds to
    the values glibc's adaptation reaches (:data:`MMAP_THRESHOLD`, :data:`TRIM_THRESHOLD`), so
    a Dask worker and a pool worker allocate alike. Nothing on other C libraries.
    """
    if platform.system() != "Linux" or platform.libc_ver()[0] != "glibc":
        return False
    try:
        mallopt = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6").mallopt
    except (OSError, AttributeError):
        return False
    mallopt.argtypes, mallopt.restype = (ctypes.c_int, ctypes.c_int), ctypes.c_int
    return bool(mallopt(_M_MMAP_THRESHOLD, MMAP_THRESHOLD)
                and mallopt(_M_TRIM_THRESHOLD, TRIM_THRESHOLD))


def configure_worker(threads: int) -> int:
    """Set up a worker process before its first run: threads and allocator; returns ``threads``.

    The local pool's initializer and the Dask worker plugin
    (:class:`sim.batch.cluster.WorkerSetup`) both call it, so the two kinds of worker run alike.
    """
    configure_allocator()
    return configure_threads(threads)


def run_scenario_file(path: str | os.PathLike, out: str | os.PathLike,
                      save_frames: bool = False) -> dict[str, Any]:
    """Run a scenario file into a run directory; returns its ``summary.json``.

    The one place batch and golden call :func:`sim.run.run_scenario`.
    """
    from sim.run import run_scenario

    summary, _ = run_scenario(path, out=out, save_frames=save_frames, progress=False)
    return summary


@dataclass(frozen=True)
class RunTask:
    """What a worker needs for one run (picklable, no paths of the caller's machine)."""

    key: str
    name: str
    toml: str
    save_frames: bool = False
    threads: int | None = None


@dataclass
class RunOutcome:
    """What a worker sends back for one run.

    Attributes
    ----------
    status : str
        ``complete`` or ``failed``.
    wall_s, cpu_s : float
        Wall time of the run in the worker, and the CPU time of the worker process meanwhile
        (all its threads: renderer, develop thread, numba).
    threads : int or None
        The renderer / numba / OpenCV thread count the worker ran with.
    files : dict of str to bytes
        The run directory, by path relative to it.
    objects : dict
        Object id -> the metrics of :data:`METRICS` (None where the run has none).
    """

    key: str
    status: str
    error: str | None = None
    wall_s: float = 0.0
    cpu_s: float | None = None
    frames: int | None = None
    sim_s: float | None = None
    objects: dict[str, dict[str, Any]] = field(default_factory=dict)
    files: dict[str, bytes] = field(default_factory=dict)
    worker: str = ""
    threads: int | None = None


def _metrics(run_dir: Path, summary: dict[str, Any]) -> dict[str, dict[str, Any]]:
    out = {}
    for name, o in (summary.get("objects") or {}).items():
        out[name] = {k: o.get(k) for k in METRICS}  # coverage: sim.evaluate's, per object
    return out


def execute(task: RunTask) -> RunOutcome:
    """Run one task in this process; never raises for a failing run (the outcome says why)."""
    import socket

    if task.threads is not None:
        configure_threads(task.threads)
    worker = f"{socket.gethostname()}:{os.getpid()}"
    threads = int(os.environ["LP_NUM_THREADS"]) if "LP_NUM_THREADS" in os.environ else None
    t0, c0 = time.perf_counter(), time.process_time()
    with tempfile.TemporaryDirectory(prefix=f"angprof-{task.key}-") as scratch:
        path = Path(scratch) / f"{task.name}.toml"
        path.write_text(task.toml, encoding="utf-8")
        run_dir = Path(scratch) / "run"
        try:
            summary = run_scenario_file(path, run_dir, save_frames=task.save_frames)
        except Exception as exc:  # a failed run is recorded, it does not stop the batch
            tail = "".join(traceback.format_exception(exc)[-3:]).strip()
            files = _files(run_dir)
            return RunOutcome(key=task.key, status="failed", error=f"{exc!r}\n{tail}",
                              wall_s=time.perf_counter() - t0,
                              cpu_s=time.process_time() - c0, files=files, worker=worker,
                              threads=threads)
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
        ok = bool(summary.get("complete"))
        return RunOutcome(
            key=task.key, status="complete" if ok else "failed",
            error=None if ok else f"run incomplete: {summary.get('reason', 'no reason given')}",
            wall_s=wall, cpu_s=cpu, frames=summary.get("frames"), sim_s=summary.get("sim_s"),
            objects=_metrics(run_dir, summary), files=_files(run_dir), worker=worker,
            threads=threads)


def _files(run_dir: Path) -> dict[str, bytes]:
    if not run_dir.is_dir():
        return {}
    return {str(p.relative_to(run_dir)): p.read_bytes()
            for p in sorted(run_dir.rglob("*")) if p.is_file()}
