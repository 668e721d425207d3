"""benchmarks/bench_pass_bias_size.py: the pass bias binned by the passes' pixel area."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from sim.calibrate import pass_bias_bins
from tests._benchmarks import load

bench = load("bench_pass_bias_size")


def test_size_table_against_a_hand_computation():
    """Passes drawn with a bias of sd sqrt(0.07 / A + 1e-6) and a known white part: each bin's
    figure is sqrt(mean(m^2) - mean(w)) of its passes, the law is the fitted one, and each bin's
    z RMS about it lies in its honest range."""
    from sim.calibrate import fit_pass_bias_size

    rng = np.random.default_rng(4)
    a = np.exp(rng.uniform(np.log(60), np.log(40000), 4000))
    w = np.full(a.size, 1e-6)
    m = rng.normal(0, np.sqrt(0.07 / a + 2e-6))
    rows = [{"mean": float(x), "white": float(y), "pixel_area": float(z)}
            for x, y, z in zip(m, w, a, strict=True)]
    out = pass_bias_bins(rows, [150.0, 1500.0])
    assert [b["pixel_area"] for b in out["bins"]] == [[0.0, 150.0], [150.0, 1500.0],
                                                       [1500.0, None]]
    s = (a >= 150) & (a < 1500)
    assert out["bins"][1]["sd_rel"] == pytest.approx(math.sqrt(np.mean(m[s] ** 2) - 1e-6))
    assert out["bins"][1]["passes"] == int(s.sum())
    law = fit_pass_bias_size(m, w, a)
    assert out["law"] == law.model_dump(mode="json")
    assert out["bins"][1]["sd_law"] == pytest.approx(math.sqrt(np.mean(law.sd(a[s]) ** 2)))
    assert law.power == pytest.approx(1.0, abs=0.1)
    assert law.sd_ref_rel == pytest.approx(math.sqrt(0.07 / 1000), rel=0.1)
    for b in out["bins"]:
        assert b["z_rms_range"][0] < b["z_rms"] < b["z_rms_range"][1]
    assert out["bins"][0]["sd_rel"] > 3 * out["bins"][2]["sd_rel"]  # small blobs, larger bias
    assert "within_z_sd" not in out["bins"][0]  # rows without the views' scatter
    json.dumps(out, allow_nan=False)  # plain JSON
    wz2 = rng.uniform(0.2, 1.5, a.size)
    for r, x in zip(rows, wz2, strict=True):
        r["within_z2"] = float(x)
    got = pass_bias_bins(rows, [150.0, 1500.0])["bins"][1]["within_z_sd"]
    assert got == pytest.approx(math.sqrt(np.mean(wz2[s])))


def test_a_wrong_law_shows_in_the_bins():
    """The bins' z RMS fails where the passes do not follow the law's form (a bias only below
    200 px and none above)."""
    rng = np.random.default_rng(5)
    a = np.exp(rng.uniform(np.log(60), np.log(40000), 4000))
    w = np.full(a.size, 1e-6)
    m = rng.normal(0, np.where(a < 200, 0.03, 0.0) + 1e-3)
    rows = [{"mean": float(x), "white": float(y), "pixel_area": float(z)}
            for x, y, z in zip(m, w, a, strict=True)]
    bins = pass_bias_bins(rows, [150.0, 400.0, 1500.0])["bins"]
    assert any(not (b["z_rms_range"][0] < b["z_rms"] < b["z_rms_range"][1]) for b in bins)


def test_small_run_and_bad_arguments(capsys):
    assert bench.main(["--kind", "cylinder", "--instances", "2", "--views", "4", "--json"]) == 0
    out = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert out["kind"] == "cylinder" and sum(b["passes"] for b in out["bins"]) == 2
    assert all(b["within_z_sd"] > 0 for b in out["bins"])  # measure_pass_bias's rows carry it
    assert bench.main(["--focal-mm", "50"]) == 2
    assert "no area calibration" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        bench.main(["--bins", "400", "150"])
