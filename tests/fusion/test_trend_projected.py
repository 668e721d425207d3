"""The projected trend (fusion.trend, no free level) against dense references."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fusion import (
    AngularProfile,
    NotObservableError,
    icosphere,
    log_evidence,
    replace_prior,
)
from fusion.trend import elevation_design
from tests.fusion.test_evidence import _block_diag, _dense_h, _directions
from tests.fusion.test_trend import CASES, _design, _observed, projected_scale


# ---------------------------------------------------------------- dense references
def _level_basis(p: AngularProfile) -> np.ndarray:
    """(N n, (N - 1) n) orthonormal basis of the profiles of zero mean level per component."""
    n, N = p.n, p.mesh.N
    ones = np.kron(np.ones((N, 1)), np.eye(n))
    u, _, _ = np.linalg.svd(ones, full_matrices=True)
    return u[:, n:]


def _dense_posterior(p: AngularProfile):
    """Mean, covariance and beta of ``x = X beta + D B w``, ``w ~ N(0, (B^T Q B)^-1)``, flat
    ``beta``: the model written out in its own coordinates ``(beta, w)``."""
    X, B = _design(p), _level_basis(p)
    T = np.hstack([X, projected_scale(p)[:, None] * B])
    k = X.shape[1]
    O = p.Y.toarray() - p.prior.toarray()
    L = T.T @ O @ T
    L[k:, k:] += B.T @ p.prior.toarray() @ B
    Li = np.linalg.inv(L)
    theta = Li @ (T.T @ p.y)
    return T @ theta, T @ Li @ T.T, theta[:k]


def _dense_reml(p: AngularProfile, scale: float, H, z, R) -> float:
    """REML with the fixed effects ``X`` alone (no constant) from the marginal covariance of
    ``D u``, ``u`` the zero-level field."""
    n, N = p.n, p.mesh.N
    Q1 = p.prior.toarray()
    V = np.kron(np.ones((N, 1)), np.eye(n)) / math.sqrt(N)
    D = np.diag(projected_scale(p))
    Qplus = D @ (np.linalg.inv(Q1 + V @ V.T) - V @ V.T) @ D * scale  # D u's covariance
    Rb = np.diag(R) if n == 1 else _block_diag(R)
    Vz = H @ Qplus @ H.T + Rb
    F = H @ _design(p)
    Vi = np.linalg.inv(Vz)
    A = F.T @ Vi @ F
    P = Vi - Vi @ F @ np.linalg.solve(A, F.T @ Vi)
    return -0.5 * ((len(z) - F.shape[1]) * math.log(2 * math.pi) + np.linalg.slogdet(Vz)[1]
                   + np.linalg.slogdet(A)[1] + z @ P @ z)


# ---------------------------------------------------------------- the estimator
@pytest.mark.parametrize(("mesh", "n"), CASES, ids=["ico1-n1", "ico1-n2", "ico2-n1"])
def test_estimate_matches_dense_posterior(mesh, n):
    rng = np.random.default_rng(mesh.N + 7 * n)
    p, *_ = _observed(mesh, n, 0.3, rng, 2 * mesh.N, trend="projected")
    est = p.estimate()
    mean, cov, beta = _dense_posterior(p)
    np.testing.assert_allclose(est.mean.ravel(), mean, rtol=1e-8, atol=1e-10)
    np.testing.assert_allclose(est.var.ravel(), np.diag(cov), rtol=1e-8)
    assert est.logdet == pytest.approx(-np.linalg.slogdet(cov)[1], rel=1e-9, abs=1e-8)
    np.testing.assert_allclose(est.trend_coef, beta, rtol=1e-8, atol=1e-10)
    # the GMRF part u = D^-1 (x - X beta) has zero mean level per component
    u = (est.mean.ravel() - _design(p) @ est.trend_coef) / projected_scale(p)
    level = u.reshape(mesh.N, n).mean(axis=0)
    np.testing.assert_allclose(level, 0.0, atol=1e-9)


def test_no_level_differs_from_the_free_level_and_leaves_the_information():
    rng = np.random.default_rng(3)
    p, *_ = _observed(icosphere(2), 1, 0.05, rng, 150, trend="projected")
    q = replace_prior(p, 0.05, trend="elevation")
    assert np.array_equal(p.data, q.data) and np.array_equal(p.y, q.y)
    a, b = p.estimate(), q.estimate()
    assert np.abs(a.mean - b.mean).max() > 1e-3  # the setting acts
    assert (a.var <= b.var + 1e-12).all()  # conditioning the level away only removes variance


def test_a_flat_square_seen_in_one_band_extrapolates_with_a_small_bias():
    """A square's area ``A sin e`` seen from 40-60 degrees with a relative bias that curves
    across the band (0 at its middle, +0.3 % at its edges): with the free level the three nearly
    collinear effects [1, sin e, cos e] fit the curvature and carry it out to the horizon and the
    top; without the level the two physical ones cannot, and stay within the bias."""
    mesh = icosphere(3)
    rng = np.random.default_rng(11)
    d = _directions(rng, mesh, 4000)
    el = np.arcsin(d[:, 2])
    keep = (el > np.radians(40)) & (el < np.radians(60))
    d, el = d[keep], el[keep]
    bias = 0.003 * ((el - np.radians(50)) / np.radians(10)) ** 2
    z = d[:, 2] * (1.0 + bias) + 0.002 * rng.standard_normal(len(d))
    upper = mesh.nodes[:, 2] >= 0
    err = {}
    for trend in ("elevation", "projected"):
        p = AngularProfile(mesh, rc=1e-6, trend=trend)
        p.observe(d, z, 0.002**2)
        err[trend] = np.abs(p.estimate().mean[upper, 0] - mesh.nodes[upper, 2]).max()
    assert err["projected"] < 0.01
    assert err["elevation"] > 0.03


def test_a_constant_profile_is_not_absorbed():
    """No free level: a constant added to the data changes the evidence; a trend does not."""
    rng = np.random.default_rng(8)
    mesh = icosphere(2)
    nodes = mesh.nearest(_directions(rng, mesh, 300))
    z = rng.standard_normal(300)
    ev = {}
    for name, shift in (("none", 0.0), ("trend", elevation_design(mesh)[nodes] @ [2.0, -3.0]),
                        ("constant", 5.0)):
        p = AngularProfile(mesh, rc=0.2, trend="projected")
        p.observe_nodes(nodes, z + shift, 0.1)
        ev[name] = log_evidence(p, 1.0).value
    assert ev["trend"] == pytest.approx(ev["none"], abs=1e-8)
    assert abs(ev["constant"] - ev["none"]) > 1.0


def test_one_elevation_does_not_identify_the_trend():
    mesh = icosphere(2)
    p = AngularProfile(mesh, trend="projected")
    eq = np.flatnonzero(np.abs(mesh.nodes[:, 2]) < 1e-9)
    p.observe_nodes(eq, np.ones(len(eq)), 0.1)
    with pytest.raises(NotObservableError, match="do not identify the elevation trend"):
        p.estimate()


# ---------------------------------------------------------------- the restricted evidence
@pytest.mark.parametrize(("mesh", "n"), CASES, ids=["ico1-n1", "ico1-n2", "ico2-n1"])
@pytest.mark.parametrize("scale", [0.03, 1.0, 7.0])
def test_evidence_matches_dense_reml_with_the_trend_alone(mesh, n, scale):
    rng = np.random.default_rng(mesh.N * 10 + n + 1)
    p, d, z, R = _observed(mesh, n, 0.4, rng, 3 * mesh.N, trend="projected")
    ev = log_evidence(p, scale)
    ref = _dense_reml(p, scale, _dense_h(mesh, n, d), z, R)
    assert abs(ev.value - ref) <= 1e-9 * max(1.0, abs(ref))
    assert ev.null_dim == 2 * n
