"""Relative source biases considered in the sigma (fusion.consider) against exact references."""

from __future__ import annotations

import numpy as np
import pytest

from fusion import (
    AngularProfile,
    FusionValueError,
    consider_bias,
    considered_covariance,
    icosphere,
)
from tests.fusion.test_evidence import _directions
from tests.fusion.test_trend import _observed
from tests.fusion.test_trend_projected import _dense_posterior


def _sources(mesh, trend, rng, m=300):
    """Two sources' directions, true areas (a square's ``sin e`` plus 1) and noise."""
    out = []
    for band in ((20.0, 40.0), (45.0, 70.0)):
        d = _directions(rng, mesh, 4 * m)
        el = np.degrees(np.arcsin(d[:, 2]))
        d = d[(el > band[0]) & (el < band[1])][:m]
        a = 1.0 + d[:, 2]
        out.append((d, a, 0.01**2 * np.ones(len(d)), 0.01 * rng.standard_normal(len(d))))
    return out


def _fuse(mesh, trend, srcs, biases):
    p = AngularProfile(mesh, rc=1e-3, trend=trend)
    own = []
    for (d, a, R, w), b in zip(srcs, biases, strict=True):
        z = a * (1.0 + b) + w
        p.observe(d, z, R)
        q = AngularProfile(mesh, rc=1e-3, trend=trend)
        q.observe(d, z, R)
        own.append(q.y)
    return p, own


@pytest.mark.parametrize("trend", ["none", "elevation", "projected"])
def test_a_bias_moves_the_estimate_by_exactly_b_P_y_c(trend):
    """With the noise fixed, the estimate under biases b is the unbiased one plus sum b_c P y_c
    (y_c of the unbiased data): the linear map the considered covariance is built from."""
    mesh = icosphere(2)
    rng = np.random.default_rng(1)
    srcs = _sources(mesh, trend, rng)
    p0, own0 = _fuse(mesh, trend, srcs, (0.0, 0.0))
    est0 = p0.estimate()
    b = (0.02, -0.015)
    p1, _ = _fuse(mesh, trend, srcs, b)
    shift = p1.estimate().mean - est0.mean
    total = np.zeros_like(shift)
    post = p0.posterior()
    solve = post.solve if post is not None else p0.factor().solve
    for k, y_c in enumerate(own0):
        noise_y = AngularProfile(mesh, rc=1e-3, trend=trend)
        d, _, R, w = srcs[k]
        noise_y.observe(d, w, R)  # b scales the areas, not the noise
        total += b[k] * solve(y_c - noise_y.y).reshape(shift.shape)
    assert np.abs(shift).max() > 1e-3  # the biases move the estimate
    np.testing.assert_allclose(shift, total, rtol=1e-8, atol=1e-12)


@pytest.mark.parametrize("trend", ["none", "projected"])
def test_considered_variance_matches_monte_carlo_over_the_biases(trend):
    """Drawing b_c ~ N(0, s_c^2) with the noise fixed: the spread of the estimate at each node
    is the considered term, up to the draws' own sample variances and to first order (y_c of
    the noisy data standing in for the true areas)."""
    mesh = icosphere(2)
    rng = np.random.default_rng(2)
    srcs = _sources(mesh, trend, rng)
    s = (0.01, 0.02)
    p0, own0 = _fuse(mesh, trend, srcs, (0.0, 0.0))
    est0 = p0.estimate()
    add = (consider_bias(p0, est0, list(zip(own0, s, strict=True))).var - est0.var)[:, 0]
    b = rng.standard_normal((60, 2)) * s
    draws = np.asarray([_fuse(mesh, trend, srcs, bk)[0].estimate().mean[:, 0] for bk in b])
    mc = np.var(draws, axis=0)
    # the same spread predicted with the draws' sample covariance instead of diag(s^2)
    J = [np.sqrt(consider_bias(p0, est0, [(y, 1.0)]).var - est0.var)[:, 0]
         * np.sign(p0.posterior().solve(y) if p0.posterior() is not None
                   else p0.factor().solve(y)) for y in own0]
    C = np.cov(b.T, ddof=0)
    sample = C[0, 0] * J[0] ** 2 + C[1, 1] * J[1] ** 2 + 2 * C[0, 1] * J[0] * J[1]
    big = add > 0.2 * add.max()
    np.testing.assert_allclose(mc[big], sample[big], rtol=0.03)
    assert np.abs(sample - add).max() < 0.6 * add.max()  # and both near the model's diag(s^2)


