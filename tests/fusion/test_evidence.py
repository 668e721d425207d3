"""Restricted evidence and type-II ML of rc (fusion.evidence) against dense references."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fusion import (
    AngularProfile,
    FusionValueError,
    NotObservableError,
    ObservationStatistics,
    choose_rc,
    icosphere,
    log_evidence,
    log_evidence_gradient,
    log_pdet_prior,
    replace_prior,
    ring,
)
from fusion.io import load_profile, save_profile


# ---------------------------------------------------------------- helpers (dense references)
def _directions(rng: np.random.Generator, mesh, m: int) -> np.ndarray:
    if mesh.kind == "ring":
        a = rng.uniform(0.0, 2.0 * np.pi, m)
        return np.c_[np.cos(a), np.sin(a), np.zeros(m)]
    d = rng.standard_normal((m, 3))
    return d / np.linalg.norm(d, axis=1, keepdims=True)


def _dense_h(mesh, n: int, d: np.ndarray) -> np.ndarray:
    """(m n, N n) barycentric observation matrix, built from the mesh's located cells."""
    cell, w = mesh.locate(d)
    m = len(d)
    H = np.zeros((m * n, mesh.N * n))
    for k in range(m):
        for a, node in enumerate(mesh.cells[cell[k]]):
            H[k * n : (k + 1) * n, node * n : (node + 1) * n] += w[k, a] * np.eye(n)
    return H


def _random_r(rng: np.random.Generator, m: int, n: int) -> np.ndarray:
    if n == 1:
        return rng.uniform(0.02, 0.2, m)
    a = rng.standard_normal((m, n, n)) * 0.2
    return a @ np.swapaxes(a, 1, 2) + 0.05 * np.eye(n)


def _dense_reml(profile: AngularProfile, scale: float, H, z, R) -> float:
    """REML log-likelihood of the error contrasts from the marginal covariance (dense)."""
    n, N = profile.n, profile.mesh.N
    Q1 = profile.prior.toarray()
    V = np.kron(np.ones((N, 1)), np.eye(n)) / math.sqrt(N)  # orthonormal null basis
    Qplus = (np.linalg.inv(Q1 + V @ V.T) - V @ V.T) * scale  # pseudo-inverse of Q1 / scale
    Rb = np.diag(R) if n == 1 else _block_diag(R)
    Vz = H @ Qplus @ H.T + Rb
    X = H @ V
    Vi = np.linalg.inv(Vz)
    A = X.T @ Vi @ X
    P = Vi - Vi @ X @ np.linalg.solve(A, X.T @ Vi)
    M = len(z)
    return -0.5 * (
        (M - n) * math.log(2 * math.pi)
        + np.linalg.slogdet(Vz)[1]
        + np.linalg.slogdet(A)[1]
        + z @ P @ z
    )


def _block_diag(R: np.ndarray) -> np.ndarray:
    m, n, _ = R.shape
    out = np.zeros((m * n, m * n))
    for k in range(m):
        out[k * n : (k + 1) * n, k * n : (k + 1) * n] = R[k]
    return out


def _observed(mesh, n, rc, rng, m, rc_scaling="none"):
    p = AngularProfile(mesh, n=n, rc=rc, rc_scaling=rc_scaling)
    d = _directions(rng, mesh, m)
    z = rng.standard_normal((m, n)) + np.sin(2 * d[:, :1])
    R = _random_r(rng, m, n)
    p.observe(d, z if n > 1 else z[:, 0], R, method="barycentric")  # as _dense_h
    return p, d, z.ravel(), R


CASES = [(ring(8), 1), (ring(16), 1), (ring(12), 2), (icosphere(1), 1), (icosphere(1), 2)]


# ---------------------------------------------------------------- (1) dense brute force
@pytest.mark.parametrize(("mesh", "n"), CASES, ids=lambda v: getattr(v, "kind", v))
@pytest.mark.parametrize("scale", [0.03, 1.0, 7.0])
def test_evidence_matches_dense_reml(mesh, n, scale):
    rng = np.random.default_rng(mesh.N * 10 + n)
    p, d, z, R = _observed(mesh, n, 0.4, rng, 3 * mesh.N)
    H = _dense_h(mesh, n, d)
    ours = log_evidence(p, scale).value
    ref = _dense_reml(p, scale, H, z, R)
    assert abs(ours - ref) <= 1e-9 * max(1.0, abs(ref))


