"""Scores of profiles: the scored set, coverage and the directly observed nodes."""

import numpy as np
import pytest

from fusion import AngularProfile, icosphere
from sim.evaluate import observed_nodes, score_profile


def _truth(d):
    return 2.0 + d[:, 2]


@pytest.fixture(scope="module")
def observed_profile():
    mesh = icosphere(2)
    p = AngularProfile(mesh, rc=0.5)
    rng = np.random.default_rng(4)
    # observe only a band of directions 20..50 deg elevation, at the nodes
    el = mesh.elevation
    nodes = np.flatnonzero((el > np.radians(20)) & (el < np.radians(50)))
    d = mesh.nodes[nodes]
    R = np.full(len(nodes), 0.02**2)
    for _ in range(4):
        p.observe_nodes(nodes, _truth(d) + rng.normal(0, 0.02, len(nodes)), R)
    return p, nodes


def test_coverage_and_observed_scores_against_direct_computation(observed_profile):
    p, nodes = observed_profile
    est = p.estimate()
    s = score_profile(p, est, _truth, sigma_rel_max=0.05)
    mesh = p.mesh
    t = _truth(mesh.nodes)
    upper = mesh.elevation >= 0
    thr = 0.05 * np.mean(t[upper])
    sel = upper & (est.sigma[:, 0] <= thr)
    assert s.nodes_scored == sel.sum() > 0
    assert s.coverage == pytest.approx(sel.sum() / upper.sum())
    assert 0 < s.coverage < 1
    seen = observed_nodes(p)
    np.testing.assert_array_equal(np.flatnonzero(seen), np.sort(nodes))
    err = est.mean[nodes, 0] - t[nodes]
    sg = est.sigma[nodes, 0]
    assert s.nodes_observed == len(nodes)
    assert s.nees_observed == pytest.approx(np.mean((err / sg) ** 2))
    assert s.within_2sigma_observed == pytest.approx(np.mean(np.abs(err) <= 2 * sg))
    assert s.rmse_rel_observed == pytest.approx(np.sqrt(np.mean(err**2)) / np.mean(t[nodes]))
    d = s.to_dict()
    for key in ("coverage", "nodes_observed", "rmse_rel_observed", "within_2sigma_observed",
                "nees_observed"):
        assert key in d


def test_unobserved_profile_scores_nothing():
    p = AngularProfile(icosphere(1), rc=0.01)
    p.observe_nodes([0], [1.0], [1e6])  # one useless observation: sigma stays huge elsewhere
    s = score_profile(p, p.estimate(), _truth)
    assert s.nodes_scored == 0 and s.coverage == 0.0
    assert s.to_dict()["rmse_rel"] is None


def test_run_records_the_truth_and_the_coverage(tmp_path, capsys):
    """observations.csv carries the analytic truth; summary.json and the closing table coverage."""
    import csv
    import json
    from pathlib import Path

    from sim.cli import main

    quick = Path(__file__).resolve().parents[2] / "scenarios" / "quick.toml"
    assert main(["run", str(quick), "--duration", "2", "--out", str(tmp_path / "r"),
                 "--no-frames", "--no-progress"]) == 0
    table = capsys.readouterr().out
    assert "cover" in table
    rows = list(csv.DictReader(open(tmp_path / "r" / "observations.csv")))
    assert rows
    for r in rows:
        d = np.array([float(r["dir_x"]), float(r["dir_y"]), float(r["dir_z"])])
        if r["kind"] == "cylinder":  # quick field: 1.5 m x 2.5 m cylinder
            truth = 2 * 0.75 * 2.5 * np.hypot(d[0], d[1]) + np.pi * 0.75**2 * max(d[2], 0.0)
        else:
            truth = max(d[2], 0.0)  # 1 m square
        assert float(r["true_area_m2"]) == pytest.approx(truth, rel=1e-9, abs=1e-12)
        assert r["outside_model"] in ("0", "1")
    summary = json.loads((tmp_path / "r" / "summary.json").read_text())
    for o in summary["objects"].values():
        assert "coverage" in o and "nees_observed" in o
    # the seconds after the frame loop (reference, true areas, scores, plots) are timed too
    assert 0.0 < summary["timing"]["finish_s"] < 600.0


def test_memo_true_area_evaluates_each_set_of_directions_once():
    from sim.evaluate import memo_true_area

    calls = []

    def area(d):
        calls.append(len(d))
        return np.abs(d[:, 2]) + 1.0

    f = memo_true_area(area)
    d = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])
    a = f(d)
    a[0] = -5.0  # the caller's copy, not the cache
    np.testing.assert_array_equal(f(d.copy()), [2.0, 1.0])
    np.testing.assert_array_equal(f(d[:1]), [2.0])
    assert calls == [2, 1]
