"""benchmarks/bench_area_bias.py: re-rendered views of a kept run against the run and the truth.

A 4 s run of ``scenarios/quick.toml`` is kept; the benchmark renders the UAV's views of the
square again at the recorded poses:

* at the run's own place they give the run's recorded area errors back (the same views, only
  the image noise drawn anew);
* moved by exactly one tile of the ground's texture (4 m) they give the same errors again, the
  texture, the sun and the view being the same there.

(The windows of the truth, ``CameraModel.window``, are tested in ``tests/sensors``.)
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np
import pytest

from sim.cli import main
from tests._benchmarks import load

ROOT = Path(__file__).resolve().parents[2]
bench = load("bench_area_bias")


def test_sun_lighting_points_to_the_sun():
    from sensors.render import Lighting

    d = np.array(bench.sun_lighting(Lighting(), 90.0, 30.0).sun_direction_enu)
    assert np.allclose(d, [math.cos(math.radians(30)), 0.0, 0.5], atol=1e-12)


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("quick") / "run"
    assert main(["run", str(ROOT / "scenarios" / "quick.toml"), "--out", str(out),
                 "--no-frames", "--no-progress", "--duration", "4"]) == 0
    return out


def test_views_rendered_again_give_the_run_s_errors_and_repeat_one_tile_away(quick_run):
    with (quick_run / "observations.csv").open(newline="") as fh:
        rows = [r for r in csv.DictReader(fh)
                if r["vehicle"] == "uav1" and r["object"] == "square_1" and r["fused"] == "1"]
    run_rel = np.array([float(r["area_m2"]) / float(r["true_area_m2"]) - 1 for r in rows])
    res = bench.measure(quick_run, "uav1", "square_1", views=len(rows), window=48,
                        shifts_m=[[0.0, 0.0], [4.0, 0.0]])
    assert res["n"] >= 2 * len(rows) - 2
    here, tile = res["per_site_area_mean"]
    # only the noise is new: the means agree within a few of its standard errors
    se = res["area"]["view_sd"] * math.sqrt(2.0 / len(rows))
    print("run", run_rel.mean(), "again", here, "one tile away", tile, "se", se)
    assert abs(here - run_rel.mean()) < 4 * se + 1e-3
    assert abs(tile - here) < 1e-3
    assert all(np.isfinite([res["px"]["mean"], res["z_mean"]]))
