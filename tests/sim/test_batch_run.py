"""Batches end to end: local pool, Dask LocalCluster, failures, resume, kill -9 (slow)."""

from __future__ import annotations

import importlib.util
import os
import shutil
import signal
import sqlite3
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from sim.batch.execution import run_batch
from sim.batch.runone import THREAD_ENV, thread_share
from sim.batch.store import ResultStore
from sim.batch.sweep import expand
from sim.cli import main

ROOT = Path(__file__).resolve().parents[2]
TINY = ROOT / "scenarios" / "sweeps" / "tiny.toml"

pytestmark = pytest.mark.slow


def _small(tmp_path: Path, body: str = "", name: str = "small") -> Path:
    """The tiny sweep cut to its first rc value (2 runs)."""
    text = TINY.read_text().replace('base = "../quick.toml"',
                                    f'base = "{(ROOT / "scenarios" / "quick.toml").as_posix()}"')
    text = text.replace('"fusion.rc" = [0.05, 0.5]', '"fusion.rc" = [0.05]')
    p = tmp_path / f"{name}.toml"
    p.write_text(text + body)
    return p


def _stored_values(path: Path) -> dict[str, bytes]:
    """Every dataset of a profile file as (dtype, shape, raw bytes): equal means bit for bit."""
    import h5py

    out: dict[str, bytes] = {}

    def keep(name: str, obj) -> None:
        if isinstance(obj, h5py.Dataset):
            out[name] = (obj.dtype.str, obj.shape, obj[()].tobytes())

    with h5py.File(path, "r") as h:
        h.visititems(keep)
    assert out
    return out


def _rows(out: Path) -> list[dict]:
    with ResultStore(out / "results.sqlite") as st:
        return st.runs()


@pytest.fixture(scope="module")
def pool_batch(tmp_path_factory) -> Path:
    """The tiny sweep on a local pool of 2 workers, through the CLI."""
    out = tmp_path_factory.mktemp("pool") / "b"
    assert main(["batch", str(TINY), "--out", str(out), "--workers", "2", "--no-progress"]) == 0
    return out


def test_pool_batch_results(pool_batch):
    rows = _rows(pool_batch)
    plan = expand(TINY)
    assert {r["key"] for r in rows} == {r.key for r in plan.runs}
    assert all(r["status"] == "complete" and r["attempts"] == 1 for r in rows)
    assert len({r["worker"] for r in rows}) == 2  # both workers ran
    assert all(r["threads"] == thread_share(2) for r in rows)  # each its share of the cores
    for r in rows:
        d = pool_batch / r["run_dir"]
        assert (d / "summary.json").is_file() and (d / "profiles" / "cylinder_1_fused.h5").is_file()
        assert r["frames"] > 0 and r["wall_s"] > 0
    db = sqlite3.connect(pool_batch / "results.sqlite")
    n, rmse, cov = db.execute("SELECT COUNT(*), MIN(rmse_rel), MAX(coverage) FROM objects WHERE "
                              "object = 'cylinder_1'").fetchone()
    assert n == 4 and 0 < rmse < 1 and 0 < cov <= 1
    assert (pool_batch / "results.csv").read_text().count("\n") == 5
    if importlib.util.find_spec("pyarrow") is not None:
        assert (pool_batch / "results.parquet").is_file()
    html = (pool_batch / "report.html").read_text()
    assert html.count("data:image/png;base64,") == 4


def test_resume_skips_complete_runs(pool_batch):
    before = {p: p.stat().st_mtime_ns for p in pool_batch.glob("runs/*/summary.json")}
    summary = run_batch(expand(TINY), pool_batch, workers=2)
    assert summary.skipped == 4 and summary.complete == 4 and summary.ok
    assert {p: p.stat().st_mtime_ns for p in pool_batch.glob("runs/*/summary.json")} == before