@pytest.mark.parametrize(("mesh", "n"), CASES, ids=lambda v: getattr(v, "kind", v))
def test_pdet_matches_dense_eigenvalues(mesh, n):
    rng = np.random.default_rng(3)
    rc = rng.uniform(0.1, 2.0, mesh.E)  # per-edge shape
    p = AngularProfile(mesh, n=n, rc=rc)
    w = np.linalg.eigvalsh(p.prior.toarray())
    assert np.all(np.abs(w[:n]) < 1e-9 * w[-1])  # rank n (N - 1)
    assert log_pdet_prior(p) == pytest.approx(np.sum(np.log(w[n:])), rel=1e-11)


@pytest.mark.parametrize("N", [8, 16, 101])
def test_ring_pdet_is_matrix_tree_closed_form(N):
    # Laplacian of a ring: N spanning trees, pdet(L) = N * N; scalar rc scales it by rc^-(N-1)
    p = AngularProfile(ring(N), rc=0.3)
    assert log_pdet_prior(p) == pytest.approx(2 * math.log(N) - (N - 1) * math.log(0.3), 1e-12)


def test_gradient_matches_finite_difference():
    rng = np.random.default_rng(5)
    p, *_ = _observed(icosphere(2), 2, 0.2, rng, 400)
    for s in (0.05, 1.0, 20.0):
        _, g = log_evidence_gradient(p, s)
        h = 1e-4
        fd = (log_evidence(p, s * math.exp(h)).relative
              - log_evidence(p, s * math.exp(-h)).relative) / (2 * h)
        assert g == pytest.approx(fd, rel=1e-6, abs=1e-6)


# ---------------------------------------------------------------- (3) null-space invariance
@pytest.mark.parametrize(("mesh", "n"), [(ring(16), 1), (icosphere(1), 2)], ids=["ring", "ico"])
def test_constant_offset_leaves_restricted_likelihood_unchanged(mesh, n):
    rng = np.random.default_rng(11)
    d = _directions(rng, mesh, 60)
    z = rng.standard_normal((60, n))
    R = _random_r(rng, 60, n)
    a = AngularProfile(mesh, n=n, rc=0.5)
    b = AngularProfile(mesh, n=n, rc=0.5)
    a.observe(d, z if n > 1 else z[:, 0], R)
    zb = z + np.arange(1, n + 1) * 37.0
    b.observe(d, zb if n > 1 else zb[:, 0], R)
    for s in (0.1, 1.0, 10.0):
        va, vb = log_evidence(a, s).value, log_evidence(b, s).value
        assert vb == pytest.approx(va, rel=1e-9, abs=1e-9)
    assert choose_rc(b).scale == pytest.approx(choose_rc(a).scale, rel=1e-6)


@settings(max_examples=25, deadline=None)
@given(
    N=st.integers(4, 24),
    offset=st.floats(-100.0, 100.0),
    log_scale=st.floats(-4.0, 4.0),
    seed=st.integers(0, 2**16),
)
def test_offset_invariance_property(N, offset, log_scale, seed):
    rng = np.random.default_rng(seed)
    mesh = ring(N)
    d = _directions(rng, mesh, N + 3)
    z = rng.standard_normal(N + 3)
    R = rng.uniform(0.01, 1.0, N + 3)
    a, b = AngularProfile(mesh, rc=0.2), AngularProfile(mesh, rc=0.2)
    a.observe(d, z, R)
    b.observe(d, z + offset, R)
    s = math.exp(log_scale)
    va, vb = log_evidence(a, s).value, log_evidence(b, s).value
    # both sides are differences of terms as large as z^T R^-1 z: compare at that scale
    assert abs(vb - va) <= 1e-11 * (1.0 + b.obs_stats.zrz)


# ---------------------------------------------------------------- (2) a known rc is recovered
def _prior_root(profile: AngularProfile) -> np.ndarray:
    """(N n, r) matrix ``B`` with ``B B^T = Q1^+`` (dense eigen-decomposition, once per shape)."""
    w, v = np.linalg.eigh(profile.prior.toarray())
    n = profile.n
    return v[:, n:] / np.sqrt(w[n:])


