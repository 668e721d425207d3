"""Information theory (fusion.information) against dense computations, and paper claims 5.5."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp
from hypothesis import given, settings
from hypothesis import strategies as st

from fusion.errors import FusionValueError, NotObservableError
from fusion.information import (
    as_factor,
    entropic_information,
    information_gain,
    joint_information_gain,
    log_determinant,
    mutual_information,
    next_best_direction,
    next_best_view,
    observation_gains,
)
from fusion.recovery import SparseRecovery
from tests.fusion._patterns import (
    edge_blocks,
    ico_mesh,
    information_matrix,
    node_blocks,
    ring_mesh,
)


def _diag_positions(Y: sp.csc_matrix) -> np.ndarray:
    cols = np.repeat(np.arange(Y.shape[0]), np.diff(Y.indptr))
    return np.flatnonzero(Y.indices == cols)


def _prior(mesh, n: int = 1):
    xyz, edges = mesh
    N = xyz.shape[0]
    Y = information_matrix(N, n, edges, edge_blocks(len(edges), n), np.zeros((N, n, n)))
    return xyz, edges, Y, SparseRecovery(Y.indptr, Y.indices, n, xyz)


def _dense_gain(D: np.ndarray, idx: np.ndarray, H: np.ndarray, R: np.ndarray) -> float:
    """1/2 log(|Y + Hf^T R^-1 Hf| / |Y|) with the full-width Hf, straight from determinants."""
    Hf = np.zeros((H.shape[0], D.shape[0]))
    np.add.at(Hf, (slice(None), idx), H)
    D2 = D + Hf.T @ np.linalg.solve(R, Hf)
    return 0.5 * (np.linalg.slogdet(D2)[1] - np.linalg.slogdet(D)[1])


def test_log_det_entropy_and_mutual_information_match_dense() -> None:
    rng = np.random.default_rng(1)
    xyz, edges = ico_mesh(1)
    N = xyz.shape[0]
    Yb = information_matrix(
        N, 2, edges, edge_blocks(len(edges), 2, rng), node_blocks(N, 2, [0, 5], rng)
    )
    Ya = information_matrix(
        N, 2, edges, edge_blocks(len(edges), 2, rng), node_blocks(N, 2, [0, 5, 9, 30], rng)
    )
    rec = SparseRecovery(Yb.indptr, Yb.indices, 2, xyz)
    Fa, Fb = rec.factor(Ya.data), rec.factor(Yb.data)
    lda, ldb = np.linalg.slogdet(Ya.toarray())[1], np.linalg.slogdet(Yb.toarray())[1]
    d = 2 * N
    assert log_determinant(Fa) == pytest.approx(lda, rel=1e-10)
    assert log_determinant(Ya.toarray()) == pytest.approx(lda, rel=1e-10)
    assert log_determinant(Ya) == pytest.approx(lda, rel=1e-10)
    ref_i = 0.5 * (d * np.log(2 * np.pi * np.e) + lda)
    assert entropic_information(Fa) == pytest.approx(ref_i, rel=1e-10)
    assert entropic_information(Ya, d=3) == pytest.approx(
        0.5 * (3 * np.log(2 * np.pi * np.e) + lda), rel=1e-10
    )
    assert mutual_information(Fa, Fb) == pytest.approx(0.5 * (lda - ldb), rel=1e-9)
    assert mutual_information(Ya.toarray(), Fb) == pytest.approx(0.5 * (lda - ldb), rel=1e-9)


def test_singular_matrices_have_no_log_det() -> None:
    _, _, Y, _ = _prior(ring_mesh(10))
    with pytest.raises(NotObservableError):
        log_determinant(Y)
    with pytest.raises(NotObservableError):
        entropic_information(Y.toarray())
    with pytest.raises(FusionValueError, match="square"):
        as_factor(np.zeros((2, 3)))


@pytest.mark.parametrize("n", [1, 3])
def test_information_gain_matches_dense_determinants(n: int) -> None:
    rng = np.random.default_rng(20 + n)
    xyz, edges = ico_mesh(2)
    N = xyz.shape[0]
    Y = information_matrix(
        N, n, edges, edge_blocks(len(edges), n, rng), node_blocks(N, n, rng.integers(0, N, 8), rng)
    )
    F = SparseRecovery(Y.indptr, Y.indices, n, xyz).factor(Y.data)
    D = Y.toarray()
    m, k, r = 12, 3, 2
    # candidates: edges (on the pattern) and arbitrary far-apart states (off the pattern)
    idx = np.empty((m, k), dtype=np.int64)
    for c in range(m):
        if c % 2:
            e = edges[rng.integers(len(edges))]
            idx[c] = [e[0] * n, e[1] * n, e[0] * n + (n - 1)]
        else:
            idx[c] = rng.choice(N * n, k, replace=False)
    H = rng.standard_normal((m, r, k))
    G = rng.standard_normal((m, r, r))
    R = G @ np.swapaxes(G, 1, 2) + 0.5 * np.eye(r)
    gains = information_gain(F, idx, H, R)
    ref = [_dense_gain(D, idx[c], H[c], R[c]) for c in range(m)]
    np.testing.assert_allclose(gains, ref, rtol=1e-9)
    assert np.all(gains > 0)


def test_barycentric_gains_and_joint_gain_match_dense() -> None:
    rng = np.random.default_rng(31)
    xyz, edges = ico_mesh(2)
    N = xyz.shape[0]
    n = 2
    Y = information_matrix(
        N, n, edges, edge_blocks(len(edges), n, rng), node_blocks(N, n, [3, 77], rng)
    )
    F = SparseRecovery(Y.indptr, Y.indices, n, xyz).factor(Y.data)
    D = Y.toarray()
    faces = np.asarray(__import__("trimesh").creation.icosphere(subdivisions=2).faces)
    tri = faces[rng.choice(len(faces), 6, replace=False)]
    w = rng.dirichlet(np.ones(3), 6)
    R = rng.uniform(0.5, 2.0, (6, n))
    gains = observation_gains(F, tri, w, R)
    for c in range(6):
        idx = (tri[c][:, None] * n + np.arange(n)).ravel()
        H = np.zeros((n, 3 * n))
        for a in range(3):
            H[np.arange(n), a * n + np.arange(n)] = w[c, a]
        assert gains[c] == pytest.approx(_dense_gain(D, idx, H, np.diag(R[c])), rel=1e-9)
    # all six together (the union is off the pattern: solves), and with a repeated node
    tri[5] = tri[0]
    joint = joint_information_gain(F, tri, w, R)
    Hf = np.zeros((6 * n, N * n))
    for c in range(6):
        for a in range(3):
            for i in range(n):
                Hf[c * n + i, tri[c, a] * n + i] += w[c, a]
    Rf = np.diag(R.ravel())
    D2 = D + Hf.T @ np.linalg.solve(Rf, Hf)
    ref = 0.5 * (np.linalg.slogdet(D2)[1] - np.linalg.slogdet(D)[1])
    assert joint == pytest.approx(ref, rel=1e-9)
    assert joint < gains.sum()  # sub-additive: the observations share information


@settings(max_examples=25, deadline=None)
@given(N=st.integers(3, 25), seed=st.integers(0, 2**31 - 1), k=st.integers(1, 3))
def test_property_ring_gains_match_determinant_ratio(N: int, seed: int, k: int) -> None:
    rng = np.random.default_rng(seed)
    xyz, edges = ring_mesh(N)
    Y = information_matrix(
        N, 1, edges, edge_blocks(len(edges), 1, rng), node_blocks(N, 1, [int(rng.integers(N))], rng)
    )
    F = SparseRecovery(Y.indptr, Y.indices, 1, xyz).factor(Y.data)
    nodes = rng.integers(0, N, (4, k))
    w = rng.uniform(0.1, 1.0, (4, k))
    R = rng.uniform(0.1, 3.0, 4)
    gains = observation_gains(F, nodes, w, R)
    D = Y.toarray()
    for c in range(4):
        assert gains[c] == pytest.approx(
            _dense_gain(D, nodes[c], w[c][None, :], np.array([[R[c]]])), rel=1e-9, abs=1e-14
        )


# --------------------------------------------------------------------------- paper 5.5 (6f)


@pytest.mark.parametrize("first", [0, 5, 17])
def test_ring_next_best_view_is_opposite(first: int) -> None:
    N = 36
    _, _, Y, rec = _prior(ring_mesh(N))
    data = Y.data.copy()
    data[_diag_positions(Y)[first]] += 1.0
    best, gains = next_best_view(rec.factor(data), np.arange(N), None, np.ones(N))
    assert best == (first + N // 2) % N
    assert np.all(np.delete(gains, best) < gains[best] - 1e-9)  # strictly the best
    # the gain grows with angular distance from the observed angle, both ways alike
    dist = np.minimum((np.arange(N) - first) % N, (first - np.arange(N)) % N)
    for dd in range(N // 2):
        a, b = gains[dist == dd], gains[dist == dd + 1]
        assert np.all(a < b.min())
        np.testing.assert_allclose(a, a[0], rtol=1e-12)


@pytest.mark.parametrize("level", [2, 3])
def test_sphere_next_best_view_is_antipode(level: int) -> None:
    """Exact at the 12 icosahedron vertices; elsewhere the 12 degree-5 defects of the icosphere
    carry slightly more variance than their degree-6 neighbours, so the best view is the defect
    nearest the antipode (measured: within 27 deg of it, antipode gain >= 95 % of the best)."""
    xyz, edges, Y, rec = _prior(ico_mesh(level))
    N = xyz.shape[0]
    deg = np.bincount(edges.ravel(), minlength=N)
    diag = _diag_positions(Y)
    rng = np.random.default_rng(level)
    for first in [*range(12), *rng.choice(np.flatnonzero(deg == 6), 4, replace=False)]:
        data = Y.data.copy()
        data[diag[first]] += 1.0
        best, gains = next_best_view(rec.factor(data), np.arange(N), None, np.full(N, 0.5))
        antipode = int(np.argmin(xyz @ xyz[first]))
        assert np.allclose(xyz[antipode], -xyz[first], atol=1e-9)
        if deg[first] == 5:
            assert best == antipode
            assert np.all(np.delete(gains, best) < gains[best])
        else:
            assert xyz[best] @ xyz[first] < -0.85
            assert gains[antipode] >= 0.95 * gains[best]
        # the observed direction itself is the least informative next view
        assert int(np.argmin(gains)) == first


@pytest.mark.parametrize(("N", "R"), [(16, 1.0), (24, 0.3)])
def test_greedy_sequence_visits_every_angle_before_repeating(N: int, R: float) -> None:
    _, _, Y, rec = _prior(ring_mesh(N))
    diag = _diag_positions(Y)
    data = Y.data.copy()
    seq = [0]
    data[diag[0]] += 1.0 / R
    for _ in range(N - 1):
        best, _ = next_best_view(rec.factor(data), np.arange(N), None, np.full(N, R))
        seq.append(best)
        data[diag[best]] += 1.0 / R
    assert sorted(seq) == list(range(N)), seq
    assert seq[1] == N // 2


def test_first_view_needs_a_regulariser_and_then_ties_on_a_ring() -> None:
    N = 20
    _, _, Y, rec = _prior(ring_mesh(N))
    with pytest.raises(NotObservableError):
        rec.factor(Y.data)
    F = rec.factor(Y.data, shift=1e-6)
    best, gains = next_best_view(F, np.arange(N), None, np.ones(N))
    np.testing.assert_allclose(gains, gains[0], rtol=1e-9)
    assert 0 <= best < N


def test_bad_candidates_are_rejected() -> None:
    _, _, Y, rec = _prior(ring_mesh(8))
    data = Y.data.copy()
    data[_diag_positions(Y)[0]] += 1.0
    F = rec.factor(data)
    with pytest.raises(FusionValueError, match=r"R\[1\].*positive definite"):
        observation_gains(F, np.array([0, 1]), None, np.array([1.0, 0.0]))
    with pytest.raises(FusionValueError, match=r"nodes\[1, 0\]: node 9"):
        observation_gains(F, np.array([0, 9]), None, np.ones(2))
    with pytest.raises(FusionValueError, match="weights"):
        observation_gains(F, np.array([[0, 1]]), np.ones((1, 3)), np.ones(1))
    with pytest.raises(FusionValueError, match=r"R\[0\].*finite"):
        observation_gains(F, np.array([0]), None, np.array([np.nan]))
    with pytest.raises(FusionValueError, match="H: expected shape"):
        information_gain(F, np.zeros((2, 1), dtype=np.int64), np.ones((2, 1, 2)), np.ones(2))
    with pytest.raises(FusionValueError, match=r"idx\[0, 0\]: state index 99"):
        information_gain(F, np.array([[99]]), np.ones((1, 1, 1)), np.ones(1))


def test_next_best_direction_with_the_profile_api() -> None:
    """Directions located by the lead's Mesh; after one view the opposite direction wins."""
    from fusion import AngularProfile, ring

    N = 48
    p = AngularProfile(ring(N), n=1, rc=0.1)
    th = np.deg2rad(30.0)
    p.observe(np.array([[np.cos(th), np.sin(th), 0.0]]), np.array([1.0]), 0.05)
    F = p.factor()
    az = np.deg2rad(np.arange(0.0, 360.0, 2.5))
    cand = np.c_[np.cos(az), np.sin(az), np.zeros_like(az)]
    i210 = int(np.argmin(np.abs(np.rad2deg(az) - 210.0)))
    best, gains = next_best_direction(F, p.mesh, cand, np.full(az.size, 0.05), "barycentric")
    assert best == i210
    assert np.all(np.delete(gains, best) < gains[best])
    # nearest node: every direction within half a node spacing of 210 deg ties with it
    best, gains = next_best_direction(F, p.mesh, cand, np.full(az.size, 0.05), "nearest")
    assert abs(np.rad2deg(az[best]) - 210.0) < 7.5 / 2
    assert gains[best] == gains[i210]
    with pytest.raises(FusionValueError, match="method"):
        next_best_direction(F, p.mesh, cand, np.ones(az.size), "closest")
