"""Planning gains against dense determinants, pseudo-information and the greedy rate."""

from __future__ import annotations

import numpy as np
import pytest

from fusion import AngularProfile, icosphere, ring
from fusion.errors import FusionValueError, NotObservableError
from fusion.planning import (
    GainEvaluator,
    PredictedViews,
    best_rate,
    entropy,
    planning_factor,
    predicted_sigma,
    with_views,
)


def _band(rng, m, el_lo, el_hi):
    az = rng.uniform(0, 2 * np.pi, m)
    el = rng.uniform(el_lo, el_hi, m)
    return np.column_stack([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])


def _dense_gain(profile, views, shift):
    """1/2 log(|Y + dY| / |Y|) with dense determinants (the reference)."""
    Y = profile.Y.toarray() + shift * np.eye(profile.size)
    after = with_views(profile, [views])
    Ya = after.Y.toarray() + shift * np.eye(profile.size)
    return 0.5 * (np.linalg.slogdet(Ya)[1] - np.linalg.slogdet(Y)[1])


@pytest.fixture
def observed():
    rng = np.random.default_rng(14)
    p = AngularProfile(icosphere(2), n=1, rc=0.5)
    d = _band(rng, 40, 0.3, 0.5)
    p.observe(d, rng.normal(3.0, 0.1, 40), 0.05)
    return p


@pytest.mark.parametrize("method", ["barycentric", "nearest"])
def test_gains_match_dense_determinants(observed, method):
    rng = np.random.default_rng(1)
    cands = [
        PredictedViews(_band(rng, m, lo, lo + 0.1), rng.uniform(0.02, 0.2, m))
        for m, lo in ((1, 0.0), (30, 0.2), (200, 0.8), (60, 1.3))
    ]
    ev = GainEvaluator(observed, method=method)
    got = ev.gains([*cands, None, PredictedViews.empty()])
    p = observed.copy()
    want = []
    for c in cands:
        after = p.copy()
        after.observe(c.directions, np.zeros(len(c)), c.variance, method=method)
        Y, Ya = p.Y.toarray(), after.Y.toarray()
        want.append(0.5 * (np.linalg.slogdet(Ya)[1] - np.linalg.slogdet(Y)[1]))
    np.testing.assert_allclose(got[:4], want, rtol=1e-8, atol=1e-10)
    assert got[4] == 0.0 and got[5] == 0.0
    assert ev.last_union > 3


def test_weak_prior_before_first_observation():
    p = AngularProfile(icosphere(2), n=1, rc=0.5)
    with pytest.raises(NotObservableError):
        GainEvaluator(p)
    rng = np.random.default_rng(2)
    v = PredictedViews(_band(rng, 50, 0.2, 0.4), 0.1)
    got = GainEvaluator(p, prior_var=100.0).gains([v])[0]
    assert got == pytest.approx(_dense_gain(p, v, 1e-2), rel=1e-9)
    # the prior is used: a weaker prior gives a larger first gain
    assert GainEvaluator(p, prior_var=1e4).gains([v])[0] > got + 1.0


def test_multi_component_profile_matches_dense():
    rng = np.random.default_rng(3)
    p = AngularProfile(ring(24), n=2, rc=[[0.3, 0.05], [0.05, 0.2]])
    d = _band(rng, 10, 0.0, 0.0)
    p.observe(d, rng.normal(size=(10, 2)), 0.1)
    v = PredictedViews(_band(rng, 15, 0.0, 0.0), rng.uniform(0.05, 0.3, 15))
    got = GainEvaluator(p).gains([v])[0]
    assert got == pytest.approx(_dense_gain(p, v, 0.0), rel=1e-9)


def test_pseudo_information_reduces_the_gain_of_the_same_views(observed):
    rng = np.random.default_rng(4)
    v = PredictedViews(_band(rng, 80, 1.0, 1.2), 0.05)
    other = PredictedViews(_band(rng, 80, 0.0, 0.1), 0.05)
    g0 = GainEvaluator(observed).gains([v, other])
    announced = with_views(observed, [v])
    g1 = GainEvaluator(announced).gains([v, other])
    assert g1[0] < 0.5 * g0[0]  # an announced orbit takes most of its own gain
    assert g1[1] == pytest.approx(g0[1], rel=0.05)  # a far-away band is almost untouched
    # the caller's profile is not changed
    np.testing.assert_array_equal(GainEvaluator(observed).gains([v]), g0[:1])


def test_entropy_and_predicted_sigma(observed):
    rng = np.random.default_rng(5)
    v = PredictedViews(_band(rng, 100, 0.9, 1.1), 0.05)
    h0 = entropy(observed)
    g = GainEvaluator(observed).gains([v])[0]
    assert entropy(with_views(observed, [v])) == pytest.approx(h0 - g, rel=1e-10, abs=1e-9)
    s0 = predicted_sigma(observed, [])
    s1 = predicted_sigma(observed, [v])
    assert s1.shape == (observed.mesh.N, 1)
    el = observed.mesh.elevation
    near = (el > 0.9) & (el < 1.1)
    assert np.all(s1 <= s0 + 1e-12) and np.median(s1[near] / s0[near]) < 0.7
    dense = np.sqrt(np.diag(np.linalg.inv(with_views(observed, [v]).Y.toarray())))
    np.testing.assert_allclose(s1[:, 0], dense, rtol=1e-8)
    f = planning_factor(observed, prior_var=1.0)
    assert f.logdet() > planning_factor(observed).logdet()