def _sample_prior(profile: AngularProfile, scale: float, rng, root=None) -> np.ndarray:
    """x from the proper part of N(0, scale * Q1^+), plus an offset along the null space."""
    root = _prior_root(profile) if root is None else root
    x = root @ (math.sqrt(scale) * rng.standard_normal(root.shape[1]))
    return x + np.tile(np.arange(1, profile.n + 1) * 5.0, profile.mesh.N)


def _observe_truth(profile, x, rng, m, sigma):
    mesh, n = profile.mesh, profile.n
    d = _directions(rng, mesh, m)
    cell, w = mesh.locate(d)
    xs = x.reshape(mesh.N, n)
    z = np.einsum("mk,mkj->mj", w, xs[mesh.cells[cell]]) + sigma * rng.standard_normal((m, n))
    profile.observe_cells(cell, w, z if n > 1 else z[:, 0], sigma**2)


@pytest.mark.parametrize(("scaling", "true_scale"), [("none", 0.05), ("edge_length", 0.3)])
def test_known_rc_is_recovered_within_its_spread(scaling, true_scale):
    mesh = icosphere(2)  # N = 162
    seeds = range(40)
    zs, sds, ratios = [], [], []
    root = _prior_root(AngularProfile(mesh, rc=1.0, rc_scaling=scaling))
    for seed in seeds:
        rng = np.random.default_rng(1000 + seed)
        p = AngularProfile(mesh, rc=1.0, rc_scaling=scaling)
        x = _sample_prior(p, true_scale, rng, root)
        _observe_truth(p, x, rng, 500, 0.05)
        c = choose_rc(p, bounds=(1e-3, 1e1), points_per_decade=1)
        assert c.at_bound is None
        assert abs(c.gradient) * c.log_scale_sd**2 < 1e-4  # Newton step left, in log rc
        zs.append((math.log(c.scale) - math.log(true_scale)) / c.log_scale_sd)
        sds.append(c.log_scale_sd)
        ratios.append(c.noise_ratio)
    zs = np.asarray(zs)
    k = len(zs)
    # honest R: the REML residual per degree of freedom is 1 with spread sqrt(2 / (M - n))
    assert abs(np.mean(ratios) - 1.0) < 3.0 * math.sqrt(2.0 / 499) / math.sqrt(k)
    # standardised errors: mean 0 (+- 3 standard errors), sd 1 (+- about 3 sd of a sample sd)
    assert abs(zs.mean()) < 3.0 / math.sqrt(k)
    assert 0.65 < zs.std(ddof=1) < 1.4
    assert 0.05 < np.mean(sds) < 0.5  # a useful estimate: log rc to better than a factor 1.6


def test_overstated_noise_shows_in_the_noise_ratio():
    mesh = icosphere(2)
    rng = np.random.default_rng(31)
    p = AngularProfile(mesh, rc=1.0)
    x = _sample_prior(p, 0.05, rng)
    d = _directions(rng, mesh, 600)
    cell, w = mesh.locate(d)
    z = np.einsum("mk,mk->m", w, x[mesh.cells[cell]]) + 0.05 * rng.standard_normal(600)
    honest, claimed = AngularProfile(mesh, rc=1.0), AngularProfile(mesh, rc=1.0)
    honest.observe_cells(cell, w, z, 0.05**2)
    claimed.observe_cells(cell, w, z, 4 * 0.05**2)  # R stated 4 times too large
    ch, cc = choose_rc(honest), choose_rc(claimed)
    spread = math.sqrt(2.0 / 599)
    assert abs(ch.noise_ratio - 1.0) < 4 * spread
    # overstated R: data look smoother than they are; rc shrinks and the ratio flags it
    assert cc.noise_ratio < 1.0 - 4 * spread
    assert cc.rc < 0.7 * ch.rc
    assert ch.summary()["noise_ratio"] == ch.noise_ratio


def test_exactly_constant_data_give_the_lower_bound():
    # z = constant: xhat is that constant at every s, and d log p / d log s = (tr(Y^-1 Q) - r) / 2
    # < 0, so the evidence decreases in s and the maximum is the lower bound
    mesh = icosphere(1)
    rng = np.random.default_rng(2)
    p = AngularProfile(mesh, rc=1.0)
    d = _directions(rng, mesh, 300)
    p.observe(d, np.full(300, 3.0), rng.uniform(0.01, 0.1, 300))
    c = choose_rc(p, bounds=(1e-3, 1e3))
    assert np.all(np.diff(c.grid_relative) < 0)
    assert c.at_bound == "lower" and c.scale == pytest.approx(1e-3) and c.gradient < 0
    assert math.isnan(c.log_scale_sd)
    assert c.summary()["at_bound"] == "lower" and c.summary()["log_rc_sd"] is None