def test_mean_is_kept_zero_sd_is_a_no_op_and_variance_only_grows():
    mesh = icosphere(2)
    rng = np.random.default_rng(3)
    p, own = _fuse(mesh, "projected", _sources(mesh, "projected", rng), (0.0, 0.0))
    est = p.estimate()
    assert consider_bias(p, est, [(own[0], 0.0)]) is est
    out = consider_bias(p, est, [(own[0], 0.01), (own[1], 0.03)])
    np.testing.assert_array_equal(out.mean, est.mean)
    np.testing.assert_array_equal(out.trend_coef, est.trend_coef)
    assert (out.var >= est.var).all() and (out.var > est.var).any()


@pytest.mark.parametrize(("src", "match"), [
    ((np.ones(3), 0.01), r"sources\[0\]: y_c has shape \(3,\), expected \(162,\)"),
    ((np.full(162, np.nan), 0.01), r"sources\[0\]: y_c\[0\] = nan, expected finite"),
    ((np.ones(162), -0.1), r"sources\[0\]: s_c = -0.1, expected a finite number >= 0"),
    ((np.ones(162), float("inf")), r"sources\[0\]: s_c = inf"),
    ("bad", r"sources\[0\]: expected \(y_c, s_c\)"),
])
def test_bad_sources_are_refused_by_index(src, match):
    mesh = icosphere(2)
    p = AngularProfile(mesh, rc=0.1)
    p.observe(_directions(np.random.default_rng(4), mesh, 50), np.ones(50), 0.01)
    with pytest.raises(FusionValueError, match=match):
        consider_bias(p, p.estimate(), [src])


# ---------------------------------------------------------------- the covariance block
@pytest.mark.parametrize(("trend", "n"), [("none", 1), ("none", 2), ("projected", 1),
                                          ("projected", 2)])
def test_covariance_block_is_the_dense_posterior_plus_the_bias_outer_products(trend, n):
    """Against the posterior written out densely (``Y^-1``; with the projected trend, the
    model in its own coordinates), states ``node * n + component``, two sources."""
    mesh = icosphere(1)
    rng = np.random.default_rng(10 + n)
    p, *_ = _observed(mesh, n, 0.3, rng, 2 * mesh.N, trend=trend)
    P = np.linalg.inv(p.Y.toarray()) if trend == "none" else _dense_posterior(p)[1]
    y1, y2 = p.y * rng.uniform(0.2, 0.8, p.size), rng.standard_normal(p.size)
    s = (0.02, 0.05)
    states = rng.choice(p.size, size=15, replace=False)
    J = P @ np.column_stack([y1, y2])
    want = P + (J * np.square(s)) @ J.T
    got = considered_covariance(p, states, [(y1, s[0]), (y2, s[1])])
    np.testing.assert_allclose(got, want[np.ix_(states, states)], rtol=1e-8, atol=1e-12)
    np.testing.assert_allclose(considered_covariance(p, states), P[np.ix_(states, states)],
                               rtol=1e-8, atol=1e-12)
    # its diagonal is what consider_bias gives
    est = consider_bias(p, p.estimate(), [(y1, s[0]), (y2, s[1])])
    np.testing.assert_allclose(np.diag(got), est.var.ravel()[states], rtol=1e-9)


@pytest.mark.parametrize(("states", "match"), [
    (np.array([0, 162]), r"states\[1\] = 162, expected 0 <= index < 162"),
    (np.array([-1]), r"states\[0\] = -1"),
    (np.array([0.5]), r"states: expected a 1-D array of integers"),
    (np.zeros((2, 2), dtype=int), r"states: expected a 1-D array of integers"),
])
def test_bad_states_are_refused_by_index(states, match):
    mesh = icosphere(2)
    p = AngularProfile(mesh, rc=0.1)
    p.observe(_directions(np.random.default_rng(4), mesh, 50), np.ones(50), 0.01)
    with pytest.raises(FusionValueError, match=match):
        considered_covariance(p, states)
