"""fusion.rc = "auto": the schema, the plan, and the rc learnt at the end of a run."""

from __future__ import annotations

import copy
import json
from pathlib import Path

import numpy as np
import pytest

from fusion import replace_prior
from fusion.io import load_profile
from sim.plan import check_scenario
from sim.run import run_scenario
from sim.scenario import ScenarioValidationError, validate_scenario
from sim.scenario.settings import RC_AUTO_START

QUICK = Path(__file__).resolve().parents[2] / "scenarios" / "quick.toml"

BASE = {
    "name": "rc",
    "duration": 5.0,
    "world": {"size": [600.0, 600.0], "objects": [{"kind": "cylinder", "id": "cyl"}]},
    "vehicles": [{"type": "ugv", "id": "ugv1", "mission": {"target": "cyl"}}],
}


def _plan(rc):
    data = copy.deepcopy(BASE)
    data["fusion"] = {"rc": rc}
    return check_scenario(validate_scenario(data))


def test_auto_and_a_number_reach_the_plan():
    auto = _plan("auto").fusion
    assert auto.rc_auto is True and auto.rc == RC_AUTO_START
    fixed = _plan(0.3).fusion
    assert fixed.rc_auto is False and fixed.rc == 0.3


@pytest.mark.parametrize("bad", ["Auto", "learn", -1.0, 0.0])
def test_bad_rc_is_refused_at_its_key(bad):
    with pytest.raises(ScenarioValidationError,
                       match=r"fusion\.rc = .*: expected a number > 0 or 'auto'"):
        _plan(bad)


@pytest.mark.slow
def test_a_run_learns_one_shared_rc_per_object_and_every_profile_uses_it(tmp_path):
    scen = tmp_path / "quick_auto.toml"
    scen.write_text(QUICK.read_text() + '\n[fusion]\nrc = "auto"\n')
    summary, out = run_scenario(scen, out=tmp_path / "run", duration=4.0, save_frames=False)
    objects = summary["objects"]
    learnt = {name: e for name, e in objects.items() if "error" not in e["rc_auto"]}
    assert "cylinder_1" in learnt
    for name, e in learnt.items():
        rep = e["rc_auto"]
        assert e["rc"] == rep["rc"] and rep["start_rc"] == RC_AUTO_START
        assert e["rc"] != pytest.approx(RC_AUTO_START, rel=1e-3)  # the setting acts
        for node_rc in rep["rc_by_node"].values():  # the network settled: all nodes agree
            assert node_rc == pytest.approx(e["rc"], rel=1e-6)
        assert rep["rc_central"] == pytest.approx(e["rc"], rel=1e-6)
        assert rep["noise_ratio_central"] > 0
        assert e["ddf_rel_diff"] < 1e-9  # the swap kept nodes and central reference equal
        for f in (out / "profiles").glob(f"{name}_*.h5"):
            prof, _ = load_profile(f)
            assert float(prof.model.rc) == pytest.approx(e["rc"], rel=1e-12)
    assert json.loads((out / "summary.json").read_text())["objects"] == objects


# ---------------------------------------------------------------- fusion.trend
def _plan_trend(**fz):
    data = copy.deepcopy(BASE)
    data["fusion"] = fz
    return check_scenario(validate_scenario(data))


def test_trend_reaches_the_plan_and_every_profile_the_run_builds():
    from sim.reference import CentralFusion
    from sim.runner import Runner

    assert _plan_trend().fusion.trend == "none"
    plan = _plan_trend(trend="elevation")
    assert plan.fusion.trend == "elevation"
    ref = CentralFusion()
    ref.on_start(plan)
    assert ref._template.trend == "elevation"
    runner = Runner(plan, sensing="analytic")
    for v in runner.vehicles:
        assert v.node._template.trend == "elevation"


@pytest.mark.parametrize(("fz", "match"), [
    ({"trend": "slope"},
     r"fusion\.trend = 'slope': expected 'none', 'elevation' or 'projected'"),
    ({"trend": "elevation", "mesh": "ring"},
     r"fusion\.trend = 'elevation': expected 'none' with mesh = 'ring'"),
])
def test_bad_trend_is_refused_at_its_key(fz, match):
    with pytest.raises(ScenarioValidationError, match=match):
        _plan_trend(**fz)


@pytest.mark.slow
def test_a_run_with_the_trend_scores_and_saves_with_it(tmp_path):
    scen = tmp_path / "quick_trend.toml"
    scen.write_text(QUICK.read_text() + '\n[fusion]\nrc = "auto"\ntrend = "elevation"\n')
    summary, out = run_scenario(scen, out=tmp_path / "run", duration=4.0, save_frames=False)
    cyl = summary["objects"]["cylinder_1"]
    assert cyl["trend"] == "elevation" and len(cyl["trend_coef"]) == 2
    assert cyl["ddf_rel_diff"] < 1e-9
    prof, est = load_profile(out / "profiles" / "cylinder_1_fused.h5")
    assert prof.trend == "elevation"
    again = prof.estimate()  # the stored estimate is the trend's, not the flat walk's
    np.testing.assert_allclose(again.mean, est.mean, rtol=1e-10, atol=1e-12)
    flat = replace_prior(prof, prof.model.rc, trend="none").estimate()
    assert np.abs(flat.mean - est.mean).max() > 1e-6
