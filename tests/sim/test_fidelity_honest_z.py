"""bench_fidelity's honest reference for the per-observation z-scores (``honest_zscores``): with
no shared bias it is the independent-views reference; with one it widens as the sources get
fewer, holds z-scores drawn from the model and refuses ones drawn wider or narrower."""

from __future__ import annotations

import numpy as np

from sensors.calibration import bins_ok_reference, zscore_bins
from tests._benchmarks import load

bench = load("bench_fidelity")


def _sources(rng, k, n, v, s):
    """``k`` sources of ``n`` views each: relative variance ``v`` and pass-bias sd ``s`` per view,
    true pixel areas log-uniform."""
    return [[(np.full(n, v), np.full(n, s), np.exp(rng.uniform(4, 9, n)))] for _ in range(k)]


def test_without_a_shared_bias_it_is_the_independent_reference():
    rng = np.random.default_rng(1)
    src = _sources(rng, 12, 100, 1e-4, 0.0)
    h = bench.honest_zscores(src, np.random.default_rng(2), draws=300)
    px = np.concatenate([r[0][2] for r in src])
    ref = bins_ok_reference([b["p_ok"] for b in zscore_bins(np.zeros(px.size), px)])
    assert abs(h["deciles_ok"]["expected"] - ref["expected"]) < 0.3
    assert 0.95 < h["sd_range"][0] < 1.0 < h["sd_range"][1] < 1.05
    assert h["z_within_sd"] == 1.0


def test_a_shared_bias_widens_the_range_and_holds_draws_from_the_model():
    rng = np.random.default_rng(3)
    v, s = 1e-4, 0.8e-2  # the bias is 64 % of each view's variance
    few = bench.honest_zscores(_sources(rng, 6, 400, v, s), np.random.default_rng(4))
    many = bench.honest_zscores(_sources(rng, 60, 40, v, s), np.random.default_rng(4))
    width = [r["sd_range"][1] - r["sd_range"][0] for r in (few, many)]
    assert width[0] > 2 * width[1]
    assert abs(few["z_within_sd"] - 0.6) < 1e-12
    assert few["deciles_ok"]["expected"] < 3  # the binned target is for independent views
    # z-scores drawn from the model lie in the range; the same drawn 1.5x wider do not
    inside = wide = 0
    for k in range(40):
        r = np.random.default_rng(100 + k)
        u = r.standard_normal(60)
        z = (np.repeat(u, 40) * s + np.sqrt(v - s**2) * r.standard_normal(2400)) / np.sqrt(v)
        sd = np.std(z, ddof=1)
        inside += many["sd_range"][0] <= sd <= many["sd_range"][1]
        wide += many["sd_range"][0] <= 1.5 * sd <= many["sd_range"][1]
    assert inside >= 34 and wide <= 4


def test_a_bias_larger_than_the_view_variance_leaves_no_white_part():
    h = bench.honest_zscores([[(np.full(50, 1e-4), np.full(50, 0.02), np.linspace(100, 900, 50))]],
                             np.random.default_rng(5), draws=50)
    assert h["z_within_sd"] == 0.0
    assert bench.honest_zscores([], np.random.default_rng(5)) == {"draws": 0}


def test_the_true_pixel_area_of_rendered_and_analytic_rows(tmp_path):
    """A rendered row's pixel area is measured (its true one is ``pixel_area * truth / area``);
    an analytic row's is already the true one, which that scaling would sort by its own error."""
    f = tmp_path / "observations.csv"
    f.write_text("vehicle,object,kind,area_m2,true_area_m2,variance_m4,pixel_area,dir_x,dir_y,"
                 "dir_z,fused\n"
                 "uav1,square_1,square,1.1,1.0,0.01,110.0,0.6,0.0,0.8,1\n"
                 "uav1,square_1,square,0.9,1.0,0.01,100.0,0.6,0.0,0.8,0\n")
    rows = bench._source_rows(f)
    (row,) = bench._residuals(rows)
    assert row[:3] == ("square", "uav1", "square_1")
    assert np.allclose(row[3:], [1.0, 0.1, 0.01, 100.0])
    assert np.isclose(bench._residuals(rows, analytic=True)[0][6], 110.0)


def test_pooling_objects_shared_over_seeds():
    """One object in three seeds: taken independent the pooled NEES has three times its dof;
    shared over the seeds, its own; two objects of different dofs in one group count as one of
    ``M^2 / (sum m / sqrt(d))^2``."""
    from sim.nees import pooled_reference

    rec = {"nodes_scored": 100, "nees": 1.2, "nees_dof": 2.0, "within_2sigma": 0.9,
           "rmse_rel": 0.01}
    objs = [dict(rec) for _ in range(3)]
    out = bench.pool(objs, ["square_1"] * 3)
    assert out["nees_interval"] == list(pooled_reference([100] * 3, [2.0] * 3).interval)
    assert np.allclose(out["nees_interval_shared"], pooled_reference([300], [2.0]).interval,
                       rtol=1e-12)
    lo, hi = out["nees_interval"]
    assert out["nees_interval_shared"][0] < lo and out["nees_interval_shared"][1] > hi
    mixed = bench.pool([dict(rec), {**rec, "nodes_scored": 300, "nees_dof": 8.0}], ["a", "a"])
    d = 400**2 / (100 / 2**0.5 + 300 / 8**0.5) ** 2
    assert np.allclose(mixed["nees_interval_shared"], pooled_reference([400], [d]).interval,
                       rtol=1e-12)
    assert "nees_interval_shared" not in bench.pool(objs)  # without groups: independent only