def test_search_settings_shape_the_grid():
    rng = np.random.default_rng(12)
    p, *_ = _observed(icosphere(1), 1, 0.3, rng, 100)
    a = choose_rc(p, bounds=(1e-2, 1e2), points_per_decade=1)
    b = choose_rc(p, bounds=(1e-3, 1e3), points_per_decade=3)
    np.testing.assert_allclose(a.grid_log_scale, np.log(np.logspace(-2, 2, 5)), atol=1e-12)
    np.testing.assert_allclose(b.grid_log_scale, np.log(np.logspace(-3, 3, 19)), atol=1e-12)
    assert a.at_bound is None and b.at_bound is None
    assert a.scale == pytest.approx(b.scale, rel=1e-5)
    loose = choose_rc(p, bounds=(1e-2, 1e2), xtol=0.3)
    assert abs(math.log(loose.scale / a.scale)) < 0.3 and loose.evaluations <= a.evaluations
    # the evidence there is a maximum: a slightly different scale has less
    assert log_evidence(p, a.scale * 1.05).relative < a.relative_log_evidence
    assert log_evidence(p, a.scale / 1.05).relative < a.relative_log_evidence


# ---------------------------------------------------------------- (4) per-edge and edge-length
@pytest.mark.parametrize("scaling", ["none", "edge_length"])
def test_per_edge_and_edge_length_evidence_match_dense(scaling):
    mesh = icosphere(1)
    rng = np.random.default_rng(8)
    rc = rng.uniform(0.05, 1.5, mesh.E)
    p, d, z, R = _observed(mesh, 1, rc, rng, 90, rc_scaling=scaling)
    H = _dense_h(mesh, 1, d)
    for s in (0.2, 3.0):
        assert log_evidence(p, s).value == pytest.approx(_dense_reml(p, s, H, z, R), rel=1e-9)
    c = choose_rc(p, bounds=(1e-3, 1e3))
    np.testing.assert_allclose(c.rc, rc * c.scale)
    # the evidence the choice reports is the one the dense reference gives at that scale
    assert c.log_evidence == pytest.approx(_dense_reml(p, c.scale, H, z, R), rel=1e-9)


def test_edge_shape_changes_the_choice_and_the_true_shape_wins():
    mesh = icosphere(2)
    rng = np.random.default_rng(21)
    mid = mesh.nodes[mesh.edges].mean(axis=1)
    shape = np.where(mid[:, 2] > 0, 0.01, 1.0)  # a smooth top, a rough bottom
    truth = AngularProfile(mesh, rc=shape)
    x = _sample_prior(truth, 1.0, rng)
    flat = AngularProfile(mesh, rc=1.0)
    _observe_truth(truth, x, np.random.default_rng(22), 800, 0.05)
    _observe_truth(flat, x, np.random.default_rng(22), 800, 0.05)
    ct, cf = choose_rc(truth), choose_rc(flat)
    assert ct.scale == pytest.approx(1.0, rel=0.5)
    assert 0.01 < cf.scale < 1.0  # one scalar rc settles between the two true values
    assert ct.log_evidence > cf.log_evidence + 20.0


