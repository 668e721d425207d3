"""The main job: the paper's field trial from flight to fused profiles (about 3 min wall).

Claims checked (scenario runner issue, "What it must show"):

* ``angprof run`` completes ``scenarios/paper_field.toml`` with no argument but the output dir;
* the cylinder's fused 2D profile against A(e) = 2 r h cos(e) + pi r^2 sin(e), over the nodes
  whose posterior sigma is below 10 % of the mean true area (upper hemisphere): RMSE <= 8 % of
  the true mean there, NEES in [0.25, 3] (the honesty issue's per-object bounds) and at least
  0.85 of the nodes with |error| <= 2 sigma;
* the air-only and ground-only contributions sit in their own elevation bands (Fig. 5d);
* every node's decentralised profile equals the central fusion of all observations (1e-9).
"""

import json

import pytest

from sim.cli import main


@pytest.fixture(scope="module")
def paper_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("paper") / "run"
    assert main(["run", "--out", str(out), "--no-frames", "--no-progress"]) == 0
    return out, json.loads((out / "summary.json").read_text())


@pytest.mark.slow
def test_paper_field_completes(paper_run):
    out, s = paper_run
    assert s["complete"] is True and s["scenario"] == "paper_field"
    assert s["sim_s"] == pytest.approx(180.0)
    assert s["dropped_frames"] == 0
    for name in ("trajectory.png", "cylinder_1_maps.png", "views_uav1.png", "views_ugv1.png",
                 "closeups_uav1.png", "closeups_ugv1.png"):
        assert (out / "plots" / name).stat().st_size > 10_000


@pytest.mark.slow
def test_cylinder_profile_is_accurate_and_honest(paper_run):
    _, s = paper_run
    cyl = s["objects"]["cylinder_1"]
    assert cyl["nodes_scored"] >= 50
    # the honesty issue's per-object bounds (its 0.88-0.99 within 2 sigma is for the pool)
    assert cyl["rmse_rel"] <= 0.08
    assert 0.25 <= cyl["nees"] <= 3.0
    assert cyl["within_2sigma"] >= 0.85


@pytest.mark.slow
def test_air_and_ground_contributions_sit_in_their_own_bands(paper_run):
    _, s = paper_run
    bands = {k: v["observed_elevation_band_deg"]
             for k, v in s["objects"]["cylinder_1"]["contributions"].items()}
    air, ground = bands["uav1"], bands["ugv1"]
    assert ground[1] < air[0]
    assert air[0] > 20.0 and ground[1] < 10.0


@pytest.mark.slow
def test_decentralised_equals_central(paper_run):
    _, s = paper_run
    assert s["ddf_max_rel_diff"] <= 1e-9
    for o in s["objects"].values():
        assert o["ddf_rel_diff"] <= 1e-9