def test_best_rate_and_errors():
    best, rates = best_rate([1.0, 3.0, 2.0], [1.0, 6.0, 2.0])
    assert best == 0 and rates.tolist() == [1.0, 0.5, 1.0]
    with pytest.raises(FusionValueError, match=r"costs\[1\]"):
        best_rate([1.0, 2.0], [1.0, 0.0])
    with pytest.raises(FusionValueError, match=r"gains\[0\]"):
        best_rate([np.nan], [1.0])
    with pytest.raises(FusionValueError, match=r"variance\[1\]"):
        PredictedViews(np.eye(3), [1.0, -1.0, 1.0])
    with pytest.raises(FusionValueError, match="variance: expected shape"):
        PredictedViews(np.eye(3), [1.0, 1.0])
    with pytest.raises(FusionValueError, match="prior_var"):
        planning_factor(AngularProfile(ring(8)), prior_var=0.0)


def _lap_views(rng, m, el, wobble=0.05):
    """Views along one lap (a closed path at about one elevation), as a planner predicts."""
    az = np.linspace(0.0, 2 * np.pi, m, endpoint=False) + rng.uniform(0, 2 * np.pi)
    e = el + wobble * np.sin(3 * az)
    return np.column_stack([np.cos(e) * np.cos(az), np.cos(e) * np.sin(az), np.sin(e)])


@pytest.mark.parametrize("capacitance", ["cholesky", "lu"])
def test_packed_gains_on_laps_match_dense_determinants(capacitance):
    """Many candidates packed end to end, at level 3 (642 nodes): the same gains as dense
    determinants of Y and Y + dY, including a candidate without a view between the others,
    by either form of the capacitance determinant."""
    rng = np.random.default_rng(6)
    p = AngularProfile(icosphere(3), n=1, rc=0.5)
    first = _lap_views(rng, 300, 0.4)
    p.observe(first, rng.normal(2.0, 0.1, 300), 0.05)
    views = [PredictedViews(_lap_views(rng, m, el), rng.uniform(0.02, 0.2, m))
             for m, el in ((400, 0.2), (250, 0.7), (600, 1.1), (120, 0.4))]
    cands = [views[0], None, *views[1:]]
    ev = GainEvaluator(p, capacitance=capacitance)
    counts = [0 if c is None else len(c) for c in cands]
    got = ev.gains_packed(np.concatenate([v.directions for v in views]),
                          np.concatenate([v.variance for v in views]), counts)
    assert got[1] == 0.0
    want = [_dense_gain(p, v, 0.0) for v in views]
    np.testing.assert_allclose(got[[0, 2, 3, 4]], want, rtol=1e-8)
    np.testing.assert_allclose(ev.gains(cands), got, rtol=1e-12)
    assert ev.last_union > 100
    assert ev.last_fallbacks == 0


def test_symmetric_form_matches_lu_and_falls_back_on_singular_couplings():
    """The Cholesky form ``det(I + L^T P L)`` against LU and dense determinants, on a
    multi-component profile, and with views exactly at nodes: their two other cell nodes get
    weight 0, so ``dY_UU`` is singular and that candidate is evaluated by LU (exactly)."""
    rng = np.random.default_rng(7)
    mesh = icosphere(2)
    p = AngularProfile(mesh, n=2, rc=[[0.4, 0.1], [0.1, 0.3]])
    p.observe(_lap_views(rng, 80, 0.3), rng.normal(size=(80, 2)), 0.05)
    on_nodes = mesh.nodes[(mesh.elevation > 0.5) & (mesh.elevation < 0.9)]
    views = [PredictedViews(_lap_views(rng, 150, 0.6), rng.uniform(0.02, 0.2, 150)),
             PredictedViews(on_nodes, 0.05),
             PredictedViews(_lap_views(rng, 90, -0.2, wobble=0.2), 0.1)]
    want = [_dense_gain(p, v, 1e-3) for v in views]
    chol = GainEvaluator(p, prior_var=1e3)
    got = chol.gains(views)
    assert chol.last_fallbacks == 1
    lu = GainEvaluator(p, prior_var=1e3, capacitance="lu")
    np.testing.assert_allclose(got, lu.gains(views), rtol=1e-11)
    assert lu.last_fallbacks == 0
    np.testing.assert_allclose(got, want, rtol=1e-8)
    with pytest.raises(FusionValueError, match="capacitance: expected 'cholesky' or 'lu'"):
        GainEvaluator(p, prior_var=1e3, capacitance="qr")


def test_packed_gains_errors(observed):
    ev = GainEvaluator(observed)
    d = np.eye(3)
    with pytest.raises(FusionValueError, match=r"counts\[1\]"):
        ev.gains_packed(d, np.ones(3), [4, -1])
    with pytest.raises(FusionValueError, match="sum of counts"):
        ev.gains_packed(d, np.ones(3), [1, 1])
    with pytest.raises(FusionValueError, match=r"variance\[2\]"):
        ev.gains_packed(d, [1.0, 1.0, np.inf], [3])
    with pytest.raises(FusionValueError, match="counts: expected a 1-D integer"):
        ev.gains_packed(d, np.ones(3), [1.5, 1.5])
    with pytest.raises(FusionValueError, match="directions"):
        ev.gains_packed(5.0 * d, np.ones(3), [3])  # not unit vectors
    assert ev.gains_packed(np.zeros((0, 3)), np.zeros(0), [0, 0]).tolist() == [0.0, 0.0]