def test_dask_cluster_gives_the_same_runs(pool_batch, tmp_path):
    """Runs on a Dask LocalCluster (2 worker processes, loopback), via --scheduler: a sweep that
    shares two runs with the pool's gives them the same keys and identical profiles (every
    stored value bit for bit, hence the same content digest), whatever the worker or the order.
    The HDF5 container's byte layout is not compared: libhdf5 places the same datasets at
    different file offsets from one process to another (seen once in a few runs)."""
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  host="127.0.0.1", dashboard_address=None) as cluster:
        out = tmp_path / "d"
        rc = main(["batch", str(_small(tmp_path)), "--out", str(out), "--scheduler",
                   cluster.scheduler_address, "--no-progress", "--no-report"])
    assert rc == 0
    rows = _rows(out)
    assert len(rows) == 2 and all(r["status"] == "complete" for r in rows)
    assert all(r["threads"] == thread_share(2) for r in rows)  # shared per host by the batch
    for r in rows:
        for f in (pool_batch / "runs" / r["key"] / "profiles").iterdir():
            assert _stored_values(out / "runs" / r["key"] / "profiles" / f.name) \
                == _stored_values(f)


def _lp_threads() -> str | None:
    """LP_NUM_THREADS of the process this runs in (a module function: client.run sends it by
    reference, whereas ``os.environ.get`` would carry the caller's environment along)."""
    return os.environ.get("LP_NUM_THREADS")


def _page_faults_of_1mib_arrays() -> int:
    """Minor page faults of allocating (and freeing) 200 written 1 MiB arrays here."""
    import resource

    import numpy as np

    f0 = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
    for _ in range(200):
        a = np.ones(2**17)
        del a
    return resource.getrusage(resource.RUSAGE_SELF).ru_minflt - f0


def test_dask_worker_plugin_sets_up_workers_now_and_later(monkeypatch):
    """The batch's worker plugin gives every Dask worker its thread share and the allocator
    setting, also a worker process started later (here: one that joins), which a one-off
    client.run would miss. Without it, Dask's MALLOC_TRIM_THRESHOLD_ makes each
    1 MiB array a fresh mapping (256 page faults)."""
    distributed = pytest.importorskip("distributed")
    import dask

    # the workers inherit this process's environment, which an earlier test in the same
    # process may have given a thread setting (a renderer's context, a pool initializer)
    for name in THREAD_ENV:
        monkeypatch.delenv(name, raising=False)

    from sim.batch.cluster import setup_workers

    with dask.config.set({"distributed.nanny.pre-spawn-environ.LP_NUM_THREADS": "7"}), \
            distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                     host="127.0.0.1", dashboard_address=None) as cluster, \
            distributed.Client(cluster) as client:
        assert set(client.run(_lp_threads).values()) == {"7"}
        assert min(client.run(_page_faults_of_1mib_arrays).values()) > 200 * 256 * 0.8
        setup_workers(client)
        share = str(thread_share(2))
        assert set(client.run(_lp_threads).values()) == {share}
        assert max(client.run(_page_faults_of_1mib_arrays).values()) < 200 * 256 * 0.1
        first = set(client.run(_lp_threads))
        cluster.scale(3)  # a worker process that joins later, with the cluster's environment
        client.wait_for_workers(3, timeout=120)
        now = client.run(_lp_threads)
        assert len(now) == 3
        assert {now[a] for a in first} == {share}  # set up once: unchanged
        assert {v for a, v in now.items() if a not in first} == {str(thread_share(3))}
        assert max(client.run(_page_faults_of_1mib_arrays).values()) < 200 * 256 * 0.1


def test_failed_run_recorded_and_batch_goes_on(tmp_path):
    """A run whose camera calibration file is gone when it runs (valid when the sweep was
    expanded, as on a worker without the file) fails with its error; the other run completes;
    the resume reruns only the failed one."""
    cal = ROOT / "assets" / "calibration" / "xcd_x710cr_12mm.yaml"
    a, b = tmp_path / "a.yaml", tmp_path / "b.yaml"
    shutil.copyfile(cal, a)
    shutil.copyfile(cal, b)
    sweep = _small(tmp_path, f'\n[[zip]]\n"vehicles.uav1.camera.calibration" = ["{a.as_posix()}", '
                             f'"{b.as_posix()}"]\n')
    text = sweep.read_text().replace("replicates = 2", "replicates = 1")
    frames = 'save_frames = true\n[set]\n"outputs.frames_every" = 10\n'
    sweep.write_text(text.replace("[set]\n", frames))
    plan = expand(sweep)
    b.unlink()
    out = tmp_path / "b"
    s = run_batch(plan, out, workers=2)
    assert s.complete == 1 and s.failed == 1 and not s.ok
    rows = {Path(r["params"]["vehicles.uav1.camera.calibration"]).name: r for r in _rows(out)}
    assert rows["a.yaml"]["status"] == "complete"
    assert list((out / rows["a.yaml"]["run_dir"] / "frames").glob("*.png"))  # save_frames
    assert rows["b.yaml"]["status"] == "failed" and "b.yaml" in rows["b.yaml"]["error"]
    shutil.copyfile(cal, b)
    s = run_batch(expand(sweep), out, workers=1)
    assert s.skipped == 1 and s.ok
    rows = {Path(r["params"]["vehicles.uav1.camera.calibration"]).name: r for r in _rows(out)}
    assert rows["b.yaml"]["attempts"] == 2 and rows["a.yaml"]["attempts"] == 1


