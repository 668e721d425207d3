"""Sweep files, key paths, derived seeds, the results store and the report (nothing is run)."""

from __future__ import annotations

import csv
import json
import os
import platform
import sqlite3
import subprocess
import sys
from pathlib import Path

import pytest

from sim.batch.errors import SweepError
from sim.batch.keys import run_key
from sim.batch.resolve import apply_overrides, load_base, scenario_toml, split_path
from sim.batch.runone import RunOutcome, configure_threads, thread_share
from sim.batch.store import ResultStore
from sim.batch.sweep import derive_seed, expand
from sim.cli import main

ROOT = Path(__file__).resolve().parents[2]
QUICK = ROOT / "scenarios" / "quick.toml"
SWEEPS = sorted((ROOT / "scenarios" / "sweeps").glob("*.toml"))


def _sweep(tmp_path: Path, body: str, name: str = "s") -> Path:
    p = tmp_path / f"{name}.toml"
    p.write_text(f'base = "{QUICK.as_posix()}"\n' + body)
    return p


@pytest.mark.parametrize("path", SWEEPS, ids=lambda p: p.stem)
def test_shipped_sweeps_expand(path):
    plan = expand(path)
    assert plan.runs and len({r.key for r in plan.runs}) == len(plan.runs)
    for r in plan.runs:
        assert r.scenario.seed == r.seed
        for p, v in r.params.items():
            keys = split_path(r.scenario.to_dict(), p)
            node = r.scenario.to_dict()
            for k in keys:
                node = node[k]
            assert node == (list(v) if isinstance(v, tuple) else v)


def test_grid_zip_set_and_replicates(tmp_path):
    p = _sweep(tmp_path, """
seed = 3
replicates = 2
[set]
duration = 4.0
[grid]
"fusion.rc" = [0.05, 0.1, 0.2]
[[zip]]
"vehicles.ugv1.mission.radius" = [15.0, 20.0]
"vehicles.ugv1.start.position" = [[0.0, -15.0], [0.0, -20.0]]
""")
    plan = expand(p)
    assert len(plan.runs) == 3 * 2 * 2
    assert plan.sweep.swept == ("fusion.rc", "vehicles.ugv1.mission.radius",
                                "vehicles.ugv1.start.position")
    r = plan.runs[-1]
    assert r.scenario.duration == 4.0 and r.scenario.fusion.rc == 0.2
    ugv = r.scenario.vehicle("ugv1")
    assert ugv.mission.radius == 20.0 and tuple(ugv.start.position)[:2] == (0.0, -20.0)
    assert r.replicate == 1
    # the replicates of a combination have different seeds; all seeds differ here
    assert len({x.seed for x in plan.runs}) == len(plan.runs)


def test_runs_handed_out_longest_first(tmp_path):
    from sim.batch.execution import longest_first

    plan = expand(_sweep(tmp_path, """
replicates = 2
[grid]
duration = [2.0, 5.0, 3.0]
"""))
    order = longest_first(list(plan.runs))
    assert [r.scenario.duration for r in order] == [5.0, 5.0, 3.0, 3.0, 2.0, 2.0]
    assert [r.replicate for r in order] == [0, 1, 0, 1, 0, 1]  # ties: sweep order
    same = [r for r in plan.runs if r.scenario.duration == 2.0]
    assert longest_first(same) == same


def test_seeds_depend_on_values_not_order(tmp_path):
    a = expand(_sweep(tmp_path, 'seed = 9\n[grid]\n"fusion.rc" = [0.05, 0.1]\n', "a"))
    b = expand(_sweep(tmp_path, 'seed = 9\n[grid]\n"fusion.rc" = [0.1, 0.07, 0.05]\n', "b"))
    sa = {r.params["fusion.rc"]: (r.seed, r.key) for r in a.runs}
    sb = {r.params["fusion.rc"]: (r.seed, r.key) for r in b.runs}
    assert sa[0.05] == sb[0.05] and sa[0.1] == sb[0.1]
    c = expand(_sweep(tmp_path, 'seed = 10\n[grid]\n"fusion.rc" = [0.05]\n', "c"))
    assert c.runs[0].seed != sa[0.05][0]
    assert derive_seed(9, {"fusion.rc": 0.05}, 0) == sa[0.05][0]
    assert 0 <= derive_seed(0, {}, 0) < 2**31
    # the key is the resolved scenario and the version
    assert a.runs[0].key == run_key(a.runs[0].scenario, a.version)
    assert run_key(a.runs[0].scenario, "9.9") != a.runs[0].key


def test_explicit_seeds(tmp_path):
    plan = expand(_sweep(tmp_path, '[grid]\nseed = [4, 5]\n'))
    assert [r.seed for r in plan.runs] == [4, 5]
    with pytest.raises(SweepError, match="replicates must be 1"):
        expand(_sweep(tmp_path, 'replicates = 2\n[grid]\nseed = [4, 5]\n'))


