"""The honest NEES's reference distribution (sim.nees) against Monte Carlo and closed forms."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import stats

from fusion import AngularProfile, consider_bias, icosphere
from sim.evaluate import honest_draws, score_profile
from sim.nees import LEVEL, nees_reference, pooled_reference, ratio_within
from tests.fusion.test_evidence import _directions


def _nees_draws(cov: np.ndarray, rng: np.random.Generator, k: int = 20000) -> np.ndarray:
    """``k`` draws of mean(e_i^2 / C_ii), ``e ~ N(0, cov)``."""
    L = np.linalg.cholesky(cov + 1e-12 * np.eye(len(cov)) * np.diag(cov).max())
    e = rng.standard_normal((k, len(cov))) @ L.T
    return np.mean(e**2 / np.diag(cov), axis=1)


def _smooth_cov(m: int, length: float, bias: float, rng: np.random.Generator) -> np.ndarray:
    """Node errors like a profile's: a squared-exponential field over a ring of ``m`` nodes,
    uneven sigmas, plus a shared relative bias (rank one)."""
    x = np.linspace(0.0, 1.0, m)
    K = np.exp(-0.5 * ((x[:, None] - x[None, :]) / length) ** 2)
    s = rng.uniform(0.5, 2.0, m)
    a = rng.uniform(0.8, 1.2, m)
    return s[:, None] * K * s[None, :] + bias**2 * np.outer(a, a)


def test_limits_independent_nodes_and_one_shared_error():
    m = 40
    ind = nees_reference(np.diag(np.linspace(1.0, 5.0, m)))
    assert ind.dof == pytest.approx(m)
    lo, hi = stats.chi2.ppf([0.025, 0.975], m) / m
    assert ind.interval == pytest.approx((lo, hi))
    one = nees_reference(np.outer(np.arange(1.0, m + 1), np.arange(1.0, m + 1)))
    assert one.dof == pytest.approx(1.0)
    # an honest estimator whose error is one shared draw falls below 0.25 with probability 0.38
    assert stats.chi2.cdf(0.25, 1) == pytest.approx(0.383, abs=1e-3)
    assert one.p_value(0.25) == pytest.approx(2 * stats.chi2.cdf(0.25, 1))
    assert one.p_value(1e9) == pytest.approx(0.0, abs=1e-12)
    assert np.isnan(one.p_value(float("nan")))


@pytest.mark.parametrize(("length", "bias"), [(0.02, 0.0), (0.1, 0.0), (0.05, 2.0), (0.3, 1.0)])
def test_interval_holds_its_probability_over_monte_carlo_draws(length, bias):
    """The Satterthwaite interval against draws of correlated Gaussian node errors: the mean
    is 1, the variance is the exact 2 sum rho^2 / m^2, and the NEES falls outside the 95 %
    interval about 5 % of the time (2.5 .. 8 %: the two-moment match is not exact in the
    tails)."""
    rng = np.random.default_rng(int(100 * length + 10 * bias))
    cov = _smooth_cov(60, length, bias, rng)
    ref = nees_reference(cov)
    draws = _nees_draws(cov, rng)
    assert draws.mean() == pytest.approx(1.0, abs=0.03)
    assert draws.var() == pytest.approx(2.0 / ref.dof, rel=0.06)
    outside = np.mean((draws < ref.interval[0]) | (draws > ref.interval[1]))
    assert 0.025 <= outside <= 0.08, (ref, outside)
    p = np.array([ref.p_value(v) for v in draws[:2000]])
    assert np.mean(p < 1 - LEVEL) == pytest.approx(outside, abs=0.02)


@pytest.mark.parametrize(("length", "bias"), [(0.02, 0.0), (0.3, 1.0)])
def test_p_within_against_monte_carlo_draws(length, bias):
    """How often an honest NEES meets fixed bounds (the issue's 0.7-1.4 and 0.25-3): the
    Satterthwaite probability against draws of correlated node errors (within 0.06: the
    two-moment match is not exact for a few dominant eigenvalues; 0.70 against 0.76 of the
    draws for 0.25-3 with a shared bias), and the closed forms of one shared draw."""
    rng = np.random.default_rng(int(100 * length + 10 * bias) + 1)
    cov = _smooth_cov(60, length, bias, rng)
    ref = nees_reference(cov)
    draws = _nees_draws(cov, rng)
    for lo, hi in ((0.7, 1.4), (0.25, 3.0)):
        seen = float(np.mean((draws >= lo) & (draws <= hi)))
        assert ref.p_within(lo, hi) == pytest.approx(seen, abs=0.06), (lo, hi)
    one = nees_reference(np.ones((5, 5)))
    assert one.p_within(0.25, 3.0) == pytest.approx(stats.chi2.cdf(3, 1) - stats.chi2.cdf(0.25, 1))
    assert one.p_within(0.0, 1e9) == pytest.approx(1.0)
    for bad in ((1.4, 0.7), (-0.1, 1.0), (0.7, float("nan"))):
        with pytest.raises(ValueError, match="bounds"):
            one.p_within(*bad)


def test_pooled_reference_against_monte_carlo_over_independent_objects():
    rng = np.random.default_rng(7)
    covs = [_smooth_cov(m, ell, b, rng) for m, ell, b in ((30, 0.05, 1.0), (80, 0.02, 0.0),
                                                          (50, 0.2, 2.0))]
    refs = [nees_reference(c) for c in covs]
    nodes = [len(c) for c in covs]
    pooled = pooled_reference(nodes, [r.dof for r in refs])
    draws = sum(m * _nees_draws(c, rng) for m, c in zip(nodes, covs, strict=True)) / sum(nodes)
    assert draws.var() == pytest.approx(2.0 / pooled.dof, rel=0.06)
    outside = np.mean((draws < pooled.interval[0]) | (draws > pooled.interval[1]))
    assert 0.025 <= outside <= 0.08
    assert pooled.dof >= min(r.dof for r in refs)  # never wider than the widest alone


@pytest.mark.parametrize(("args", "match"), [
    ((np.ones((2, 3)),), r"cov: expected a non-empty \(m, m\) matrix; got shape \(2, 3\)"),
    ((np.zeros((0, 0)),), r"got shape \(0, 0\)"),
    ((np.array([[1.0, np.nan], [np.nan, 1.0]]),), r"cov\[0, 1\] = nan, expected finite"),
    ((np.diag([1.0, 0.0]),), r"cov\[1, 1\] = 0.0, expected a variance > 0"),
])
def test_bad_covariances_are_refused(args, match):
    with pytest.raises(ValueError, match=match):
        nees_reference(*args)


@pytest.mark.parametrize(("nodes", "dofs", "match"), [
    ([10, 20], [1.0], r"expected two equal non-empty lists"),
    ([], [], r"expected two equal non-empty lists"),
    ([10, 0], [1.0, 2.0], r"nodes\[1\] = 0.0, expected a finite number > 0"),
    ([10, 20], [1.0, float("inf")], r"dofs\[1\] = inf"),
])
def test_bad_pools_are_refused(nodes, dofs, match):
    with pytest.raises(ValueError, match=match):
        pooled_reference(nodes, dofs)


def _profile_and_sources():
    mesh = icosphere(2)
    rng = np.random.default_rng(3)
    d = _directions(rng, mesh, 400)
    d = d[d[:, 2] > 0.3][:200]
    a = 1.0 + d[:, 2]
    p = AngularProfile(mesh, rc=1e-3, trend="projected")
    p.observe(d, a + 0.01 * rng.standard_normal(len(d)), 1e-4)
    return p, [(p.y, 0.02)]


def test_score_profile_gives_the_reference_of_its_scored_nodes():
    """With sources: the bias shared by every node cuts the effective degrees of freedom; the
    reference's p is the one of the NEES scored."""
    p, sources = _profile_and_sources()
    truth = lambda d: 1.0 + d[:, 2]  # noqa: E731
    plain = score_profile(p, p.estimate(), truth, sources=[])
    est = consider_bias(p, p.estimate(), sources)
    biased = score_profile(p, est, truth, sources=sources)
    none = score_profile(p, est, truth)
    for s in (plain, biased):
        assert 1.0 <= s.nees_dof <= s.nodes_scored
        lo, hi = s.nees_interval
        assert lo < 1.0 < hi
        assert s.nees_p == pytest.approx(nees_reference_p(s))
    assert biased.nees_dof < plain.nees_dof
    assert np.isnan(none.nees_dof) and none.to_dict()["nees_interval"] == [None, None]
    assert biased.to_dict()["nees_interval"] == list(biased.nees_interval)


def test_honest_draws_have_the_claimed_moments_and_spread_with_a_shared_bias():
    """``honest_draws``: node errors drawn from the claimed covariance of the scored set. Their
    NEES has mean 1 and the exact variance ``2 / nees_dof`` (:mod:`sim.nees`), their
    within-2-sigma fraction mean 0.9545; a bias every node shares widens both (fewer
    effective degrees of freedom); the draws are the generator's (seeded)."""
    p, sources = _profile_and_sources()
    truth = lambda d: 1.0 + d[:, 2]  # noqa: E731
    est = consider_bias(p, p.estimate(), sources)
    out = {}
    for label, e, src in (("plain", p.estimate(), []), ("biased", est, sources)):
        score = score_profile(p, e, truth, sources=src)
        (d,) = honest_draws(p, e, truth, src, [np.random.default_rng(8)], draws=6000)
        assert d["nees"].shape == d["within_2sigma"].shape == (6000,)
        assert d["nees"].mean() == pytest.approx(1.0, abs=0.06)
        assert d["nees"].var() == pytest.approx(2.0 / score.nees_dof, rel=0.12)
        assert d["within_2sigma"].mean() == pytest.approx(2 * stats.norm.cdf(2) - 1, abs=0.01)
        out[label] = d
    assert out["biased"]["within_2sigma"].std() > 1.5 * out["plain"]["within_2sigma"].std()
    (again,) = honest_draws(p, est, truth, sources, [np.random.default_rng(8)], draws=6000)
    np.testing.assert_array_equal(again["nees"], out["biased"]["nees"])
    with pytest.raises(ValueError, match="draws"):
        honest_draws(p, est, truth, sources, [np.random.default_rng(8)], draws=0)


def test_honest_draws_from_one_generator_state_repeat_one_objects_dominant_modes():
    """Two profiles of one object (the second from 85 % of the same observations) drawn from
    generators in the same state share their largest modes: their NEES draws correlate
    strongly; from independent generators they do not."""
    mesh = icosphere(2)
    rng = np.random.default_rng(3)
    d = _directions(rng, mesh, 400)
    d = d[d[:, 2] > 0.3][:200]
    truth = lambda x: 1.0 + x[:, 2]  # noqa: E731
    out = []
    for n in (len(d), int(0.85 * len(d))):
        p = AngularProfile(mesh, rc=1e-3, trend="projected")
        p.observe(d[:n], truth(d[:n]) + 0.01 * rng.standard_normal(n), 1e-4)
        src = [(p.y, 0.02)]
        est = consider_bias(p, p.estimate(), src)
        out.append(honest_draws(p, est, truth, src,
                                [np.random.default_rng(k) for k in (11, 12)], draws=3000))
    same = np.corrcoef(out[0][0]["nees"], out[1][0]["nees"])[0, 1]
    other = np.corrcoef(out[0][0]["nees"], out[1][1]["nees"])[0, 1]
    assert same > 0.8 and abs(other) < 0.1, (same, other)


def nees_reference_p(s) -> float:
    cdf = stats.chi2.cdf(s.nees * s.nees_dof, s.nees_dof)
    return min(1.0, 2 * min(cdf, 1 - cdf))


def test_score_profile_refuses_sources_the_estimate_does_not_carry():
    p, sources = _profile_and_sources()
    with pytest.raises(ValueError, match=r"the estimate does not carry the sources given"):
        score_profile(p, p.estimate(), lambda d: 1.0 + d[:, 2], sources=sources)


@pytest.mark.parametrize(("a", "b"), [(1.5, 2.0), (18.0, 7.0), (40.0, 40.0)])
def test_ratio_within_against_monte_carlo(a, b):
    rng = np.random.default_rng(int(a + b))
    na = rng.chisquare(a, 40000) / a
    nb = rng.chisquare(b, 40000) / b
    mc = np.mean((na / nb >= 1 / 1.5) & (na / nb <= 1.5))
    assert ratio_within(a, b) == pytest.approx(mc, abs=0.01)
    # two squares' NEES (about 2 effective dof each) agree within 1.5x only 1 time in 5
    assert ratio_within(2.0, 2.0) == pytest.approx(0.2)


@pytest.mark.parametrize(("args", "match"), [((0.0, 1.0), r"dof_a = 0.0"),
                                             ((1.0, float("nan")), r"dof_b = nan"),
                                             ((1.0, 1.0, 0.9), r"factor = 0.9")])
def test_ratio_within_refuses_bad_arguments(args, match):
    with pytest.raises(ValueError, match=match):
        ratio_within(*args)


@settings(max_examples=60, deadline=None)
@given(st.integers(1, 25), st.integers(1, 25), st.integers(0, 2**32 - 1),
       st.floats(0.01, 100.0))
def test_reference_properties_for_any_covariance(m, rank, seed, scale):
    """Any positive semi-definite covariance with a positive diagonal: 1 <= dof <= m, a range
    about 1 that narrows as dof grows, p in [0, 1] and 1 at the median; scaling the covariance
    changes nothing (the NEES is scale-free)."""
    rng = np.random.default_rng(seed)
    G = rng.standard_normal((m, min(rank, m)))
    cov = G @ G.T + 1e-9 * np.eye(m)
    ref = nees_reference(cov)
    assert 1.0 - 1e-9 <= ref.dof <= m + 1e-9
    lo, hi = ref.interval
    assert 0.0 <= lo < 1.0 < hi
    assert nees_reference(scale * cov).dof == pytest.approx(ref.dof, rel=1e-9)
    med = stats.chi2.median(ref.dof) / ref.dof
    assert ref.p_value(med) == pytest.approx(1.0, abs=1e-9)
    assert 0.0 <= ref.p_value(float(rng.uniform(0, 5))) <= 1.0
    wider = _reference_of(max(ref.dof / 2, 1.0))
    assert wider.interval[0] <= lo + 1e-12 and wider.interval[1] >= hi - 1e-12


def _reference_of(dof: float):
    return pooled_reference([1], [dof])
