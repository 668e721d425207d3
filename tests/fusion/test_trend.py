"""The elevation trend as fixed effects of the prior (fusion.trend) against dense references."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import minimize

from fusion import (
    AngularProfile,
    FusionValueError,
    NotObservableError,
    choose_rc,
    icosphere,
    log_evidence,
    log_evidence_gradient,
    replace_prior,
    ring,
)
from fusion.ddf import FusionNode
from fusion.ddf.errors import MeshMismatchError
from fusion.io import load_profile, save_profile
from fusion.trend import PROJECTED_TOP_SCALE, elevation_design
from tests.fusion.test_evidence import _block_diag, _dense_h, _directions, _random_r


# ---------------------------------------------------------------- dense references
def _design(p: AngularProfile) -> np.ndarray:
    """(N n, 2 n) ``[sin e, cos e] (x) I_n`` straight from the node coordinates."""
    d = p.mesh.nodes
    x1 = np.c_[d[:, 2], np.sqrt(d[:, 0] ** 2 + d[:, 1] ** 2)]
    return np.kron(x1, np.eye(p.n))


def _dense_q_eff(p: AngularProfile, scale: float = 1.0) -> np.ndarray:
    Q = p.prior.toarray() / scale
    X = _design(p)
    return Q - Q @ X @ np.linalg.solve(X.T @ Q @ X, X.T @ Q)


def _dense_reml(p: AngularProfile, scale: float, H, z, R) -> float:
    """REML with the fixed effects ``[constant, X]`` from the marginal covariance (dense)."""
    n, N = p.n, p.mesh.N
    Q1 = p.prior.toarray()
    V = np.kron(np.ones((N, 1)), np.eye(n)) / math.sqrt(N)
    Qplus = (np.linalg.inv(Q1 + V @ V.T) - V @ V.T) * scale
    Rb = np.diag(R) if n == 1 else _block_diag(R)
    Vz = H @ Qplus @ H.T + Rb
    F = H @ np.hstack([V, _design(p)])
    Vi = np.linalg.inv(Vz)
    A = F.T @ Vi @ F
    P = Vi - Vi @ F @ np.linalg.solve(A, F.T @ Vi)
    return -0.5 * ((len(z) - F.shape[1]) * math.log(2 * math.pi) + np.linalg.slogdet(Vz)[1]
                   + np.linalg.slogdet(A)[1] + z @ P @ z)


def _observed(mesh, n, rc, rng, m, trend="elevation"):
    p = AngularProfile(mesh, n=n, rc=rc, trend=trend)
    d = _directions(rng, mesh, m)
    z = rng.standard_normal((m, n)) + 3.0 * np.abs(d[:, 2:3]) + np.sin(2 * d[:, :1])
    R = _random_r(rng, m, n)
    p.observe(d, z if n > 1 else z[:, 0], R, method="barycentric")
    return p, d, z.ravel(), R


CASES = [(icosphere(1), 1), (icosphere(1), 2), (icosphere(2), 1)]


# ---------------------------------------------------------------- the prior itself
def test_q_eff_is_the_prior_with_beta_minimised_out_and_its_null_space():
    p = AngularProfile(icosphere(1), n=2, rc=np.random.default_rng(0).uniform(0.1, 1, 120),
                       trend="elevation")
    Q, X, Qe = p.prior.toarray(), _design(p), _dense_q_eff(p)
    rng = np.random.default_rng(1)
    for _ in range(3):  # flat prior on beta: the Gaussian integral's exponent is the minimum
        x = rng.standard_normal(p.size)
        res = minimize(lambda b, x: (x - X @ b) @ Q @ (x - X @ b), np.zeros(X.shape[1]),
                       args=(x,), method="BFGS", options={"gtol": 1e-10})
        assert x @ Qe @ x == pytest.approx(res.fun, rel=1e-7)
    w = np.linalg.eigvalsh(Qe)
    assert np.sum(np.abs(w) < 1e-9 * w[-1]) == 3 * p.n  # constant, sin e, cos e per component
    ones = np.kron(np.ones((p.mesh.N, 1)), np.eye(p.n))
    assert np.abs(Qe @ np.hstack([ones, X])).max() < 1e-10 * w[-1]


def test_a_ring_or_an_unknown_trend_is_refused():
    with pytest.raises(FusionValueError, match="span several elevations"):
        AngularProfile(ring(12), trend="elevation")
    with pytest.raises(FusionValueError, match=r"trend must be one of .*got 'slope'"):
        AngularProfile(icosphere(1), trend="slope")


# ---------------------------------------------------------------- the estimator
@pytest.mark.parametrize(("mesh", "n"), CASES, ids=["ico1-n1", "ico1-n2", "ico2-n1"])
def test_estimate_matches_dense_posterior(mesh, n):
    rng = np.random.default_rng(mesh.N + n)
    p, *_ = _observed(mesh, n, 0.3, rng, 2 * mesh.N)
    est = p.estimate()
    Qe = _dense_q_eff(p)
    O = p.Y.toarray() - p.prior.toarray()
    Yp = Qe + O
    cov = np.linalg.inv(Yp)
    mean = cov @ p.y
    np.testing.assert_allclose(est.mean.ravel(), mean, rtol=1e-9, atol=1e-10)
    np.testing.assert_allclose(est.var.ravel(), np.diag(cov), rtol=1e-9)
    assert est.logdet == pytest.approx(np.linalg.slogdet(Yp)[1], rel=1e-10)
    # beta's posterior mean, from the joint (x, beta) information [[A, -B], [-B^T, C]]
    Q, X = p.prior.toarray(), _design(p)
    J = np.block([[p.Y.toarray(), -Q @ X], [-X.T @ Q, X.T @ Q @ X]])
    joint = np.linalg.solve(J, np.r_[p.y, np.zeros(X.shape[1])])
    np.testing.assert_allclose(est.trend_coef, joint[p.size:], rtol=1e-8, atol=1e-10)
    np.testing.assert_allclose(joint[: p.size], mean, rtol=1e-8, atol=1e-10)


def test_the_trend_changes_the_estimate_not_the_information():
    rng = np.random.default_rng(4)
    p, *_ = _observed(icosphere(2), 1, 0.05, rng, 100)
    q = replace_prior(p, 0.05, trend="none")
    assert np.array_equal(p.data, q.data) and np.array_equal(p.y, q.y)
    a, b = p.estimate(), q.estimate()
    assert np.abs(a.mean - b.mean).max() > 1e-3  # the setting acts
    assert (a.var >= b.var - 1e-12).all()  # integrating beta out only adds uncertainty
    assert b.trend_coef is None and a.trend_coef.shape == (2,)


def test_a_known_trend_is_recovered_away_from_the_data():
    """A flat square's area A sin e: observed in one elevation band only, the trend carries
    the profile to the top; the flat random walk does not."""
    mesh = icosphere(3)
    rng = np.random.default_rng(7)
    d = _directions(rng, mesh, 3000)
    el = np.arcsin(d[:, 2])
    d = d[(el > np.radians(20)) & (el < np.radians(50))]
    z = 4.0 * d[:, 2] + 0.02 * rng.standard_normal(len(d))
    top = np.argmax(mesh.nodes[:, 2])
    out = {}
    for trend in ("none", "elevation"):
        p = AngularProfile(mesh, rc=1e-3, trend=trend)
        p.observe(d, z, 0.02**2)
        est = p.estimate()
        out[trend] = (est.mean[top, 0], est.sigma[top, 0])
    assert abs(out["elevation"][0] - 4.0) < 0.1
    assert abs(out["none"][0] - 4.0) > 1.0


def test_unidentified_trend_is_refused_clearly():
    mesh = icosphere(2)
    p = AngularProfile(mesh, trend="elevation")
    eq = np.flatnonzero(np.abs(mesh.nodes[:, 2]) < 1e-9)  # nodes on the equator only
    p.observe_nodes(eq, np.ones(len(eq)), 0.1)
    with pytest.raises(NotObservableError, match="do not identify the elevation trend"):
        p.estimate()
    with pytest.raises(NotObservableError, match="do not identify the elevation trend"):
        choose_rc(p)
    p2 = AngularProfile(mesh)  # without the trend the same data are fine
    p2.observe_nodes(eq, np.ones(len(eq)), 0.1)
    p2.estimate()


# ---------------------------------------------------------------- the restricted evidence
@pytest.mark.parametrize(("mesh", "n"), CASES, ids=["ico1-n1", "ico1-n2", "ico2-n1"])
@pytest.mark.parametrize("scale", [0.03, 1.0, 7.0])
def test_evidence_matches_dense_reml_with_fixed_effects(mesh, n, scale):
    rng = np.random.default_rng(mesh.N * 10 + n)
    p, d, z, R = _observed(mesh, n, 0.4, rng, 3 * mesh.N)
    ev = log_evidence(p, scale)
    ref = _dense_reml(p, scale, _dense_h(mesh, n, d), z, R)
    assert abs(ev.value - ref) <= 1e-9 * max(1.0, abs(ref))
    assert ev.null_dim == 3 * n


@pytest.mark.parametrize("trend", ["elevation", "projected"])
@pytest.mark.parametrize("n", [1, 2])
def test_evidence_gradient_matches_finite_difference(trend, n):
    rng = np.random.default_rng(5 + n)
    p, *_ = _observed(icosphere(2), n, 0.2, rng, 400, trend=trend)
    for s in (1e-3, 0.05, 1.0, 20.0):
        _, g = log_evidence_gradient(p, s)
        h = 1e-4
        fd = (log_evidence(p, s * math.exp(h)).relative
              - log_evidence(p, s * math.exp(-h)).relative) / (2 * h)
        assert g == pytest.approx(fd, rel=1e-6, abs=1e-6)


def test_adding_a_trend_to_the_data_leaves_the_evidence_unchanged():
    """``z -> z + H (1 c + X beta)`` is absorbed by the fixed effects: same REML evidence."""
    rng = np.random.default_rng(8)
    mesh = icosphere(2)
    nodes = mesh.nearest(_directions(rng, mesh, 300))
    z = rng.standard_normal(300)
    shift = 5.0 + elevation_design(mesh)[nodes] @ np.array([2.0, -3.0])
    ev = []
    for zz in (z, z + shift):
        p = AngularProfile(mesh, rc=0.2, trend="elevation")
        p.observe_nodes(nodes, zz, 0.1)
        ev.append(log_evidence(p, 1.0).value)
    assert ev[1] == pytest.approx(ev[0], abs=1e-8)
    q = AngularProfile(mesh, rc=0.2)  # without the trend the shift is not absorbed
    q.observe_nodes(nodes, z + shift, 0.1)
    assert abs(log_evidence(q, 1.0).value - ev[0]) > 1.0


def projected_scale(p: AngularProfile) -> np.ndarray:
    """(N n,) the projected trend's ``d = sqrt(cos^2 e + eps^2) / sqrt(1 + eps^2)`` from the node
    coordinates."""
    d = p.mesh.nodes
    c2 = d[:, 0] ** 2 + d[:, 1] ** 2
    eps2 = PROJECTED_TOP_SCALE**2
    return np.repeat(np.sqrt((c2 + eps2) / (1.0 + eps2)), p.n)


def _sample(p: AngularProfile, scale: float, rng, root) -> np.ndarray:
    """A draw of the prior at ``scale``: ``elevation`` with a level (1.5) and the field as is,
    ``projected`` without the level and the field scaled by ``d``."""
    u = root @ (math.sqrt(scale) * rng.standard_normal(root.shape[1]))
    if p.trend == "projected":
        return projected_scale(p) * u + elevation_design(p.mesh) @ np.array([3.0, 1.0])
    return u + 1.5 + elevation_design(p.mesh) @ np.array([3.0, -2.0])


@pytest.mark.parametrize(("trend", "seed0"), [("elevation", 2000), ("projected", 4000)])
def test_known_rc_is_recovered_within_its_spread_with_a_trend(trend, seed0):
    mesh = icosphere(2)
    true_scale = 0.05
    w, v = np.linalg.eigh(AngularProfile(mesh, rc=1.0).prior.toarray())
    root = v[:, 1:] / np.sqrt(w[1:])  # the range of Q: zero-mean profiles
    zs, ratios = [], []
    for seed in range(30):
        rng = np.random.default_rng(seed0 + seed)
        p = AngularProfile(mesh, rc=1.0, trend=trend)
        x = _sample(p, true_scale, rng, root)
        dd = _directions(rng, mesh, 500)
        cell, wts = mesh.locate(dd)
        z = np.einsum("mk,mk->m", wts, x[mesh.cells[cell]]) + 0.05 * rng.standard_normal(500)
        p.observe_cells(cell, wts, z, 0.05**2)
        c = choose_rc(p, bounds=(1e-3, 1e1), points_per_decade=1)
        assert c.at_bound is None
        zs.append((math.log(c.scale) - math.log(true_scale)) / c.log_scale_sd)
        ratios.append(c.noise_ratio)
    zs = np.asarray(zs)
    k = len(zs)
    assert abs(zs.mean()) < 3.0 / math.sqrt(k)
    assert 0.65 < zs.std(ddof=1) < 1.4
    assert abs(np.mean(ratios) - 1.0) < 3.0 * math.sqrt(2.0 / 497) / math.sqrt(k)


# ---------------------------------------------------------------- profile plumbing
@pytest.mark.parametrize("trend", ["elevation", "projected"])
def test_copy_fuse_replace_and_files_keep_the_trend(tmp_path, trend):
    rng = np.random.default_rng(9)
    p, *_ = _observed(icosphere(2), 1, 0.1, rng, 200, trend=trend)
    assert p.copy().trend == trend
    with pytest.raises(FusionValueError, match="different prior trends"):
        p.fuse(AngularProfile(icosphere(2), rc=0.1))
    q = replace_prior(p, 0.3)
    assert q.trend == trend and float(q.model.rc) == 0.3
    for suffix in (".h5", ".npz"):
        f = tmp_path / f"p{suffix}"
        save_profile(f, p, p.estimate())
        back, est = load_profile(f)
        assert back.trend == trend
        np.testing.assert_allclose(back.estimate().mean, est.mean, rtol=1e-12)
        nf = tmp_path / f"none{suffix}"
        save_profile(nf, replace_prior(p, 0.1, trend="none"))
        assert load_profile(nf)[0].trend == "none"


def test_ddf_fused_mean_with_the_trend_equals_the_central_one():
    mesh = icosphere(2)
    a = FusionNode(0, mesh, rc=0.05, trend="elevation", neighbours=[1])
    b = FusionNode(1, mesh, rc=0.05, trend="elevation", neighbours=[0])
    central = AngularProfile(mesh, rc=0.05, trend="elevation")
    rng = np.random.default_rng(10)
    for node in (a, b):
        d = _directions(rng, mesh, 150)
        z = 2.0 * np.clip(d[:, 2], 0, None) + 0.1 * rng.standard_normal(150)
        node.observe(7, d, z, 0.01)
        central.observe(d, z, 0.01)
    for _ in range(3):
        for m in a.outbox():
            b.receive(m.to_bytes())
        for m in b.outbox():
            a.receive(m.to_bytes())
    ref = central.estimate()
    for node in (a, b):
        prof = node.profile(7)
        assert prof.trend == "elevation"
        est = prof.estimate()
        np.testing.assert_allclose(est.mean, ref.mean, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(est.var, ref.var, rtol=1e-9)
    # nodes with and without the trend do not exchange
    c = FusionNode(1, mesh, rc=0.05, neighbours=[0])
    a2 = FusionNode(0, mesh, rc=0.05, trend="elevation", neighbours=[1])
    a2.observe(7, _directions(rng, mesh, 2), np.ones(2), 0.01)
    (m,) = a2.outbox()
    with pytest.raises(MeshMismatchError, match="trend must agree"):
        c.receive(m.to_bytes())


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.sampled_from([1, 2]),
       log_rc=st.floats(-4.0, 3.0), m=st.integers(20, 120))
def test_estimate_matches_dense_property(seed, n, log_rc, m):
    rng = np.random.default_rng(seed)
    mesh = icosphere(1)
    p, *_ = _observed(mesh, n, 10.0**log_rc, rng, m)
    try:
        est = p.estimate()
    except NotObservableError:  # rank-deficient draws: the dense matrix must be singular too
        Yp = _dense_q_eff(p) + p.Y.toarray() - p.prior.toarray()
        w = np.linalg.eigvalsh(Yp)
        assert w[0] < 1e-7 * w[-1]
        return
    Yp = _dense_q_eff(p) + p.Y.toarray() - p.prior.toarray()
    cov = np.linalg.inv(Yp)
    scale = np.abs(cov @ p.y).max()
    assert np.abs(est.mean.ravel() - cov @ p.y).max() <= 1e-7 * max(scale, 1.0)
    np.testing.assert_allclose(est.var.ravel(), np.diag(cov), rtol=1e-7)
    assert est.logdet == pytest.approx(np.linalg.slogdet(Yp)[1], rel=1e-9, abs=1e-8)
