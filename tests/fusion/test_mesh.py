"""Meshes over viewing directions: construction, validation and locating directions."""

import numpy as np
import pytest
import trimesh
from hypothesis import given, settings
from hypothesis import strategies as st

from fusion import FusionValueError, Mesh, icosphere, ring


def _unit(rng, m):
    d = rng.normal(size=(m, 3))
    return d / np.linalg.norm(d, axis=1, keepdims=True)


def test_ring_nodes_and_edges():
    m = ring(12)
    assert m.N == 12 and m.E == 12 and m.faces is None
    np.testing.assert_allclose(m.azimuth, 2 * np.pi * np.arange(12) / 12, atol=1e-15)
    assert (m.azimuth >= 0).all() and (m.azimuth < 2 * np.pi).all()
    np.testing.assert_allclose(m.elevation, 0, atol=1e-15)
    # periodic: every node has exactly two neighbours
    deg = np.bincount(m.edges.ravel(), minlength=12)
    assert (deg == 2).all()
    np.testing.assert_allclose(m.edge_lengths, 2 * np.pi / 12)


@pytest.mark.parametrize("level", [0, 1, 2, 3, 4])
def test_icosphere_counts_and_regularity(level):
    m = icosphere(level)
    assert m.N == 10 * 4**level + 2
    assert m.E == 30 * 4**level
    assert len(m.faces) == 20 * 4**level
    np.testing.assert_allclose(np.linalg.norm(m.nodes, axis=1), 1, atol=1e-12)
    deg = np.bincount(m.edges.ravel(), minlength=m.N)
    assert set(np.unique(deg)) <= {5, 6}
    # near-equal edges: the regular mesh the paper asks for (max/min < 1.25 at every level)
    assert m.edge_lengths.max() / m.edge_lengths.min() < 1.25
    assert (m.elevation >= -np.pi / 2).all() and (m.elevation <= np.pi / 2).all()


def test_fingerprint_identifies_meshes():
    assert icosphere(2).fingerprint == icosphere(2).fingerprint
    assert icosphere(2).fingerprint != icosphere(3).fingerprint
    assert ring(10).fingerprint != ring(11).fingerprint


def test_from_trimesh_and_arrays_roundtrip():
    tm = trimesh.creation.icosphere(subdivisions=2)
    m = Mesh.from_trimesh(tm, normalize=True)
    assert m.N == 162 and m.E == 480
    m2 = Mesh.from_arrays(m.nodes, faces=m.faces, edges=m.edges)
    assert m2.fingerprint == m.fingerprint


def test_bad_meshes_are_refused_with_index_and_value():
    good = icosphere(1)
    nodes = good.nodes.copy()
    nodes[7] *= 1.5
    with pytest.raises(FusionValueError, match=r"mesh nodes\[7\] is not a unit vector"):
        Mesh.from_arrays(nodes, faces=good.faces)
    nodes = good.nodes.copy()
    nodes[3, 1] = np.nan
    with pytest.raises(FusionValueError, match=r"mesh nodes\[3\] is not finite"):
        Mesh.from_arrays(nodes, faces=good.faces)
    edges = np.concatenate([good.edges, good.edges[[4]][:, ::-1]])
    with pytest.raises(FusionValueError, match="duplicates edges"):
        Mesh.from_arrays(good.nodes, edges=edges)
    with pytest.raises(FusionValueError, match="self-loop"):
        Mesh.from_arrays(good.nodes, edges=np.concatenate([good.edges, [[2, 2]]]))
    with pytest.raises(FusionValueError, match=r"outside \[0, 41\]"):
        Mesh.from_arrays(good.nodes, edges=np.concatenate([good.edges, [[2, 42]]]))
    # two separate rings: not connected, so consistency could not propagate
    r = ring(6)
    nodes = np.concatenate([r.nodes, r.nodes[:, [2, 0, 1]]])
    edges = np.concatenate([r.edges, r.edges + 6])
    with pytest.raises(FusionValueError, match="not connected: 2 components"):
        Mesh.from_arrays(nodes, edges=edges)
    with pytest.raises(FusionValueError, match="ring"):
        ring(2)
    with pytest.raises(FusionValueError, match="level"):
        icosphere(-1)


def test_nearest_matches_brute_force():
    m = icosphere(3)
    d = _unit(np.random.default_rng(3), 2000)
    brute = np.argmax(d @ m.nodes.T, axis=1)
    np.testing.assert_array_equal(m.nearest(d), brute)


def test_locate_reconstructs_direction_and_contains_it():
    m = icosphere(3)
    d = _unit(np.random.default_rng(4), 5000)
    cell, w = m.locate(d)
    assert (w >= 0).all()
    np.testing.assert_allclose(w.sum(axis=1), 1, atol=1e-12)
    # the weighted corners point exactly along d (central projection barycentrics)
    p = np.einsum("mk,mkj->mj", w, m.nodes[m.faces[cell]])
    p /= np.linalg.norm(p, axis=1, keepdims=True)
    np.testing.assert_allclose(p, d, atol=1e-12)


def _node_weights(m, cell, w):
    """(len, N) interpolation weights of located directions (independent of edge ties)."""
    import scipy.sparse as sp

    rows = np.repeat(np.arange(len(cell)), w.shape[1])
    return sp.csr_matrix((w.ravel(), (rows, m.cells[cell].ravel())), shape=(len(cell), m.N))


