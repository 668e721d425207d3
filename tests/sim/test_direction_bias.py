"""fusion.direction_bias = "calibrated": the share one direction repeats, measured and considered.

The calibration's statistic (:func:`sim.calibrate.direction_share_statistic`) is checked on
passes drawn from its own model with known shares; the considered term
(:func:`sim.reference.direction_information`) against the profile's own observation update and
against a Monte Carlo of the biases it describes; the setting against a short run.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from fusion import AngularProfile, FusionValueError, consider_bias, icosphere
from fusion.io import load_profile
from sim.calibrate import direction_share_statistic
from sim.errors import SimError
from sim.evaluate import direction_frac, direction_sources
from sim.reference import bias_information, direction_information
from sim.run import run_scenario
from sim.scenario import ScenarioValidationError

from .test_pass_bias_consider import _plan, fused_rows  # the same small scenario, CSV reader

QUICK = Path(__file__).resolve().parents[2] / "scenarios" / "quick.toml"


def _passes(rng, n_pass, views, pass_sd, frac, frame):
    """Passes of twice-rendered views, z = u_p + g_v + f_vd (the statistic's model)."""
    out = []
    for _ in range(n_pass):
        u = pass_sd * rng.standard_normal()
        g = np.sqrt(frac) * rng.standard_normal((views, 1))
        out.append(u + g + np.sqrt(frame) * rng.standard_normal((views, 2)))
    return out


def test_the_statistic_recovers_the_shares_it_was_drawn_with():
    rng = np.random.default_rng(20)
    for frac, frame in ((0.4, 0.3), (0.05, 0.8), (0.7, 0.1)):
        st = direction_share_statistic(_passes(rng, 300, 16, 0.6, frac, frame),
                                       np.random.default_rng(1))
        assert abs(st["frac"] - frac) < 4 * st["frac_se"] + 1e-3, (frac, st)
        assert st["frame_frac"] == pytest.approx(frame, rel=0.08)
        assert 0.0 < st["frac_se"] < 0.05
    # the pass's own bias is not counted as the direction's
    a = direction_share_statistic(_passes(np.random.default_rng(3), 300, 16, 0.0, 0.3, 0.3),
                                  np.random.default_rng(1))
    b = direction_share_statistic(_passes(np.random.default_rng(3), 300, 16, 3.0, 0.3, 0.3),
                                  np.random.default_rng(1))
    assert b["frac"] == pytest.approx(a["frac"], abs=1e-9)


def test_the_statistic_refuses_what_it_cannot_use():
    rng = np.random.default_rng(0)
    good = _passes(rng, 3, 8, 0.5, 0.3, 0.3)
    with pytest.raises(SimError, match="1 passes, need >= 2"):
        direction_share_statistic(good[:1], rng)
    with pytest.raises(SimError, match=r"pass 1 has shape \(8, 3\)"):
        direction_share_statistic([good[0], np.zeros((8, 3))], rng)
    bad = [good[0], good[1].copy()]
    bad[1][2, 0] = np.nan
    with pytest.raises(SimError, match="pass 1 holds a value that is not finite"):
        direction_share_statistic(bad, rng)


def _views(rng, m=500):
    el = rng.uniform(0.4, 0.9, m)
    az = rng.uniform(0, 2 * np.pi, m)
    d = np.column_stack([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
    truth = 2.0 + np.sin(el)
    r = (0.01 * truth * rng.uniform(0.5, 2.0, m)) ** 2
    return d, truth, r


@pytest.mark.parametrize("method", ["barycentric", "nearest"])
def test_node_biases_enter_as_the_profile_own_update_would_take_them(method):
    """sum_k xi_k y_k is the information vector of the observations' direction errors
    ``g_i sum_k w_ik xi_k``, built here from the mesh's own cells and weights, and those errors
    have the variance ``f R_i``."""
    rng = np.random.default_rng(5)
    mesh = icosphere(2)
    d, _, r = _views(rng)
    f = 0.4
    tpl = AngularProfile(mesh, 1, rc=1e-3)
    M = direction_information(tpl, d, r, f, method)
    assert M.shape == (mesh.N, mesh.N)
    if method == "nearest":
        nodes, w = mesh.nearest(d)[:, None], np.ones((len(d), 1))
    else:
        cell, w = mesh.locate(d)
        nodes = mesh.cells[cell]
    g = np.sqrt(f * r) / np.linalg.norm(w, axis=1)
    xi = rng.standard_normal(mesh.N)
    b = g * np.sum(w * xi[nodes], axis=1)
    y_b = bias_information(tpl, d, b, r, np.ones_like(b), method)
    np.testing.assert_allclose(M @ xi, y_b, rtol=1e-10, atol=1e-12 * np.abs(y_b).max())
    # the bias's variance per observation, over draws of the node field
    draws = rng.standard_normal((4000, mesh.N))
    bb = g * np.einsum("mk,smk->sm", w, draws[:, nodes])
    ratio = bb.var(axis=0) / (f * r)
    assert ratio.mean() == pytest.approx(1.0, abs=0.02)
    # untouched nodes have no column; f = 0 none at all
    touched = np.unique(nodes)
    assert set(np.flatnonzero(np.diff(M.tocsc().indptr))) == set(touched.tolist())
    none = direction_information(tpl, d, r, 0.0, method)
    assert none.nnz == 0 and direction_sources({"v": none}, "fused") == []


def test_the_considered_variance_is_what_the_node_biases_do_to_the_estimate():
    """Monte Carlo: draw the node field, add its errors to the observations, and the estimate's
    spread at every node is the considered variance's increment (the estimate is linear in the
    observations, so the increment is exact; 600 draws give it within ~15 %)."""
    rng = np.random.default_rng(11)
    mesh = icosphere(2)
    d, truth, r = _views(rng, 400)
    f = 0.5
    cell, w = mesh.locate(d)
    nodes = mesh.cells[cell]
    g = np.sqrt(f * r) / np.linalg.norm(w, axis=1)
    for trend in ("none", "projected"):
        tpl = AngularProfile(mesh, 1, rc=1e-3, trend=trend)
        clean = tpl.copy()
        clean.observe(d, truth, r)
        e0 = clean.estimate()
        M = direction_information(tpl, d, r, f, "barycentric")
        con = consider_bias(clean, e0, direction_sources({"v": M}, "fused"))
        add = (con.var - e0.var).ravel()
        shifts = []
        for _ in range(600):
            xi = rng.standard_normal(mesh.N)
            p = tpl.copy()
            p.observe(d, truth + g * np.sum(w * xi[nodes], axis=1), r)
            shifts.append(p.estimate().mean.ravel() - e0.mean.ravel())
        emp = np.var(np.array(shifts), axis=0)
        seen = add > 0.05 * add.max()
        assert seen.sum() > 20
        np.testing.assert_allclose(emp[seen] / add[seen], 1.0, atol=0.3)
        assert np.median(emp[seen] / add[seen]) == pytest.approx(1.0, abs=0.08)
        np.testing.assert_allclose(con.mean, e0.mean)  # the estimate itself is unchanged


def test_direction_information_refuses_bad_values_by_name():
    mesh = icosphere(1)
    tpl = AngularProfile(mesh, 1, rc=1e-3)
    d = np.tile([[0.0, 0.6, 0.8]], (3, 1))
    with pytest.raises(FusionValueError, match=r"frac=1\.5"):
        direction_information(tpl, d, np.ones(3), 1.5, "barycentric")
    with pytest.raises(FusionValueError, match=r"r\[1\]=-1\.0"):
        direction_information(tpl, d, np.array([1.0, -1.0, 1.0]), 0.3, "barycentric")
    with pytest.raises(FusionValueError, match=r"r\[2\]=nan"):
        direction_information(tpl, d, np.array([1.0, 1.0, np.nan]), 0.3, "barycentric")
    with pytest.raises(FusionValueError, match="3 directions for 2 variances"):
        direction_information(tpl, d, np.ones(2), 0.3, "barycentric")
    with pytest.raises(FusionValueError, match="2 components"):
        direction_information(AngularProfile(mesh, 2, rc=1e-3), d, np.ones(3), 0.3,
                              "barycentric")


def test_sources_are_the_touched_columns_of_each_vehicle():
    import scipy.sparse as sp

    a = sp.csc_matrix(np.array([[1.0, 0.0, 2.0], [0.0, 0.0, 3.0], [4.0, 0.0, 0.0]]))
    b = sp.csc_matrix(np.array([[0.0, 5.0, 0.0], [0.0, 6.0, 0.0], [0.0, 0.0, 0.0]]))
    fused = direction_sources({"a": a, "b": b}, "fused")
    assert [list(y) for y, _ in fused] == [[1.0, 0.0, 4.0], [2.0, 3.0, 0.0], [5.0, 6.0, 0.0]]
    assert {s for _, s in fused} == {1.0}
    assert [list(y) for y, _ in direction_sources({"a": a, "b": b}, "b")] == [[5.0, 6.0, 0.0]]
    assert direction_sources({"a": a}, "c") == []


def test_the_setting_reads_each_vehicles_file_and_none_gives_zero():
    from sim.calibrate import area_model_for

    plan = _plan(direction_bias="calibrated")
    assert plan.fusion.direction_bias == "calibrated"
    ids = {name: oid for oid, name in plan.profiled.items()}
    fr = direction_frac(plan)
    for v in plan.vehicles:
        m = area_model_for(v.camera)
        assert fr[ids["cyl"]][v.name] == m.direction_frac("cylinder")
        assert fr[ids["veh"]][v.name] == m.direction_frac("vehicle")
        assert m.params("cylinder").direction is not None  # the shipped files measured it
        assert 0.0 < fr[ids["cyl"]][v.name] < 1.0
    assert direction_frac(_plan())[ids["cyl"]] == {"ugv1": 0.0, "uav1": 0.0}  # default: none
    with pytest.raises(ScenarioValidationError, match=r"fusion\.direction_bias = 'yes'"):
        _plan(direction_bias="yes")


@pytest.mark.slow
def test_a_run_considers_the_direction_bias_in_its_sigma_only(tmp_path):
    from sim.calibrate import area_model_for
    from sim.plan import plan_run
    from sim.scenario import load_scenario

    scen = tmp_path / "quick_db.toml"
    scen.write_text(QUICK.read_text() + '\n[fusion]\ndirection_bias = "calibrated"\n')
    summary, out = run_scenario(scen, out=tmp_path / "run", duration=4.0, save_frames=False)
    cams = {v.name: v.camera for v in plan_run(load_scenario(scen)).vehicles}
    cyl = summary["objects"]["cylinder_1"]
    assert cyl["direction_frac"] == {v: area_model_for(c).direction_frac("cylinder")
                                     for v, c in cams.items()}
    prof, est = load_profile(out / "profiles" / "cylinder_1_fused.h5")
    white = prof.estimate()
    rows = fused_rows(out, "cylinder_1")
    assert rows
    tpl = AngularProfile(prof.mesh, 1, trend=prof.trend)
    info = {}
    for v, rs in rows.items():  # rebuilt from the CSV, the model's share of each variance
        info[v] = direction_information(
            tpl, np.array([[float(r[f"dir_{c}"]) for c in "xyz"] for r in rs]),
            np.array([float(r["variance_m4"]) for r in rs]),
            area_model_for(cams[v]).direction_frac("cylinder"), "barycentric")
    ref = consider_bias(prof, white, direction_sources(info, "fused"))
    np.testing.assert_allclose(est.var, ref.var, rtol=1e-9)  # the stored sigma considers it
    np.testing.assert_allclose(est.mean, white.mean, rtol=1e-10, atol=1e-12)
    assert (est.var > white.var * (1 + 1e-3)).any()  # the setting acts
