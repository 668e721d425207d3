"""benchmarks/bench_pass_bias_size.py: the pass bias binned by the passes' pixel area."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from tests._benchmarks import load

bench = load("bench_pass_bias_size")


def test_size_table_against_a_hand_computation():
    """Passes drawn with a bias of sd sqrt(b / A) (b = 0.07 px) and a known white part: each
    bin's figure is sqrt(mean(m^2) - mean(w)) of its passes, and the fit recovers b."""
    rng = np.random.default_rng(4)
    a = np.exp(rng.uniform(np.log(60), np.log(40000), 4000))
    w = np.full(a.size, 1e-6)
    m = rng.normal(0, np.sqrt(0.07 / a + 1e-6))
    rows = [{"mean": float(x), "white": float(y), "pixel_area": float(z)}
            for x, y, z in zip(m, w, a, strict=True)]
    out = bench.size_table(rows, [150.0, 1500.0])
    assert [b["pixel_area"] for b in out["bins"]] == [[0.0, 150.0], [150.0, 1500.0],
                                                       [1500.0, None]]
    s = (a >= 150) & (a < 1500)
    assert out["bins"][1]["sd_rel"] == pytest.approx(math.sqrt(np.mean(m[s] ** 2) - 1e-6))
    assert out["bins"][1]["passes"] == int(s.sum())
    assert out["b_px"] == pytest.approx(0.07, rel=0.1)
    assert out["bins"][0]["sd_rel"] > 3 * out["bins"][2]["sd_rel"]  # small blobs, larger bias
    json.dumps(out, allow_nan=False)  # plain JSON


def test_small_run_and_bad_arguments(capsys):
    assert bench.main(["--kind", "cylinder", "--instances", "2", "--views", "4", "--json"]) == 0
    out = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert out["kind"] == "cylinder" and sum(b["passes"] for b in out["bins"]) == 2
    assert bench.main(["--focal-mm", "50"]) == 2
    assert "no area calibration" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        bench.main(["--bins", "400", "150"])