@pytest.mark.parametrize("level", [1, 3])
def test_locate_path_matches_locate(level):
    m = icosphere(level)
    rng = np.random.default_rng(40 + level)
    t = np.linspace(0.0, 12 * np.pi, 4000)
    el = 0.5 + 0.4 * np.sin(0.7 * t)
    path = np.column_stack([np.cos(el) * np.cos(t), np.cos(el) * np.sin(t), np.sin(el)])
    # a path, random jumps, the nodes themselves (on edges and corners) and a pole
    d = np.concatenate([path, _unit(rng, 300), m.nodes, [[0.0, 0.0, 1.0]], path[::-7]])
    c0, w0 = m.locate(d)
    c1, w1 = m.locate_path(d)
    assert (w1 >= 0).all()
    np.testing.assert_allclose(w1.sum(axis=1), 1, atol=1e-12)
    diff = _node_weights(m, c0, w0) - _node_weights(m, c1, w1)
    assert abs(diff).max() <= 1e-9
    p = np.einsum("mk,mkj->mj", w1, m.nodes[m.faces[c1]])
    np.testing.assert_allclose(p / np.linalg.norm(p, axis=1, keepdims=True), d, atol=1e-12)


def test_locate_path_on_a_ring_is_locate():
    m = ring(12)
    d = _unit(np.random.default_rng(5), 50)
    for a, b in zip(m.locate(d), m.locate_path(d), strict=True):
        np.testing.assert_array_equal(a, b)


def test_locate_at_nodes_gives_unit_weight():
    m = icosphere(2)
    idx, w = m.barycentric(m.nodes)
    picked = idx[np.arange(m.N), np.argmax(w, axis=1)]
    np.testing.assert_array_equal(picked, np.arange(m.N))
    np.testing.assert_allclose(w.max(axis=1), 1, atol=1e-9)


@settings(max_examples=60, deadline=None)
@given(st.floats(0, 2 * np.pi, exclude_max=True), st.floats(-1.4, 1.4))
def test_ring_locate_by_azimuth(theta, elev):
    m = ring(10)
    d = np.array([[np.cos(elev) * np.cos(theta), np.cos(elev) * np.sin(theta), np.sin(elev)]])
    idx, w = m.barycentric(d)
    step = 2 * np.pi / 10
    i0 = int(np.floor(theta / step)) % 10
    assert idx[0, 0] == i0 and idx[0, 1] == (i0 + 1) % 10
    np.testing.assert_allclose(w[0, 1], theta / step - np.floor(theta / step), atol=1e-9)
    assert m.nearest(d)[0] == int(np.round(theta / step)) % 10


def test_bad_directions_name_the_index():
    m = icosphere(1)
    d = _unit(np.random.default_rng(0), 5)
    d[2] *= 2
    with pytest.raises(FusionValueError, match=r"directions\[2\] is not a unit vector"):
        m.locate(d)
    d[2] = np.nan
    with pytest.raises(FusionValueError, match=r"directions\[2\] is not finite"):
        m.nearest(d)
    with pytest.raises(FusionValueError, match=r"shape \(m, 3\)"):
        m.nearest(np.zeros((4, 2)))


def test_ring_edges_go_around_the_ring():
    m = ring(6)
    assert m.edges.tolist() == [[0, 1], [1, 2], [2, 3], [3, 4], [4, 5], [5, 0]]


def test_directions_near_unit_are_normalised_the_rest_refused():
    from fusion import AngularProfile
    from fusion.mesh import DIRECTION_TOL, UNIT_TOL

    m = icosphere(2)
    exact = np.array([[0.0, -1.0, 1.0]]) / np.sqrt(2)
    four_dp = np.array([[0.0, -0.7071, 0.7071]])  # norm 0.99999 (the README example)
    a, b = AngularProfile(m), AngularProfile(m)
    a.observe(exact, z=[3.9], R=[0.01])
    b.observe(four_dp, z=[3.9], R=[0.01])
    np.testing.assert_allclose(b.data, a.data, rtol=1e-9, atol=0)
    np.testing.assert_array_equal(m.nearest(four_dp), m.nearest(exact))
    # just inside and just outside the rule, on both sides of 1
    for scale in (1 - 0.9 * DIRECTION_TOL, 1 + 0.9 * DIRECTION_TOL):
        m.locate(exact * scale)
    for scale in (1 - 1.1 * DIRECTION_TOL, 1 + 1.1 * DIRECTION_TOL):
        d = np.concatenate([exact, exact * scale])
        with pytest.raises(FusionValueError, match=r"directions\[1\] is not a unit vector: "
                                                   r"\[.*\] has norm .* within 0\.001"):
            a.observe(d, z=[1.0, 1.0], R=1.0)
    # mesh nodes are not normalised: they must be unit within UNIT_TOL
    nodes = m.nodes.copy()
    nodes[3] *= 1 + 10 * UNIT_TOL
    with pytest.raises(FusionValueError, match=r"mesh nodes\[3\] is not a unit vector"):
        Mesh.from_arrays(nodes, faces=m.faces)