@pytest.mark.parametrize(("body", "match"), [
    ('[grid]\n"vehicles.uav1.mission.radious" = [100.0]\n',
     r"vehicles\.0\.mission has no key 'radious' \(did you mean 'radius'\?\)"),
    ('[grid]\n"vehicles.uav2.mission.radius" = [100.0]\n',
     r"no element 'uav2' \(did you mean 'uav1'\?\).*\['uav1', 'ugv1'\]"),
    ('[grid]\n"fusoin.rc" = [0.1]\n', r"no key 'fusoin' \(did you mean 'fusion'\?\)"),
    ('[grid]\n"duration.x" = [1.0]\n', r"duration is a value \(10\.0\), not a table"),
    ('[grid]\n"fusion.rc" = [0.1, -1.0]\n',
     r"run 1 \(\{\"fusion\.rc\":-1\.0\}.*fusion\.rc.*-1\.0.*> 0"),
    ('[grid]\n"vehicles.uav1.mission.radius" = [130.0, 20.0]\n',
     r"run 1 .*vehicles\[0\]\.mission.*infeasible orbit"),
    ('[gird]\n"fusion.rc" = [0.1]\n', r"gird: unknown key \(did you mean 'grid'\?\)"),
    ('[[zip]]\n"fusion.rc" = [0.1, 0.2]\n"seed" = [1]\n', r"zip\[0\]: expected value lists of one"),
    ('[grid]\n"fusion.rc" = []\n', r"grid\.'fusion\.rc': expected at least one value"),
    ('[set]\n"fusion.rc" = 0.1\n[grid]\n"fusion.rc" = [0.2]\n', r"also in set"),
    ('replicates = 0\n', r"replicates: .*greater than or equal to 1"),
    ('[grid]\n"fusion.rc" = [0.05, 0.05]\n', r"resolve to the same scenario"),
])
def test_bad_sweeps_refused_before_running(tmp_path, body, match):
    with pytest.raises(SweepError, match=match):
        expand(_sweep(tmp_path, body))


def test_bad_files(tmp_path, capsys):
    with pytest.raises(SweepError, match="cannot read"):
        expand(tmp_path / "nope.toml")
    (tmp_path / "bad.toml").write_text("base = ")
    with pytest.raises(SweepError, match="not a valid TOML"):
        expand(tmp_path / "bad.toml")
    (tmp_path / "nobase.toml").write_text('base = "missing.toml"\n')
    with pytest.raises(SweepError, match="no scenario file 'missing.toml'"):
        expand(tmp_path / "nobase.toml")
    (tmp_path / "none.toml").write_text('seed = 1\n')
    with pytest.raises(SweepError, match="base: missing required key"):
        expand(tmp_path / "none.toml")
    p = _sweep(tmp_path, '[grid]\n"vehicles.uav1.mission.radious" = [100.0]\n')
    assert main(["batch", str(p), "--out", str(tmp_path / "o")]) == 2
    assert "angprof batch: error:" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()  # refused before anything ran


def test_dry_run_lists_runs(tmp_path, capsys):
    p = _sweep(tmp_path, 'replicates = 2\n[grid]\n"fusion.rc" = [0.05, 0.1]\n')
    assert main(["batch", str(p), "--dry-run"]) == 0
    out = capsys.readouterr().out
    assert "4 runs, all valid" in out and "fusion.rc" in out


def test_scenario_toml_round_trip(tmp_path):
    from sim.scenario import load_scenario

    base = load_base(ROOT / "scenarios" / "paper_field.toml")
    s = apply_overrides(base, {"vehicles.uav1.mission.radius": 140.0, "seed": 3,
                               "world.objects.vehicle_1.yaw_deg": 10.0})
    path = tmp_path / "x.toml"
    path.write_text(scenario_toml(s))
    back = load_scenario(path)
    assert back == s
    assert back.vehicle("uav1").mission.radius == 140.0
    assert back.object("vehicle_1").yaw_deg == 10.0
    assert apply_overrides(base, {}) is base


def test_thread_budget_is_applied():
    import cv2

    assert thread_share(2, 2) == 1 and thread_share(1, 2) == 2 and thread_share(3, 2) == 1
    before = cv2.getNumThreads()
    saved = {k: os.environ.get(k) for k in ("LP_NUM_THREADS", "NUMBA_NUM_THREADS",
                                            "OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS",
                                            "MKL_NUM_THREADS")}
    try:
        configure_threads(1)
        assert os.environ["LP_NUM_THREADS"] == "1" and cv2.getNumThreads() == 1
    finally:
        cv2.setNumThreads(before)
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


_ALLOC = """
import resource, sys
import numpy as np
if sys.argv[1] == "1":
    from sim.batch.runone import configure_allocator
    assert configure_allocator()
a = np.ones(1)
f0 = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
for _ in range(200):
    a = np.ones(2**17)  # 1 MiB, written: 256 pages
    del a
print(resource.getrusage(resource.RUSAGE_SELF).ru_minflt - f0)
"""


