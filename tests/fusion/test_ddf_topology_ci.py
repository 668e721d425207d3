"""Topology checks (trees only, cycles named) and covariance-intersection links."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp

from fusion.ddf import FusionNode, LinkModel, Network, Topology, TopologyError, sparse_logdet
from fusion.ddf.ci import ci_weight
from fusion.mesh import ring
from fusion.profile import AngularProfile
from tests.fusion.ddf_helpers import Recorder, rel_err


def test_cycle_refused_and_named():
    with pytest.raises(TopologyError, match=r"closes the cycle 0 -> 1 -> 2 -> 0"):
        Topology(range(3), [(0, 1), (1, 2), (2, 0)])
    with pytest.raises(TopologyError, match=r"cycle 3 -> 1 -> 0 -> 4 -> 5 -> 3"):
        Topology(range(7), [(0, 1), (1, 2), (1, 3), (0, 4), (4, 5), (5, 6), (3, 5)])


def test_ci_link_may_close_a_cycle_and_other_errors():
    t = Topology(range(3), [(0, 1), (1, 2), (0, 2, "ci")])
    assert t.neighbours(0) == {1: "channel", 2: "ci"}
    with pytest.raises(TopologyError, match="self link"):
        Topology(range(2), [(1, 1)])
    with pytest.raises(TopologyError, match="unknown node 5"):
        Topology(range(2), [(0, 5)])
    with pytest.raises(TopologyError, match="given twice"):
        Topology(range(2), [(0, 1), (1, 0, "ci")])
    with pytest.raises(TopologyError, match="kind 'mesh'"):
        Topology(range(2), [(0, 1, "mesh")])
    with pytest.raises(TopologyError, match="repeated"):
        Topology([0, 0, 1], [])


def test_random_tree_is_a_tree():
    rng = np.random.default_rng(0)
    for n in range(2, 9):
        t = Topology.random_tree(n, rng)
        assert len(t.links) == n - 1


def test_sparse_logdet_matches_dense():
    rng = np.random.default_rng(1)
    a = sp.random(40, 40, density=0.1, random_state=2)
    m = (a @ a.T + sp.eye(40) * 0.5).tocsc()
    assert np.isclose(sparse_logdet(m), np.linalg.slogdet(m.toarray())[1], rtol=1e-12)
    prior_only = AngularProfile(ring(10)).Y  # rank N - 1
    assert sparse_logdet(prior_only) == -np.inf
    assert sparse_logdet(sp.csc_matrix(-np.eye(3))) == -np.inf
    del rng


def test_golden_section_finds_concave_max():
    w, _, f1, f0 = ci_weight(lambda w: -((w - 0.3141) ** 2), tol=1e-6)
    assert abs(w - 0.3141) < 1e-5 and f1 == -((1 - 0.3141) ** 2) and f0 == -(0.3141**2)
    w, *_ = ci_weight(lambda w: w, tol=1e-6)
    assert w == 1.0


def _two_sided(mesh, rng):
    """Two nodes joined only by a CI link, observing opposite halves of a ring."""
    topo = Topology([0, 1], [(0, 1, "ci")])
    nodes = {v: FusionNode.from_topology(topo, v, mesh, retransmit_s=0.2) for v in (0, 1)}
    rec = Recorder(AngularProfile(mesh))
    ang = {0: np.linspace(0.1, 2.5, 5), 1: np.linspace(3.3, 5.8, 3)}
    for v, a in ang.items():
        d = np.stack([np.cos(a), np.sin(a), np.zeros_like(a)], axis=1)
        rec.observe(nodes[v], 0, d, rng.normal(size=len(a)), rng.uniform(0.05, 0.2, len(a)))
    net = Network(nodes, topo, rng, link=LinkModel(latency_s=0.05, loss=0.3, duplicate=0.2))
    net.run_until_quiet(60.0)
    return nodes, rec


def test_ci_link_conservative_yet_more_informative():
    rng = np.random.default_rng(11)
    mesh = ring(14)
    nodes, rec = _two_sided(mesh, rng)
    central = rec.central[0]
    for v in (0, 1):
        prof, (res,) = nodes[v].fused_profile(0)
        ya = nodes[v].profile(0).Y.toarray()
        y_ci = prof.Y.toarray()
        # conservative: Y_ci <= Y_central in the Loewner order
        gap = np.linalg.eigvalsh(central.Y.toarray() - y_ci).min()
        assert gap >= -1e-10 * np.abs(central.Y.toarray()).max()
        # more information than either side alone
        ld_ci = np.linalg.slogdet(y_ci)[1]
        other = nodes[1 - v].profile(0).Y.toarray()
        assert ld_ci > np.linalg.slogdet(ya)[1] + 1e-3
        assert ld_ci > np.linalg.slogdet(other)[1] + 1e-3
        assert 0.0 < res.w < 1.0 and np.isclose(res.logdet, ld_ci, rtol=1e-10)
        # the stated criterion: w maximises log det (independent dense grid search)
        grid = np.linspace(0, 1, 401)
        lds = [np.linalg.slogdet(w * ya + (1 - w) * other)[1] for w in grid]
        assert abs(grid[int(np.argmax(lds))] - res.w) < 5e-3
        assert res.logdet >= max(lds) - 1e-6
        # sparsity pattern kept, y fused with the same weight
        assert prof.data.shape == central.data.shape
        ya_vec = nodes[v].profile(0).y
        yb_vec = nodes[1 - v].profile(0).y
        w = res.w
        assert np.allclose(prof.y, w * ya_vec + (1 - w) * yb_vec, rtol=1e-12, atol=1e-12)
        # the tree state itself is untouched by CI (never fed back)
        assert rel_err(nodes[v].profile(0).data, central.data) > 1e-3
        est = nodes[v].estimate(0)
        assert np.isfinite(est.mean).all() and np.isclose(est.logdet, ld_ci, rtol=1e-9)


def test_cycle_closed_by_ci_link_stays_exact_on_the_tree():
    rng = np.random.default_rng(12)
    mesh = ring(12)
    topo = Topology(range(3), [(0, 1), (1, 2), (0, 2, "ci")])
    nodes = {v: FusionNode.from_topology(topo, v, mesh, retransmit_s=0.2) for v in range(3)}
    rec = Recorder(AngularProfile(mesh))
    for v in range(3):
        a = rng.uniform(0, 2 * np.pi, 3)
        d = np.stack([np.cos(a), np.sin(a), np.zeros(3)], axis=1)
        rec.observe(nodes[v], 0, d, rng.normal(size=3), rng.uniform(0.1, 1, 3))
    net = Network(nodes, topo, rng, link=LinkModel(latency_s=0.05, loss=0.3, duplicate=0.3))
    net.run_until_quiet(60.0)
    c = rec.central[0]
    for v in range(3):
        d, y = nodes[v].information(0)
        assert rel_err(d, c.data) <= 1e-9 and rel_err(y, c.y) <= 1e-9
    prof, _ = nodes[0].fused_profile(0)
    gap = np.linalg.eigvalsh(c.Y.toarray() - prof.Y.toarray()).min()
    assert gap >= -1e-9 * np.abs(c.data).max()
    assert rel_err(prof.data, c.data) <= 1e-9  # both ends already hold the central state