def test_killed_worker_is_rerun(tmp_path):
    """kill -9 of a pool worker while it runs: its run goes back to the queue and completes."""
    psutil = pytest.importorskip("psutil")
    sweep = _small(tmp_path)
    # runs long enough (wall seconds) that a worker is still busy when the killer strikes
    sweep.write_text(sweep.read_text().replace("duration = 2.0", "duration = 20.0"))
    out = tmp_path / "b"
    killed = []

    def workers():
        """(pid, age in s) of the live pool workers; ones that exit while being read are skipped."""
        found = []
        for c in psutil.Process().children(recursive=True):
            try:
                if "spawn_main" in " ".join(c.cmdline()):
                    found.append((c.pid, time.time() - c.create_time()))
            except psutil.Error:  # exited (or a zombie) between listing and reading
                continue
        return found

    def killer():
        deadline = time.monotonic() + 300
        while time.monotonic() < deadline and not killed:
            kids = workers()
            if kids and all(age > 4.0 for _, age in kids):
                try:
                    os.kill(kids[0][0], signal.SIGKILL)
                    killed.append(kids[0][0])
                except ProcessLookupError:
                    pass
            time.sleep(0.5)

    t = threading.Thread(target=killer, daemon=True)
    t.start()
    summary = run_batch(expand(sweep), out, workers=2)
    t.join(timeout=1)
    assert killed, "no worker was killed"
    assert summary.ok and summary.complete == 2
    assert max(r["attempts"] for r in _rows(out)) == 2  # the lost run(s) ran again


def test_kill_9_of_the_batch_then_resume(tmp_path):
    """kill -9 of the whole batch (process group) after its first run: nothing done is lost,
    nothing unfinished is complete, and the resume runs only what is left."""
    sweep = _small(tmp_path)
    out = tmp_path / "b"
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.Popen([sys.executable, "-m", "sim.cli", "batch", str(sweep), "--out",
                             str(out), "--workers", "1", "--no-progress", "--no-report"],
                            env=env, start_new_session=True, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 300
        while time.monotonic() < deadline:
            if (out / "results.sqlite").exists():
                with ResultStore(out / "results.sqlite") as st:
                    if st.counts()["complete"] >= 1:
                        break
            assert proc.poll() is None, "the batch ended before it could be killed"
            time.sleep(0.3)
        os.killpg(proc.pid, signal.SIGKILL)
    finally:
        proc.wait(timeout=30)
    rows = _rows(out)
    done = [r for r in rows if r["status"] == "complete"]
    assert len(done) == 1
    assert [r["status"] for r in rows if r["status"] != "complete"] in (["running"], ["pending"])
    kept = {r["key"]: (out / r["run_dir"] / "summary.json").stat().st_mtime_ns for r in done}
    summary = run_batch(expand(sweep), out, workers=1, threads=3)
    assert summary.skipped == 1 and summary.complete == 2 and summary.ok
    assert [r["threads"] for r in _rows(out)] == [thread_share(1), 3] or \
        [r["threads"] for r in _rows(out)] == [3, thread_share(1)]
    for key, mtime in kept.items():
        assert (out / "runs" / key / "summary.json").stat().st_mtime_ns == mtime
    assert not list((out / "runs").glob(".partial-*"))
