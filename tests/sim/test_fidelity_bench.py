"""The honesty table's short version (issue 12, "What it must show"): benchmarks/bench_fidelity.py.

One short camera run of ``scenarios/quick.toml`` through the benchmark (``--json``), then the
table is checked against independent recomputations from the run directory it kept:

* each object's scores equal the run's own ``summary.json`` (same rc: the benchmark's prior swap
  and rescoring reproduce the run);
* the pooled figures are the node-weighted means of the per-object ones;
* ``zscore_sd`` equals the sample standard deviation of ``(area - true) / sqrt(variance)`` over
  the fused rows of ``observations.csv``, per kind and camera;
* ``--from`` with ``--rc auto`` rescores the kept runs with the learnt rc (it acts: rc and
  scores change) and ``--rc`` with the scenario's number gives the run's figures back.
"""

from __future__ import annotations

import csv
import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
BENCH = ROOT / "benchmarks" / "bench_fidelity.py"


def _bench(*args: str) -> dict:
    proc = subprocess.run([sys.executable, str(BENCH), "--json", *args], cwd=ROOT,
                          capture_output=True, text=True, timeout=600,
                          env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert proc.returncode == 0, proc.stderr[-2000:]
    return json.loads(proc.stdout.strip().splitlines()[-1])


def _scored(plan, res: dict):
    """(object integer id, object id, record) of each object the quick run's rescoring scored."""
    for oid, name in plan.profiled.items():
        rec = res["runs"]["quick"]["1"].get(name)
        if rec is not None and "error" not in rec:
            yield oid, name, rec


def _fused_rows(obs_csv: Path, plan) -> dict[tuple[str, int], list[dict]]:
    """(vehicle, object integer id) -> its fused rows of ``observations.csv``."""
    ids = {name: oid for oid, name in plan.profiled.items()}
    out: dict[tuple[str, int], list[dict]] = {}
    with obs_csv.open() as fh:
        for row in csv.DictReader(fh):
            if row["fused"] == "1" and row["object"] in ids:
                out.setdefault((row["vehicle"], ids[row["object"]]), []).append(row)
    return out


@pytest.fixture(scope="module")
def table(tmp_path_factory):
    out = tmp_path_factory.mktemp("fidelity")
    return out, _bench("--scenarios", "quick", "--seeds", "1", "--duration", "6", "--out",
                       str(out))


@pytest.mark.slow
def test_scores_are_the_runs_own(table):
    out, res = table
    per = res["runs"]["quick"]["1"]
    summary = json.loads((out / "quick-seed1" / "summary.json").read_text())["objects"]
    assert set(per) == set(summary) and per
    for name, rec in per.items():
        assert rec["rc"] == summary[name]["rc"]
        for key in ("rmse_rel", "within_2sigma", "nees", "coverage", "nees_observed"):
            assert rec[key] == pytest.approx(summary[name][key], rel=1e-6, abs=1e-12), key
        assert rec["nodes_scored"] == summary[name]["nodes_scored"]


@pytest.mark.slow
def test_pooled_figures_are_node_weighted(table):
    _, res = table
    objs = [o for o in res["runs"]["quick"]["1"].values() if o["nodes_scored"]]
    w = np.array([o["nodes_scored"] for o in objs], dtype=float)
    pooled = res["pooled"]["quick"]
    assert pooled["nodes"] == int(w.sum())
    assert pooled["nees"] == pytest.approx(np.average([o["nees"] for o in objs], weights=w))
    assert pooled["within_2sigma"] == pytest.approx(
        np.average([o["within_2sigma"] for o in objs], weights=w))
    assert pooled["rmse_rel"] == pytest.approx(
        math.sqrt(np.average([o["rmse_rel"] ** 2 for o in objs], weights=w)))


@pytest.mark.slow
def test_zscores_from_the_observations(table):
    out, res = table
    focal = {v["id"]: v["camera"]["focal_length_mm"] for v in json.loads(
        (out / "quick-seed1" / "scenario.resolved.json").read_text())["vehicles"]}
    groups: dict[str, list[float]] = {}
    pairs: dict[str, list[tuple[float, float]]] = {}
    with (out / "quick-seed1" / "observations.csv").open() as fh:
        for row in csv.DictReader(fh):
            if row["fused"] == "1":
                key = f"{row['kind']}/xcd_x710cr_{focal[row['vehicle']]:g}mm"
                z = ((float(row["area_m2"]) - float(row["true_area_m2"]))
                     / math.sqrt(float(row["variance_m4"])))
                groups.setdefault(key, []).append(z)
                true_px = (float(row["pixel_area"]) * float(row["true_area_m2"])
                           / float(row["area_m2"]))
                pairs.setdefault(key, []).append((z, true_px))
    assert groups and set(res["zscore_sd"]) == set(groups)
    for key, z in groups.items():
        assert res["zscore_sd"][key] == pytest.approx(np.std(z, ddof=1), rel=1e-9)
        assert res["zscores"][key]["n"] == len(z)
    # per decile of the true pixel area: ten bins of equal counts, each scored against the target
    assert any(len(zp) >= 20 for zp in pairs.values())
    for key, zp in pairs.items():
        z, px = np.array(zp).T
        st = res["zscores"][key]
        if len(z) < 20:
            assert "deciles" not in st
            continue
        order = np.argsort(px, kind="stable")
        rows = st["deciles"]
        assert len(rows) == 10 and sum(r["n"] for r in rows) == len(z)
        start = 0
        for r in rows:
            zk = z[order[start:start + r["n"]]]
            start += r["n"]
            assert r["mean"] == pytest.approx(zk.mean(), abs=1e-9)
            assert r["sd"] == pytest.approx(np.std(zk, ddof=1), rel=1e-9)
            assert r["ok"] == (0.85 <= r["sd"] <= 1.2 and abs(r["mean"]) <= 0.2)
        assert st["deciles_ok"] == sum(r["ok"] for r in rows)
        # quick.toml considers no pass bias: its honest reference is of independent views
        h = st["honest"]
        assert h["z_within_sd"] == 1.0 and h["draws"] == 200
        assert h["sd_range"][0] < 1.0 < h["sd_range"][1]
    # split by source (vehicle, object): the spread about each source's mean, and each source's
    # mean error over the sd claimed for it (quick.toml considers no pass bias: the white part)
    by_src: dict[tuple[str, str, str], list[tuple[float, float, float]]] = {}
    with (out / "quick-seed1" / "observations.csv").open() as fh:
        for row in csv.DictReader(fh):
            if row["fused"] == "1":
                a, t, v = (float(row[k]) for k in ("area_m2", "true_area_m2", "variance_m4"))
                key = (f"{row['kind']}/xcd_x710cr_{focal[row['vehicle']]:g}mm", row["vehicle"],
                       row["object"])
                by_src.setdefault(key, []).append(((a - t) / math.sqrt(v), (a - t) / t,
                                                   v / t**2))
    for kc in groups:
        srcs = [np.array(r) for k, r in by_src.items() if k[0] == kc]
        got = res["sources"][kc]
        assert got["sources"] == len(srcs)
        dev2 = sum(float(np.sum((r[:, 0] - r[:, 0].mean()) ** 2)) for r in srcs)
        dof = sum(len(r) - 1 for r in srcs)
        if dof:
            assert got["z_within_sd"] == pytest.approx(math.sqrt(dev2 / dof), rel=1e-9)
        zs = [r[:, 1].mean() / math.sqrt(r[:, 2].mean() / len(r)) for r in srcs]
        assert got["source_z_rms"] == pytest.approx(math.sqrt(np.mean(np.square(zs))), rel=1e-9)
        lo, hi = got["source_z_rms_range"]
        assert lo < 1.0 < hi


@pytest.mark.slow
def test_rescoring_kept_runs_with_another_rc(table):
    out, res = table
    again = _bench("--from", str(out), "--scenarios", "quick", "--seeds", "1", "--rc", "0.05")
    assert again["runs"] == res["runs"]  # quick.toml's rc is 0.05: the run's figures back
    auto = _bench("--from", str(out), "--scenarios", "quick", "--seeds", "1", "2",
                  "--rc", "auto")
    assert auto["config"]["missing"] == ["quick-seed2"]
    for name, rec in auto["runs"]["quick"]["1"].items():
        assert rec["rc"] != pytest.approx(0.05, rel=1e-3)  # the setting acts
        assert rec["nees"] != pytest.approx(res["runs"]["quick"]["1"][name]["nees"])


@pytest.mark.slow
def test_rescoring_with_the_elevation_trend(table):
    from fusion import replace_prior
    from fusion.io import load_profile
    from sim.evaluate import score_profile
    from sim.plan import check_scenario
    from sim.scenario import load_scenario

    out, res = table
    tr = _bench("--from", str(out), "--scenarios", "quick", "--seeds", "1", "--rc", "0.05",
                "--trend", "elevation")
    assert tr["config"]["trend"] == "elevation"
    plan = check_scenario(load_scenario(ROOT / "scenarios" / "quick.toml").replaced(seed=1))
    checked = 0
    for oid, name, rec in _scored(plan, tr):
        assert rec["trend"] == "elevation" and len(rec["trend_coef"]) == 2
        prof, _ = load_profile(out / "quick-seed1" / "profiles" / f"{name}_fused.h5")
        prof = replace_prior(prof, 0.05, trend="elevation")
        score = score_profile(prof, prof.estimate(), plan.field.by_id(oid).shape.true_area)
        assert rec["nees"] == pytest.approx(score.nees, rel=1e-9)
        assert rec["nees"] != pytest.approx(res["runs"]["quick"]["1"][name]["nees"])  # it acts
        checked += 1
    assert checked


@pytest.mark.slow
def test_rescoring_with_the_pass_bias_considered(table):
    from fusion import AngularProfile, consider_bias, replace_prior
    from fusion.io import load_profile
    from sim.calibrate import area_model_for
    from sim.evaluate import score_profile
    from sim.plan import check_scenario
    from sim.scenario import load_scenario

    out, res = table
    pb = _bench("--from", str(out), "--scenarios", "quick", "--seeds", "1", "--rc", "0.05",
                "--pass-bias", "calibrated")
    assert pb["config"]["pass_bias"] == "calibrated"
    for key, src in pb["sources"].items():  # the considered bias widens each source's claim
        assert src["z_within_sd"] == pytest.approx(res["sources"][key]["z_within_sd"])
        assert src["source_z_rms"] < res["sources"][key]["source_z_rms"]
    sc = load_scenario(ROOT / "scenarios" / "quick.toml").replaced(
        seed=1, fusion={"pass_bias": "calibrated"})
    plan = check_scenario(sc)
    run = out / "quick-seed1" / "profiles"
    checked = 0
    rows = _fused_rows(out / "quick-seed1" / "observations.csv", plan)
    models = {v.name: area_model_for(v.camera) for v in plan.vehicles}
    for oid, name, rec in _scored(plan, pb):
        kind = plan.field.by_id(oid).shape.kind
        px = {v: float(np.median([float(r["pixel_area"]) for r in rs]))
              for (v, o), rs in rows.items() if o == oid}
        assert rec["pass_bias_sd"] == pytest.approx(
            {v: models[v].pass_bias_sd(kind, px.get(v)) for v in models})
        prof = replace_prior(load_profile(run / f"{name}_fused.h5")[0], 0.05)
        sources = []
        for (v, o), rs in rows.items():  # each observation's value times its sd s(A_i)
            if o != oid:
                continue
            shadow = AngularProfile(plan.mesh, 1, rc=0.05, trend=sc.fusion.trend)
            for r in rs:
                s = models[v].pass_bias_sd(kind, float(r["pixel_area"]))
                shadow.observe([[float(r[f"dir_{c}"]) for c in "xyz"]],
                               [s * float(r["area_m2"])], [float(r["variance_m4"])])
            sources.append((shadow.y, 1.0))
        est = consider_bias(prof, prof.estimate(), sources)
        score = score_profile(prof, est, plan.field.by_id(oid).shape.true_area)
        assert rec["nees"] == pytest.approx(score.nees, rel=1e-8)
        assert rec["nees"] < res["runs"]["quick"]["1"][name]["nees"]  # it acts: more sigma
        checked += 1
    assert checked


@pytest.mark.slow
def test_sensing_mode_of_the_runs_started(tmp_path):
    res = _bench("--scenarios", "quick", "--seeds", "1", "--duration", "3", "--out",
                 str(tmp_path), "--sensing", "analytic")
    assert res["config"]["sensing"] == "analytic"
    resolved = json.loads((tmp_path / "quick-seed1" / "scenario.resolved.json").read_text())
    assert resolved["sensing"] == "analytic"  # the setting reached the run
    assert res["runs"]["quick"]["1"]


@pytest.mark.slow
def test_honest_nees_references_and_agreement_with_another_set(table):
    """Each record's honest-NEES reference is the run's own; the pooled one pools them; a set
    compared with itself agrees exactly, with the expected agreement of two honest runs."""
    from sim.nees import pooled_reference, ratio_within

    out, res = table
    per = res["runs"]["quick"]["1"]
    summary = json.loads((out / "quick-seed1" / "summary.json").read_text())["objects"]
    scored = [o for o in per.values() if o["nodes_scored"]]
    for name, rec in per.items():
        assert rec["nees_dof"] == pytest.approx(summary[name]["nees_dof"], rel=1e-6)
        assert rec["nees_interval"] == pytest.approx(summary[name]["nees_interval"], rel=1e-6)
        assert 1.0 <= rec["nees_dof"] <= rec["nodes_scored"]
    ref = pooled_reference([o["nodes_scored"] for o in scored], [o["nees_dof"] for o in scored])
    assert res["pooled"]["quick"]["nees_dof"] == pytest.approx(ref.dof)
    assert res["pooled"]["quick"]["nees_p"] == pytest.approx(
        ref.p_value(res["pooled"]["quick"]["nees"]))
    # how often an honest estimator meets the targets: chi2_dof / dof within them
    from scipy import stats

    def p_in(dof, lo, hi):
        return stats.chi2.cdf(hi * dof, dof) - stats.chi2.cdf(lo * dof, dof)

    assert res["pooled"]["quick"]["nees_target_p"] == pytest.approx(p_in(ref.dof, 0.7, 1.4))
    ht = res["honest_targets"]
    assert ht["objects"] == len(scored) and ht["pooled"] == 1
    assert ht["objects_within"] == sum(0.25 <= o["nees"] <= 3.0 for o in scored)
    assert ht["objects_within_honest"] == pytest.approx(
        sum(p_in(o["nees_dof"], 0.25, 3.0) for o in scored))
    assert 0.0 < ht["objects_within_honest"] < len(scored)
    assert ht["objects_all_honest_p"] == pytest.approx(
        math.prod(p_in(o["nees_dof"], 0.25, 3.0) for o in scored))
    assert ht["pooled_all_honest_p"] == pytest.approx(res["pooled"]["quick"]["nees_target_p"])
    assert ht["pooled_within"] == int(0.7 <= res["pooled"]["quick"]["nees"] <= 1.4)
    # the honest draws' pooled figures: probabilities, and the NEES's near the moment match's
    pq = res["pooled"]["quick"]
    for sfx in ("", "_shared"):
        for key in ("within_2sigma_target_p", "nees_target_p_draws", "targets_p"):
            assert 0.0 <= pq[key + sfx] <= 1.0, key + sfx
        assert pq["targets_p" + sfx] <= min(pq["within_2sigma_target_p" + sfx],
                                            pq["nees_target_p_draws" + sfx])
    assert pq["nees_target_p_draws"] == pytest.approx(pq["nees_target_p"], abs=0.1)
    lo, hi = pq["within_2sigma_honest_interval"]
    assert lo < 2 * stats.norm.cdf(2) - 1 < hi <= 1.0
    assert ht["pooled_both_honest"] == pytest.approx(pq["targets_p"])
    same = _bench("--from", str(out), "--scenarios", "quick", "--seeds", "1",
                  "--against", str(out))["agreement"]
    assert same["n"] == len(scored) == same["nees_within"] == same["rmse_within"]
    assert same["nees_within_expected"] == pytest.approx(
        sum(ratio_within(o["nees_dof"], o["nees_dof"]) for o in scored))
    for rec in same["objects"]["quick"]["1"].values():
        assert rec["nees_ratio"] == pytest.approx(1.0) and rec["rmse_diff_points"] == 0.0


@pytest.mark.parametrize("flag", ["--from", "--against"])
def test_a_missing_run_directory_is_named(tmp_path, flag):
    proc = subprocess.run([sys.executable, str(BENCH), "--json", flag, str(tmp_path / "nope")],
                          cwd=ROOT, capture_output=True, text=True, timeout=120,
                          env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert proc.returncode == 2
    assert f"{flag} {tmp_path / 'nope'}: not a directory of kept runs" in proc.stderr
