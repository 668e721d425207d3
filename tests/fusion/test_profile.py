"""AngularProfile assembly: the paper's stated properties of Y (claims a, b, d, h) and bad input."""

import numpy as np
import pytest
import scipy.sparse as sp
from hypothesis import given, settings
from hypothesis import strategies as st

from fusion import AngularProfile, ConsistencyModel, FusionValueError, icosphere, ring
from fusion.consistency import consistency_matrix


def _unit(rng, m):
    d = rng.normal(size=(m, 3))
    return d / np.linalg.norm(d, axis=1, keepdims=True)


# ---------------------------------------------------------------- claim a: the ring, eq. (6)
@pytest.mark.parametrize("n_angles", [5, 12, 64])
def test_ring_prior_is_equation_6(n_angles):
    p = AngularProfile(ring(n_angles), rc=1.0)
    y = p.Y.toarray()
    expected = 2 * np.eye(n_angles) - np.eye(n_angles, k=1) - np.eye(n_angles, k=-1)
    expected[0, -1] = expected[-1, 0] = -1
    np.testing.assert_array_equal(y, expected)
    assert p.nnz == 3 * n_angles * 1
    assert np.linalg.matrix_rank(y) == n_angles - 1
    assert abs(np.linalg.det(y)) < 1e-9
    # null space is the constant vector
    w, v = np.linalg.eigh(y)
    null = v[:, np.argmin(np.abs(w))]
    np.testing.assert_allclose(np.abs(null), 1 / np.sqrt(n_angles), atol=1e-12)


@pytest.mark.parametrize("n", [1, 2, 3])
def test_ring_nnz_is_3Nn_blocks(n):
    p = AngularProfile(ring(9), n=n)
    # 3 N blocks of n x n: diagonal plus the two neighbours
    assert p.nnz == 3 * 9 * n * n
    assert p.Y.shape == (9 * n, 9 * n)


# ---------------------------------------------------------------- claim b: the icosphere
@pytest.mark.parametrize("level", [1, 2, 3])
def test_icosphere_prior_rank_and_nnz(level):
    m = icosphere(level)
    p = AngularProfile(m)
    assert p.nnz == m.N + 2 * m.E
    y = p.Y.toarray()
    assert np.linalg.matrix_rank(y) == m.N - 1
    np.testing.assert_allclose(y @ np.ones(m.N), 0, atol=1e-12)


def test_fixed_pattern_assembly_equals_stacked_hc():
    rng = np.random.default_rng(7)
    for mesh, n in [(ring(11), 1), (ring(6), 3), (icosphere(2), 1), (icosphere(1), 2)]:
        F = np.eye(n) + 0.2 * rng.normal(size=(n, n))
        rc_e = rng.uniform(0.2, 2.0, size=mesh.E)
        model = ConsistencyModel(rc=rc_e, F=F)
        p = AngularProfile(mesh, n=n, rc=rc_e, F=F)
        ref = consistency_matrix(mesh, n, model)
        assert abs(p.Y - ref).max() < 1e-12
        p.check_invariants()