@pytest.mark.skipif(platform.libc_ver()[0] != "glibc", reason="glibc's mallopt")
def test_allocator_reuses_blocks_under_dask_environment():
    """With Dask's worker environment (MALLOC_TRIM_THRESHOLD_=65536) every 1 MiB array is
    page-faulted in anew; configure_allocator makes freed blocks reused again."""
    env = {**os.environ, "PYTHONPATH": str(ROOT), "MALLOC_TRIM_THRESHOLD_": "65536"}

    def faults(fix: str) -> int:
        done = subprocess.run([sys.executable, "-c", _ALLOC, fix], env=env, capture_output=True,
                              text=True, check=True)
        return int(done.stdout.split()[-1])

    assert faults("0") > 200 * 256 * 0.8  # the environment's cost: each array mapped anew
    assert faults("1") < 200 * 256 * 0.1  # reused: a few pages only


def test_progress_bar_shows_done_failed_running_and_eta():
    import io

    from sim.batch.execution import Progress

    buf = io.StringIO()
    bar = Progress(total=4, initial=1, enabled=True, file=buf)  # one skipped (already done)
    bar.bar.mininterval = 0.0
    bar.running = 2
    bar.update(0)
    bar.running, bar.failed = 1, 1
    bar.update(1)  # one more done (it failed)
    bar.close()
    last = buf.getvalue().replace("\r", "\n").strip().splitlines()[-1]
    assert "2/4" in last  # done: complete + failed, of all runs
    assert "failed=1" in last and "running=1" in last
    assert "<" in last  # the ETA (elapsed<remaining)
    quiet = io.StringIO()
    Progress(total=4, initial=0, enabled=False, file=quiet).close()
    assert quiet.getvalue() == ""


def test_dask_worker_set_up_failure_is_one_clear_error():
    pytest.importorskip("distributed")
    from sim.batch.cluster import setup_workers
    from sim.batch.errors import BatchError

    class Client:  # a cluster whose worker lacks the package
        def register_plugin(self, plugin, name):
            raise ModuleNotFoundError("No module named 'sim'")

    with pytest.raises(BatchError, match=r"installed on every worker.*ModuleNotFoundError"):
        setup_workers(Client())


def _outcome(key, status="complete", rmse=0.1):
    return RunOutcome(key=key, status=status, error=None if status == "complete" else "boom",
                      wall_s=1.5, frames=10, sim_s=2.0,
                      objects={"cyl": {"observations": 5, "nodes_scored": 3, "rmse_rel": rmse,
                                       "within_2sigma": 0.9, "nees": 1.1, "coverage": 0.5}})


def test_store_rows_exports_and_report(tmp_path):
    from sim.batch.report import write_report

    plan = expand(_sweep(tmp_path, 'replicates = 2\n[grid]\n"fusion.rc" = [0.05, 0.5]\n'
                         '"vehicles.uav1.start.position" = [[0.0, -130.0, 131.0]]\n'))
    out = tmp_path / "b"
    out.mkdir()
    with ResultStore(out / "results.sqlite") as st:
        st.set_meta(sweep="s", swept=list(plan.sweep.swept), version=plan.version)
        st.add_runs(plan.runs, plan.sweep.swept, plan.version)
        st.add_runs(plan.runs, plan.sweep.swept, plan.version)  # idempotent
        assert st.counts() == {"pending": 4, "running": 0, "complete": 0, "failed": 0}
        for i, r in enumerate(plan.runs):
            st.mark_running(r.key)
            st.record(_outcome(r.key, "failed" if i == 3 else "complete", rmse=0.1 * (i + 1)),
                      f"runs/{r.key}")
        assert st.counts()["complete"] == 3 and st.counts()["failed"] == 1
        assert len(st.wide()[1]) == 4
        csv_path = st.export_csv(out / "results.csv")
    with csv_path.open() as fh:
        table = list(csv.DictReader(fh))
    assert len(table) == 4 and table[0]["fusion.rc"] == "0.05"
    assert table[0]["vehicles.uav1.start.position"] == "[0.0, -130.0, 131.0]"
    assert float(table[1]["cyl.rmse_rel"]) == pytest.approx(0.2)
    assert table[3]["status"] == "failed" and table[3]["error"] == "boom"
    db = sqlite3.connect(out / "results.sqlite")  # plain sqlite3 reads it
    assert db.execute("SELECT COUNT(*) FROM objects WHERE object = 'cyl'").fetchone()[0] == 4
    assert json.loads(db.execute("SELECT params FROM runs WHERE idx = 0").fetchone()[0]) == \
        plan.runs[0].params
    report = write_report(out)
    text = report.read_text()
    assert text.count("data:image/png;base64,") == 4  # rmse, 2 sigma, nees, coverage vs rc
    assert "class='failed'" in text and "<table>" in text
    assert (out / "plots" / "rmse_rel_vs_fusion_rc.png").stat().st_size > 1000


def test_parquet_export(tmp_path):
    pq = pytest.importorskip("pyarrow.parquet")
    plan = expand(_sweep(tmp_path, '[grid]\n"fusion.rc" = [0.05]\n'))
    with ResultStore(tmp_path / "r.sqlite") as st:
        st.add_runs(plan.runs, plan.sweep.swept, plan.version)
        st.record(_outcome(plan.runs[0].key), "runs/x")
        st.export_parquet(tmp_path / "r.parquet")
    t = pq.read_table(tmp_path / "r.parquet")
    assert t.num_rows == 1 and "cyl.nees" in t.column_names
