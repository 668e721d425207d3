"""benchmarks/bench_error_structure.py on a short kept run.

* The replay of a run's fused observations with their recorded variances gives the run's own
  fused scores back (the replay fuses as ``sim.reference.CentralFusion`` does).
* With a shared systematic fraction the variances are inflated (never smaller), so the
  replayed profile's NEES can only fall, and it acts (differs from the run's).
* The per-object and camera biases equal a recomputation from ``observations.csv``.
"""

from __future__ import annotations

import csv
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from tests._benchmarks import load

ROOT = Path(__file__).resolve().parents[2]


def _module():
    return load("bench_error_structure")


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("errstruct")
    proc = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "bench_fidelity.py"),
                           "--scenarios", "quick", "--seeds", "1", "--duration", "6",
                           "--out", str(out)], cwd=ROOT, capture_output=True, text=True,
                          timeout=600, env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert proc.returncode == 0, proc.stderr[-2000:]
    return out / "quick-seed1"


def test_replay_gives_the_runs_scores_back_and_the_window_acts(run_dir):
    res = _module().replay_run(run_dir, (0.5,))
    assert res
    for obj, rec in res.items():
        for key in ("within_2sigma", "nees", "rmse_rel", "coverage"):
            assert rec["white"][key] == pytest.approx(rec["run"][key], rel=1e-6, abs=1e-12), \
                (obj, key)
        assert rec["sys0.5"]["nees"] <= rec["white"]["nees"] * (1 + 1e-9)
    assert any(rec["sys0.5"]["nees"] != pytest.approx(rec["white"]["nees"], rel=1e-3)
               for rec in res.values())


def test_biases_are_those_of_the_csv(run_dir):
    from sim.scenario import load_scenario

    mod = _module()
    cams = mod.camera_labels(load_scenario(ROOT / "scenarios" / "quick.toml"))
    rel: dict[str, list[float]] = {}
    with (run_dir / "observations.csv").open() as fh:
        for r in csv.DictReader(fh):
            if r["fused"] == "1":
                rel.setdefault(f"{r['object']}/{cams[r['vehicle']]}", []).append(
                    (float(r["area_m2"]) - float(r["true_area_m2"])) / float(r["true_area_m2"]))
    got = mod.run_errors(run_dir)
    assert got
    for key, rec in got.items():
        assert rec["n"] == len(rel[key])
        assert rec["bias_rel"] == pytest.approx(np.mean(rel[key]), rel=1e-9, abs=1e-12)


@pytest.mark.parametrize(("args", "match"), [
    (["--sys-frac", "1.2"], "expected a number 0 <= F < 1; got '1.2'"),
    (["--sys-frac", "nan"], "expected a number 0 <= F < 1; got 'nan'"),
    (["--calib", "no-such-file.json"], "--calib no-such-file.json: expected the last line"),
])
def test_bad_arguments_are_refused(tmp_path, args, match):
    run = tmp_path / "quick-seed1"
    run.mkdir()
    (run / "observations.csv").write_text("")
    proc = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "bench_error_structure.py"),
                           "replay", str(tmp_path), *args], cwd=tmp_path, capture_output=True,
                          text=True, timeout=120, env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert proc.returncode == 2
    assert match in proc.stderr