def test_edge_length_scaling_is_refinement_invariant_on_a_ring():
    # Brownian prior: the variance of x(pi) - x(0) is rc * pi whatever the resolution
    out = []
    for n_angles in (16, 64):
        p = AngularProfile(ring(n_angles), rc=0.3, rc_scaling="edge_length")
        y = p.Y.toarray()
        d = np.zeros(n_angles)
        d[0], d[n_angles // 2] = 1.0, -1.0
        # difference variance under the improper prior: d^T Y^+ d (d is orthogonal to the null)
        out.append(d @ np.linalg.pinv(y) @ d)
    # two parallel half-rings of length pi: variance rc * pi / 2
    np.testing.assert_allclose(out, 0.3 * np.pi / 2, rtol=1e-9)


# ---------------------------------------------------------------- claim d: pattern unchanged
def test_node_observations_touch_only_the_diagonal_even_after_1e5():
    m = icosphere(3)
    p = AngularProfile(m)
    before = p.data.copy()
    rng = np.random.default_rng(11)
    d = _unit(rng, 100_000)
    p.observe(d, z=rng.normal(size=len(d)), R=rng.uniform(0.5, 2, size=len(d)), method="nearest")
    assert p.Y.nnz == m.N + 2 * m.E  # same pattern
    changed = np.flatnonzero(p.data != before)
    rows = p.indices[changed]
    cols = np.searchsorted(p.indptr, changed, side="right") - 1
    assert changed.size > 0 and np.array_equal(rows, cols)


def test_barycentric_observation_equals_dense_HtRinvH():
    rng = np.random.default_rng(5)
    for mesh, n in [(icosphere(2), 1), (icosphere(1), 2), (ring(10), 1), (ring(7), 2)]:
        p = AngularProfile(mesh, n=n)
        base = p.Y.toarray()
        d = _unit(rng, 30)
        z = rng.normal(size=(30, n))
        a = rng.normal(size=(30, n, n))
        r = a @ np.swapaxes(a, 1, 2) + n * np.eye(n)
        p.observe(d, z if n > 1 else z[:, 0], r, method="barycentric")
        idx, w = mesh.barycentric(d)
        y_ref, v_ref = base.copy(), np.zeros(mesh.N * n)
        for k in range(30):
            h = np.zeros((n, mesh.N * n))
            for node, wk in zip(idx[k], w[k], strict=True):
                h[:, node * n:(node + 1) * n] += wk * np.eye(n)
            ri = np.linalg.inv(r[k])
            y_ref += h.T @ ri @ h
            v_ref += h.T @ ri @ z[k]
        np.testing.assert_allclose(p.Y.toarray(), y_ref, atol=1e-10)
        np.testing.assert_allclose(p.y, v_ref, atol=1e-10)
        assert p.Y.nnz == p.nnz


# ---------------------------------------------------------------- claim h: order-free
@settings(max_examples=25, deadline=None)
@given(st.integers(0, 2**31 - 1), st.integers(1, 6))
def test_information_addition_is_order_and_grouping_free(seed, groups):
    rng = np.random.default_rng(seed)
    m = icosphere(2)
    d = _unit(rng, 200)
    z, r = rng.normal(size=200), rng.uniform(0.1, 3, size=200)
    a = AngularProfile(m)
    a.observe(d, z, r)
    b = AngularProfile(m)
    perm = rng.permutation(200)
    for chunk in np.array_split(perm, groups):
        b.observe(d[chunk], z[chunk], r[chunk])
    np.testing.assert_allclose(b.data, a.data, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(b.y, a.y, rtol=1e-12, atol=1e-12)


def test_fuse_and_subtract_independent_sources():
    rng = np.random.default_rng(2)
    m = icosphere(2)
    d1, d2 = _unit(rng, 40), _unit(rng, 50)
    a, b, both = AngularProfile(m), AngularProfile(m), AngularProfile(m)
    a.observe(d1, rng.normal(size=40), 1.0)
    b.observe(d2, rng.normal(size=50), 2.0)
    both.fuse(a)
    both.fuse(b)
    direct = AngularProfile(m)
    direct.add_information(a.obs_data + b.obs_data, a.y + b.y)
    np.testing.assert_allclose(both.data, direct.data, atol=1e-12)
    both.subtract(b)
    np.testing.assert_allclose(both.data, a.data, atol=1e-12)
    np.testing.assert_allclose(both.y, a.y, atol=1e-12)
    with pytest.raises(FusionValueError, match="different meshes"):
        a.fuse(AngularProfile(icosphere(1)))
    with pytest.raises(FusionValueError, match="consistency models"):
        a.fuse(AngularProfile(m, rc=2.0))


# ---------------------------------------------------------------- bad input, nothing applied
def test_bad_observations_name_index_and_apply_nothing():
    m = icosphere(1)
    p = AngularProfile(m)
    before_data, before_y = p.data.copy(), p.y.copy()
    d = _unit(np.random.default_rng(0), 4)
    cases = [
        (dict(z=[1, 2, np.nan, 4], R=1.0), r"z\[2\] is not finite"),
        (dict(z=[1, 2, 3, 4], R=[1, 1, 1, 0]), r"R\[3\] must be positive"),
        (dict(z=[1, 2, 3, 4], R=[1, -2, 1, 1]), r"R\[1\] must be positive"),
        (dict(z=[1, 2, 3, 4], R=[1, 1, np.inf, 1]), r"R\[2\] is not finite"),
        (dict(z=[1, 2, 3], R=1.0), r"z must have shape \(4,\)"),
        (dict(z=[1, 2, 3, 4], R=np.ones((4, 2))), "R must be a scalar or have shape"),
    ]
    for kwargs, msg in cases:
        with pytest.raises(FusionValueError, match=msg):
            p.observe(d, **kwargs)
    bad_d = d.copy()
    bad_d[1] = [0.0, 0.0, 0.5]
    with pytest.raises(FusionValueError, match=r"directions\[1\] is not a unit vector"):
        p.observe(bad_d, [1, 2, 3, 4], 1.0)
    with pytest.raises(FusionValueError, match=r"nodes\[1\] = 99 is not a node index"):
        p.observe_nodes([0, 99], [1.0, 2.0], 1.0)
    with pytest.raises(FusionValueError, match="method must be"):
        p.observe(d, [1, 2, 3, 4], 1.0, method="bilinear")
    with pytest.raises(FusionValueError, match=r"weights\[0\]"):
        p.observe_cells([0], [[0.5, 0.6, 0.1]], [1.0], 1.0)
    with pytest.raises(FusionValueError, match=r"data index \[0\] = -1"):
        p.add_sparse([-1], [1.0], [], [])
    with pytest.raises(FusionValueError, match=r"y value \[0\] is not finite"):
        p.add_sparse([], [], [3], [np.nan])
    np.testing.assert_array_equal(p.data, before_data)
    np.testing.assert_array_equal(p.y, before_y)


def test_multidimensional_R_must_be_symmetric_positive_definite():
    p = AngularProfile(icosphere(1), n=2)
    d = _unit(np.random.default_rng(1), 2)
    r = np.array([np.eye(2), [[1.0, 2.0], [2.0, 1.0]]])
    with pytest.raises(FusionValueError, match=r"R\[1\] must be positive"):
        p.observe(d, np.zeros((2, 2)), r)
    r[1] = [[1.0, 0.5], [0.0, 1.0]]
    with pytest.raises(FusionValueError, match=r"R\[1\] is not symmetric"):
        p.observe(d, np.zeros((2, 2)), r)


def test_bad_profile_arguments():
    with pytest.raises(FusionValueError, match="n must be an integer >= 1"):
        AngularProfile(ring(5), n=0)
    with pytest.raises(FusionValueError, match="positive definite"):
        AngularProfile(ring(5), rc=-1.0)
    with pytest.raises(FusionValueError, match="rc_scaling"):
        AngularProfile(ring(5), rc_scaling="area")
    with pytest.raises(FusionValueError, match="rc must be a scalar"):
        AngularProfile(ring(5), rc=np.ones(3))
    with pytest.raises(FusionValueError, match=r"fusion\.Mesh"):
        AngularProfile(np.zeros((3, 3)))


def test_Y_view_is_scipy_csc_with_fixed_pattern():
    p = AngularProfile(icosphere(2), n=2)
    y = p.Y
    assert sp.isspmatrix_csc(y) or isinstance(y, sp.csc_matrix)
    assert y.has_sorted_indices
    c = p.copy()
    c.observe_nodes([0], [[1.0, 2.0]], 1.0)
    assert not np.array_equal(c.data, p.data)  # copies are independent
    assert c.indices is p.indices  # ... and share the pattern


# ---------------------------------------------------------------- eq. (4): oriented ring edges
def _hc_equation_4(n_angles: int, F: np.ndarray) -> np.ndarray:
    """The paper's eq. (4) written out: rows ``x_{k+1} - F x_k``, last row ``x_1 - F x_N``."""
    n = F.shape[0]
    hc = np.zeros((n_angles * n, n_angles * n))
    for k in range(n_angles):
        nxt = (k + 1) % n_angles
        hc[k * n:(k + 1) * n, nxt * n:(nxt + 1) * n] = np.eye(n)
        hc[k * n:(k + 1) * n, k * n:(k + 1) * n] = -F
    return hc


@pytest.mark.parametrize("n", [1, 2])
def test_ring_prior_with_user_F_is_equation_4_and_rotation_invariant(n):
    rng = np.random.default_rng(3)
    n_angles = 8
    F = np.array([[0.8]]) if n == 1 else np.array([[0.8, 0.3], [-0.1, 0.9]])
    rc = np.array([[1.5, 0.2], [0.2, 0.7]])[:n, :n]
    p = AngularProfile(ring(n_angles), n=n, rc=rc, F=F)
    y = p.prior.toarray()
    hc = _hc_equation_4(n_angles, F)
    w = np.kron(np.eye(n_angles), np.linalg.inv(rc))
    np.testing.assert_allclose(y, hc.T @ w @ hc, atol=1e-12)
    # rotating the ring by one node leaves the prior unchanged (issue: it did not, 1.28 vs 1.64)
    perm = np.kron(np.roll(np.eye(n_angles), 1, axis=0), np.eye(n))
    np.testing.assert_allclose(perm.T @ y @ perm, y, atol=1e-12)
    blocks = [y[k * n:(k + 1) * n, k * n:(k + 1) * n] for k in range(n_angles)]
    for b in blocks[1:]:
        np.testing.assert_allclose(b, blocks[0], atol=1e-12)
    if n == 1:
        np.testing.assert_allclose(np.diag(y), 1 / 1.5 * (1 + 0.8**2), atol=1e-12)
    # per-edge rc follows the ring's edge order: edge k joins k -> k+1
    rc_e = rng.uniform(0.3, 2.0, size=n_angles)
    pe = AngularProfile(ring(n_angles), n=n, rc=rc_e, F=F)
    we = np.kron(np.diag(1 / rc_e), np.eye(n))
    np.testing.assert_allclose(pe.prior.toarray(), hc.T @ we @ hc, atol=1e-12)


def test_user_edge_order_and_orientation_are_kept():
    r = ring(5)
    rev = r.edges[::-1, ::-1].copy()  # same graph, every edge reversed, reverse order
    from fusion import Mesh

    m = Mesh.from_arrays(r.nodes, edges=rev)
    assert m.edges.tolist() == rev.tolist()
    F = np.array([[0.5]])
    rc_e = np.arange(1.0, 6.0)
    y = AngularProfile(m, rc=rc_e, F=F).prior.toarray()
    hc = np.zeros((5, 5))
    for k, (i, j) in enumerate(rev):
        hc[k, j], hc[k, i] = 1.0, -0.5
    np.testing.assert_allclose(y, hc.T @ np.diag(1 / rc_e) @ hc, atol=1e-12)
