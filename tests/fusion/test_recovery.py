"""Sparse recovery (fusion.recovery) against dense numpy references."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp
from hypothesis import given, settings
from hypothesis import strategies as st

from fusion.errors import FusionValueError, NotObservableError
from fusion.ordering import adjacency_from_pattern, nested_dissection
from fusion.recovery import SparseRecovery
from tests.fusion._patterns import (
    edge_blocks,
    ico_mesh,
    information_matrix,
    node_blocks,
    ring_mesh,
)

RTOL = 1e-9


def _mesh(kind: str):
    return ring_mesh(40) if kind == "ring" else ico_mesh(2)


def _random_problem(kind: str, n: int, seed: int, n_obs: int = 25):
    rng = np.random.default_rng(seed)
    xyz, edges = _mesh(kind)
    N = xyz.shape[0]
    obs = rng.integers(0, N, n_obs)
    Y = information_matrix(
        N, n, edges, edge_blocks(len(edges), n, rng), node_blocks(N, n, obs, rng)
    )
    return xyz, edges, Y, rng


def _dense_checks(Y: sp.csc_matrix, F, rng) -> None:
    D = Y.toarray()
    P = np.linalg.inv(D)
    b = rng.standard_normal(D.shape[0])
    x = F.solve(b)
    np.testing.assert_allclose(x, np.linalg.solve(D, b), rtol=RTOL, atol=RTOL * np.abs(x).max())
    var = F.marginal_variances()
    np.testing.assert_allclose(var, np.diag(P), rtol=RTOL, atol=0)
    sign, ld = np.linalg.slogdet(D)
    assert sign > 0
    assert abs(F.logdet() - ld) <= RTOL * max(1.0, abs(ld))
    cols = np.repeat(np.arange(D.shape[0]), np.diff(Y.indptr))
    sel = F.selected_inverse()
    ref = P[Y.indices, cols]
    np.testing.assert_allclose(sel, ref, rtol=0, atol=RTOL * np.abs(np.diag(P)).max())
    # relative on the node and edge blocks that are not tiny
    big = np.abs(ref) > 1e-3 * np.abs(ref).max()
    np.testing.assert_allclose(sel[big], ref[big], rtol=RTOL)


@pytest.mark.parametrize("kind", ["ring", "icosphere"])
@pytest.mark.parametrize("n", [1, 3])
@pytest.mark.parametrize("geometric", [True, False])
@pytest.mark.parametrize("supernodal", [True, False])
def test_recovery_matches_dense(kind: str, n: int, geometric: bool, supernodal: bool) -> None:
    xyz, _, Y, rng = _random_problem(kind, n, seed=10 * n + geometric + (kind == "ring"))
    rec = SparseRecovery(Y.indptr, Y.indices, n, xyz if geometric else None, supernodal=supernodal)
    assert np.array_equal(np.sort(rec.perm), np.arange(Y.shape[0]))
    _dense_checks(Y, rec.factor(Y.data), rng)


def test_factor_reuses_symbolic_analysis() -> None:
    """One SparseRecovery serves many matrices on the same pattern."""
    xyz, edges, Y, rng = _random_problem("icosphere", 1, seed=3)
    rec = SparseRecovery(Y.indptr, Y.indices, 1, xyz)
    N = xyz.shape[0]
    for _ in range(3):
        Y2 = information_matrix(
            N,
            1,
            edges,
            edge_blocks(len(edges), 1, rng),
            node_blocks(N, 1, rng.integers(0, N, 5), rng),
        )
        assert np.array_equal(Y2.indices, Y.indices)
        _dense_checks(Y2, rec.factor(Y2.data), rng)


def test_shift_adds_to_diagonal() -> None:
    xyz, _, Y, _ = _random_problem("ring", 1, seed=4)
    rec = SparseRecovery(Y.indptr, Y.indices, 1, xyz)
    F = rec.factor(Y.data, shift=0.7)
    D = Y.toarray() + 0.7 * np.eye(Y.shape[0])
    np.testing.assert_allclose(F.marginal_variances(), np.diag(np.linalg.inv(D)), rtol=RTOL)


def test_covariance_blocks_on_and_off_pattern() -> None:
    xyz, _, Y, rng = _random_problem("icosphere", 2, seed=5)
    rec = SparseRecovery(Y.indptr, Y.indices, 2, xyz)
    F = rec.factor(Y.data)
    P = np.linalg.inv(Y.toarray())
    idx = rng.integers(0, Y.shape[0], (20, 4))  # mostly far apart: off-pattern fallback
    idx[0] = [0, 1, 0, 1]
    blocks = F.covariance_blocks(idx)
    ref = P[idx[:, :, None], idx[:, None, :]]
    np.testing.assert_allclose(blocks, ref, rtol=RTOL, atol=RTOL * np.abs(P).max())
    np.testing.assert_allclose(F.covariance(idx[3]), ref[3], rtol=RTOL, atol=1e-12)


def test_solve_many_right_hand_sides() -> None:
    xyz, _, Y, rng = _random_problem("ring", 3, seed=6)
    F = SparseRecovery(Y.indptr, Y.indices, 3, xyz).factor(Y.data)
    B = rng.standard_normal((Y.shape[0], 4))
    np.testing.assert_allclose(F.solve(B), np.linalg.solve(Y.toarray(), B), rtol=1e-8, atol=1e-10)


@settings(max_examples=25, deadline=None)
@given(
    N=st.integers(3, 30),
    n=st.integers(1, 2),
    seed=st.integers(0, 2**31 - 1),
    n_obs=st.integers(1, 6),
)
def test_property_ring_matches_dense(N: int, n: int, seed: int, n_obs: int) -> None:
    rng = np.random.default_rng(seed)
    xyz, edges = ring_mesh(N)
    Y = information_matrix(
        N,
        n,
        edges,
        edge_blocks(len(edges), n, rng),
        node_blocks(N, n, rng.integers(0, N, n_obs), rng),
    )
    rec = SparseRecovery(
        Y.indptr, Y.indices, n, xyz if seed % 2 else None, supernodal=bool(seed % 3)
    )
    _dense_checks(Y, rec.factor(Y.data), rng)


# --------------------------------------------------------------------------- singularity


@pytest.mark.parametrize("kind", ["ring", "icosphere"])
@pytest.mark.parametrize("n", [1, 3])
@pytest.mark.parametrize("supernodal", [True, False])
def test_consistency_only_prior_is_refused(kind: str, n: int, supernodal: bool) -> None:
    xyz, edges = _mesh(kind)
    N = xyz.shape[0]
    Y = information_matrix(N, n, edges, edge_blocks(len(edges), n), np.zeros((N, n, n)))
    D = Y.toarray()
    assert np.linalg.matrix_rank(D) == (N - 1) * n
    rec = SparseRecovery(Y.indptr, Y.indices, n, xyz, supernodal=supernodal)
    with pytest.raises(NotObservableError, match="not observable"):
        rec.factor(Y.data)


def test_partially_observed_components_are_refused() -> None:
    """n = 3 with only component 0 ever observed: still singular (rank N*n - 2)."""
    xyz, edges = ring_mesh(20)
    N, n = 20, 3
    W = np.zeros((N, n, n))
    W[4, 0, 0] = 5.0
    Y = information_matrix(N, n, edges, edge_blocks(len(edges), n), W)
    with pytest.raises(NotObservableError):
        SparseRecovery(Y.indptr, Y.indices, n, xyz).factor(Y.data)
    W[7, 1, 1] = W[9, 2, 2] = 1.0
    Y = information_matrix(N, n, edges, edge_blocks(len(edges), n), W)
    F = SparseRecovery(Y.indptr, Y.indices, n, xyz).factor(Y.data)
    np.testing.assert_allclose(
        F.marginal_variances(), np.diag(np.linalg.inv(Y.toarray())), rtol=RTOL
    )


def test_one_observation_makes_it_observable() -> None:
    xyz, edges = ico_mesh(2)
    N = xyz.shape[0]
    W = np.zeros((N, 1, 1))
    W[17] = 1.0
    Y = information_matrix(N, 1, edges, edge_blocks(len(edges), 1), W)
    F = SparseRecovery(Y.indptr, Y.indices, 1, xyz).factor(Y.data)
    assert np.isfinite(F.logdet())
    np.testing.assert_allclose(
        F.marginal_variances(), np.diag(np.linalg.inv(Y.toarray())), rtol=RTOL
    )


@pytest.mark.parametrize("supernodal", [True, False])
def test_indefinite_matrix_is_rejected(supernodal: bool) -> None:
    xyz, _, Y, _ = _random_problem("icosphere", 1, seed=7)
    rec = SparseRecovery(Y.indptr, Y.indices, 1, xyz, supernodal=supernodal)
    diag = np.flatnonzero(Y.indices == np.repeat(np.arange(Y.shape[0]), np.diff(Y.indptr)))
    for where, value in ((5, -50.0), (int(rec.perm[-1]), 1e-3)):
        data = Y.data.copy()
        data[diag[where]] = value  # a negative diagonal, or a last pivot driven negative
        with pytest.raises(FusionValueError, match="not positive semi-definite"):
            rec.factor(data)


# --------------------------------------------------------------------------- bad input


def test_bad_data_is_rejected_with_index_and_value() -> None:
    xyz, _, Y, _ = _random_problem("ring", 1, seed=8)
    rec = SparseRecovery(Y.indptr, Y.indices, 1, xyz)
    data = Y.data.copy()
    data[11] = np.nan
    with pytest.raises(FusionValueError, match=r"data\[11\].*nan"):
        rec.factor(data)
    data = Y.data.copy()
    off = int(np.flatnonzero(Y.indices != np.repeat(np.arange(Y.shape[0]), np.diff(Y.indptr)))[3])
    data[off] += 1e-3
    with pytest.raises(FusionValueError, match=rf"data\[{off}\].*transpose"):
        rec.factor(data)
    with pytest.raises(FusionValueError, match="expected shape"):
        rec.factor(Y.data[:-1])
    with pytest.raises(FusionValueError, match="shift"):
        rec.factor(Y.data, shift=-1.0)
    with pytest.raises(FusionValueError, match=r"b: expected shape"):
        rec.factor(Y.data).solve(np.ones(3))


def test_bad_patterns_are_rejected() -> None:
    A = sp.csc_matrix(np.array([[2.0, 1.0, 0.0], [0.0, 2.0, 0.0], [0.0, 0.0, 1.0]]))
    A.sort_indices()
    with pytest.raises(FusionValueError, match="structurally symmetric"):
        SparseRecovery(A.indptr, A.indices, 1)
    B = sp.csc_matrix(np.array([[0.0, 1.0], [1.0, 2.0]]))
    with pytest.raises(FusionValueError, match=r"diagonal entry \(0, 0\)"):
        SparseRecovery(B.indptr, B.indices, 1)
    B = sp.csc_matrix(np.array([[1.0, 1.0], [1.0, 2.0]]))
    with pytest.raises(FusionValueError, match="multiple of n=2"):
        SparseRecovery(A.indptr, A.indices, 2)
    with pytest.raises(FusionValueError, match="out of range"):
        SparseRecovery(np.array([0, 1]), np.array([3]), 1)
    with pytest.raises(FusionValueError, match="node_xyz"):
        SparseRecovery(B.indptr, B.indices, 1, node_xyz=np.zeros((3, 3)))


def test_nested_dissection_reduces_fill_on_icosphere() -> None:
    """The ordering must beat the natural order's fill by a wide margin on a sphere."""
    xyz, edges = ico_mesh(3)
    N = xyz.shape[0]
    Y = information_matrix(N, 1, edges, edge_blocks(len(edges), 1), np.eye(1)[None].repeat(N, 0))
    g = adjacency_from_pattern(Y.indptr, Y.indices, N, 1)
    for coords in (xyz, None):
        order = nested_dissection(g, coords)
        assert np.array_equal(np.sort(order), np.arange(N))
    nnz_nd = SparseRecovery(Y.indptr, Y.indices, 1, xyz).nnz_L
    # fill of a random elimination order, from a dense Cholesky of the permuted matrix
    p = np.random.default_rng(0).permutation(N)
    D = Y.toarray() + np.eye(N)
    L_rand = np.linalg.cholesky(D[np.ix_(p, p)])
    nnz_rand = int(np.count_nonzero(np.abs(L_rand) > 1e-300))
    assert nnz_nd < 0.3 * nnz_rand