# ---------------------------------------------------------------- DDF: swapping the shared prior
@pytest.mark.parametrize("n", [1, 2])
def test_replace_prior_equals_building_from_scratch(n):
    mesh = icosphere(2)
    rng = np.random.default_rng(4)
    d = _directions(rng, mesh, 300)
    z = rng.standard_normal((300, n))
    R = _random_r(rng, 300, n)
    old = AngularProfile(mesh, n=n, rc=0.05, metadata={"object": 3})
    old.observe(d, z if n > 1 else z[:, 0], R)
    new_rc = choose_rc(old).rc
    swapped = replace_prior(old, new_rc)
    scratch = AngularProfile(mesh, n=n, rc=new_rc)
    scratch.observe(d, z if n > 1 else z[:, 0], R)
    np.testing.assert_allclose(swapped.data, scratch.data, rtol=1e-12, atol=1e-12)
    np.testing.assert_array_equal(swapped.y, scratch.y)
    np.testing.assert_array_equal(swapped.prior_data, scratch.prior_data)
    assert swapped.obs_stats == pytest.approx(scratch.obs_stats)
    assert swapped.metadata == {"object": 3}
    ea, eb = swapped.estimate(), scratch.estimate()
    np.testing.assert_allclose(ea.mean, eb.mean, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(ea.var, eb.var, rtol=1e-10)
    swapped.fuse(scratch)  # same prior now: they fuse
    with pytest.raises(FusionValueError, match="consistency models"):
        old.fuse(scratch)  # a node that did not swap refuses


def test_replace_prior_on_fused_information_matches_central():
    """Two nodes' fused information, prior swapped, equals the central profile with the new rc."""
    mesh = icosphere(2)
    rng = np.random.default_rng(6)
    obs = [(_directions(rng, mesh, 200), rng.standard_normal(200)) for _ in range(2)]
    nodes = []
    for d, z in obs:
        a = AngularProfile(mesh, rc=0.1)
        a.observe(d, z, 0.04)
        nodes.append(a)
    fused = nodes[0].copy()
    fused.add_information(nodes[1].obs_data, nodes[1].y)  # as a DDF channel would
    assert fused.obs_stats is None
    c = choose_rc(fused)
    assert c.log_evidence is None and c.noise_ratio is None
    central = AngularProfile(mesh, rc=0.1)
    for d, z in obs:
        central.observe(d, z, 0.04)
    cc = choose_rc(central)
    assert c.scale == pytest.approx(cc.scale, rel=1e-8)
    swapped = replace_prior(fused, c.rc)
    fresh = AngularProfile(mesh, rc=cc.rc)
    for d, z in obs:
        fresh.observe(d, z, 0.04)
    np.testing.assert_allclose(swapped.data, fresh.data, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(swapped.y, fresh.y, rtol=1e-12)


# ---------------------------------------------------------------- observation statistics
def test_statistics_follow_the_information():
    mesh = ring(10)
    rng = np.random.default_rng(9)
    d = _directions(rng, mesh, 7)
    z = rng.standard_normal((7, 2))
    R = _random_r(rng, 7, 2)
    p = AngularProfile(mesh, n=2)
    p.observe(d, z, R)
    st = p.obs_stats
    ref_zrz = sum(z[k] @ np.linalg.solve(R[k], z[k]) for k in range(7))
    ref_ld = sum(np.linalg.slogdet(R[k])[1] for k in range(7))
    assert (st.count, st.dims) == (7, 14)
    assert st.zrz == pytest.approx(ref_zrz, rel=1e-12)
    assert st.logdet_r == pytest.approx(ref_ld, rel=1e-12)
    q = p.copy()
    q.fuse(p)
    assert q.obs_stats.dims == 28 and q.obs_stats.zrz == pytest.approx(2 * ref_zrz)
    q.subtract(p)
    assert q.obs_stats == pytest.approx(st)
    assert ObservationStatistics() + st == st


def test_statistics_are_dropped_when_the_information_changes_otherwise():
    rng = np.random.default_rng(3)
    p, *_ = _observed(icosphere(1), 1, 0.3, rng, 20)
    assert p.obs_stats is not None
    q = p.copy()
    q.data[0] += 1.0  # a direct write (as DDF kernels and file loading do) ...
    q.mark_modified()  # ... is declared (tests/fusion/test_obs_stats_version.py: every path)
    assert q.obs_stats is None and p.obs_stats is not None
    q.observe([[0.0, 0.0, 1.0]], [1.0], [0.1])
    assert q.obs_stats is None  # stays unknown: later observations cannot repair it
    r = p.copy()
    r.y = r.y - np.eye(r.size)[3] * 0.5  # an assignment counts as a change by itself
    assert r.obs_stats is None
    r.fuse(p)
    assert r.obs_stats is None
    r.obs_stats = ObservationStatistics(count=1, dims=1, zrz=2.0, logdet_r=0.0)  # declared
    assert r.obs_stats.zrz == 2.0


def test_ddf_node_profiles_know_their_statistics_only_before_messages():
    from fusion.ddf import FusionNode

    mesh = icosphere(2)
    a = FusionNode(1, mesh, neighbours=[2], rc=0.1)
    b = FusionNode(2, mesh, neighbours=[1], rc=0.1)
    rng = np.random.default_rng(7)
    obs = [(_directions(rng, mesh, 80), rng.standard_normal(80)) for _ in range(2)]
    a.observe(5, obs[0][0], obs[0][1], 0.05)
    b.observe(5, obs[1][0], obs[1][1], 0.05)
    assert a.profile(5).obs_stats.count == 80
    for _ in range(3):
        for m in a.outbox():
            b.receive(m.to_bytes())
        for m in b.outbox():
            a.receive(m.to_bytes())
    central = AngularProfile(mesh, rc=0.1)
    for d, z in obs:
        central.observe(d, z, 0.05)
    for node in (a, b):
        fused = node.profile(5)
        assert fused.obs_stats is None  # information came over the channel
        c = choose_rc(fused)
        assert c.log_evidence is None
        assert c.scale == pytest.approx(choose_rc(central).scale, rel=1e-8)


def test_loaded_profile_has_unknown_statistics(tmp_path):
    rng = np.random.default_rng(1)
    p, *_ = _observed(icosphere(1), 1, 0.3, rng, 50)
    save_profile(tmp_path / "p.npz", p)
    q, _ = load_profile(tmp_path / "p.npz")
    assert q.obs_stats is None
    assert log_evidence(q).relative == pytest.approx(log_evidence(p).relative, rel=1e-12)
    with pytest.raises(FusionValueError, match="add_information"):
        _ = log_evidence(q).value


# ---------------------------------------------------------------- (5) bad input
def test_bad_input_is_named():
    mesh = ring(12)
    rng = np.random.default_rng(0)
    p, *_ = _observed(mesh, 1, 0.3, rng, 40)
    with pytest.raises(FusionValueError, match="AngularProfile"):
        choose_rc("profile")  # type: ignore[arg-type]
    for bad in (0.0, -1.0, float("nan"), float("inf"), "x"):
        with pytest.raises(FusionValueError, match="scale must be a positive finite"):
            log_evidence(p, bad)  # type: ignore[arg-type]
    with pytest.raises(FusionValueError, match="log_pdet must be a finite number"):
        log_evidence_gradient(p, 1.0, log_pdet=float("nan"))
    assert log_evidence(p, 2.0, log_pdet=log_pdet_prior(p)) == log_evidence(p, 2.0)
    with pytest.raises(FusionValueError, match="low < high"):
        choose_rc(p, bounds=(10.0, 1.0))
    with pytest.raises(FusionValueError, match=r"bounds\[0\]"):
        choose_rc(p, bounds=(0.0, 1.0))
    with pytest.raises(FusionValueError, match="two numbers"):
        choose_rc(p, bounds=1.0)  # type: ignore[arg-type]
    with pytest.raises(FusionValueError, match="points_per_decade"):
        choose_rc(p, points_per_decade=0)
    with pytest.raises(FusionValueError, match="xtol"):
        choose_rc(p, xtol=-1.0)
    f = AngularProfile(mesh, n=2, F=[[1.0, 0.1], [0.0, 1.0]])
    with pytest.raises(FusionValueError, match="F = identity"):
        log_evidence(f)
    with pytest.raises(FusionValueError, match="positive definite"):
        replace_prior(p, -1.0)


def test_unobserved_or_single_observation_profiles():
    mesh = icosphere(1)
    empty = AngularProfile(mesh)
    with pytest.raises(NotObservableError):
        log_evidence(empty)
    with pytest.raises(FusionValueError, match="more than n = 1 scalar observations"):
        one = AngularProfile(mesh)
        one.observe([[0.0, 0.0, 1.0]], [1.0], [0.1])
        choose_rc(one)
    with pytest.raises(FusionValueError, match="the profile holds 0"):
        choose_rc(empty)
    empty.obs_stats = None  # e.g. information from elsewhere: the search itself finds out
    with pytest.raises(NotObservableError, match="not observable at any rc scale"):
        choose_rc(empty)


def test_evidence_plot_is_written(tmp_path):
    from fusion.plots import plot_rc_evidence

    rng = np.random.default_rng(14)
    p, *_ = _observed(icosphere(2), 1, 0.3, rng, 300)
    q, *_ = _observed(icosphere(2), 1, 0.3, rng, 60)
    out = plot_rc_evidence({"300 obs": choose_rc(p), "60 obs": choose_rc(q)}, tmp_path / "e.png")
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