# --------------------------------------------------------------------------- paper 6g


def test_profile_estimate_matches_dense_at_2562() -> None:
    """AngularProfile.estimate() (this recovery) equals the dense inverse to 1e-9, N = 2562."""
    from fusion import AngularProfile, icosphere

    rng = np.random.default_rng(62)
    p = AngularProfile(icosphere(4), n=1, rc=0.05)
    d = rng.standard_normal((3000, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    p.observe(d, np.sin(2 * d[:, 0]) + 0.1 * rng.standard_normal(3000), 0.01)
    est = p.estimate()
    D = p.Y.toarray()
    P = np.linalg.inv(D)
    np.testing.assert_allclose(est.mean.ravel(), P @ p.y, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(est.var.ravel(), np.diag(P), rtol=1e-9)
    assert est.logdet == pytest.approx(np.linalg.slogdet(D)[1], rel=1e-10)


@pytest.mark.parametrize("n", [1, 2])
def test_sequential_kalman_updates_give_the_same_posterior(n: int) -> None:
    """Covariance-form Kalman updates, one observation at a time, starting from the posterior of
    the consistency prior plus the first observation, end at the information-form posterior."""
    from fusion import AngularProfile, icosphere

    rng = np.random.default_rng(70 + n)
    mesh = icosphere(2)
    p = AngularProfile(mesh, n=n, rc=0.2)
    m = 60
    d = rng.standard_normal((m, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    z = rng.standard_normal((m, n))
    R = rng.uniform(0.05, 0.5, m)
    first = AngularProfile(mesh, n=n, rc=0.2)
    first.observe(d[:1], z[:1], R[:1])
    P = np.linalg.inv(first.Y.toarray())
    x = P @ first.y
    idx, w = mesh.barycentric(d)
    for k in range(1, m):
        for c in range(n):  # R is isotropic: the components are independent scalar updates
            h = np.zeros(mesh.N * n)
            np.add.at(h, idx[k] * n + c, w[k])
            Ph = P @ h
            s = h @ Ph + R[k]
            x = x + Ph * (z[k, c] - h @ x) / s
            P = P - np.outer(Ph, Ph) / s
    p.observe(d, z, R)
    est = p.estimate()
    np.testing.assert_allclose(est.mean.ravel(), x, rtol=1e-9, atol=1e-9 * np.abs(x).max())
    np.testing.assert_allclose(est.var.ravel(), np.diag(P), rtol=1e-9)


def test_inverse_block_matches_the_dense_inverse():
    from fusion import AngularProfile, icosphere

    rng = np.random.default_rng(11)
    p = AngularProfile(icosphere(2), n=2, rc=[[0.4, 0.1], [0.1, 0.3]])
    d = rng.normal(size=(60, 3))
    p.observe(d / np.linalg.norm(d, axis=1, keepdims=True), rng.normal(size=(60, 2)), 0.1)
    f = p.pattern.recovery.factor(p.data)
    dense = np.linalg.inv(p.Y.toarray())
    s = rng.choice(p.size, 37, replace=False)  # unsorted, both components mixed
    np.testing.assert_allclose(f.inverse_block(s), dense[np.ix_(s, s)], rtol=1e-9, atol=1e-12)
    assert f.inverse_block(np.array([], dtype=int)).shape == (0, 0)
    with pytest.raises(FusionValueError, match="distinct"):
        f.inverse_block(np.array([3, 3]))
    with pytest.raises(FusionValueError, match=r"states\[1\]"):
        f.inverse_block(np.array([0, p.size]))
