"""Channel-filter DDF over the simulated network: exact on trees, no double counting."""

from __future__ import annotations

import numpy as np
import pytest

from fusion.ddf import FusionNode, LinkModel, Network, Topology, sparse_logdet
from fusion.mesh import icosphere, ring
from fusion.profile import AngularProfile
from tests.fusion.ddf_helpers import Recorder, random_obs, rel_err

HOSTILE = LinkModel(
    latency_s=0.05,
    jitter_s=0.08,
    loss=0.3,
    duplicate=0.2,
    reorder=0.2,
    reorder_delay_s=0.15,
)


def build(topo: Topology, mesh, n=1, retransmit_s=0.2, **kw):
    return {
        v: FusionNode.from_topology(topo, v, mesh, n, retransmit_s=retransmit_s, **kw)
        for v in topo.nodes
    }


def schedule_stream(net, nodes, rec, rng, objects, n, t_end, rate=3, m=4):
    """Random observation bursts: each node, each object, ``rate`` bursts over [0, t_end]."""
    for v in sorted(nodes):
        for oid in objects:
            for t in np.sort(rng.uniform(0.0, t_end, size=rate)):
                d, z, r = random_obs(rng, m, n)
                method = "barycentric" if rng.random() < 0.7 else "nearest"
                net.schedule(
                    float(t),
                    lambda v=v, oid=oid, d=d, z=z, r=r, me=method: rec.observe(
                        nodes[v], oid, d, z, r, me
                    ),
                )


def assert_all_equal_central(nodes, rec, tol=1e-9):
    for oid, c in rec.central.items():
        for v, node in nodes.items():
            d, y = node.information(oid)
            assert rel_err(d, c.data) <= tol, (v, oid, rel_err(d, c.data))
            assert rel_err(y, c.y) <= tol, (v, oid, rel_err(y, c.y))


@pytest.mark.parametrize("n_nodes", [2, 3, 4, 5, 6, 7, 8])
def test_random_tree_exact_under_loss_dup_reorder_outage(n_nodes):
    rng = np.random.default_rng(100 + n_nodes)
    mesh = icosphere(1)
    topo = Topology.random_tree(n_nodes, rng)
    nodes = build(topo, mesh)
    rec = Recorder(AngularProfile(mesh))
    ln = topo.links[int(rng.integers(len(topo.links)))]
    models = {
        (ln.a, ln.b): LinkModel(**{**HOSTILE.__dict__, "outages": ((0.3, 1.5),)}),
        (ln.b, ln.a): LinkModel(**{**HOSTILE.__dict__, "outages": ((0.3, 1.5),)}),
    }
    net = Network(nodes, topo, rng, link=HOSTILE, link_models=models, tick_s=0.02)
    schedule_stream(net, nodes, rec, rng, objects=[3, 11], n=1, t_end=2.0)
    net.run(1.0)
    # mid-outage the two sides cannot agree yet
    t = net.run_until_quiet(max_time=120.0)
    assert t > 1.5
    assert net.stats.lost > 0 and net.stats.duplicated > 0
    assert_all_equal_central(nodes, rec)


def test_partition_heals_and_n2_full_covariance():
    rng = np.random.default_rng(7)
    mesh = ring(16)
    topo = Topology(range(5), [(0, 1), (1, 2), (1, 3), (3, 4)])
    nodes = build(topo, mesh, n=2, rc=[[0.5, 0.1], [0.1, 2.0]])
    rec = Recorder(AngularProfile(mesh, n=2, rc=[[0.5, 0.1], [0.1, 2.0]]))
    net = Network(nodes, topo, rng, link=HOSTILE, tick_s=0.02)
    net.partition(0.0, 2.0, {3, 4})
    schedule_stream(net, nodes, rec, rng, objects=[0], n=2, t_end=1.5, rate=4)
    net.run(1.9)
    # during the partition {3, 4} cannot know the others' observations
    d3, _ = nodes[3].information(0)
    assert rel_err(d3, rec.central[0].data) > 1e-3
    net.run_until_quiet(max_time=120.0)
    assert_all_equal_central(nodes, rec)


def test_deterministic_for_a_seed():
    def run(seed):
        rng = np.random.default_rng(seed)
        mesh = ring(10)
        topo = Topology.chain(3)
        nodes = build(topo, mesh)
        rec = Recorder(AngularProfile(mesh))
        net = Network(nodes, topo, rng, link=HOSTILE)
        schedule_stream(net, nodes, rec, rng, objects=[1], n=1, t_end=1.0)
        t = net.run_until_quiet(60.0)
        return t, net.stats.sent, net.stats.bytes_sent, nodes[2].information(1)[0]

    a, b, c = run(5), run(5), run(6)
    assert a[:3] == b[:3] and np.array_equal(a[3], b[3])
    assert a[:3] != c[:3]


def _loewner_gap(c: AngularProfile, data: np.ndarray) -> float:
    """Smallest eigenvalue of Y_central - Y_node, relative to ||Y_central||."""
    diff = (c.Y - c.pattern.csc(data)).toarray()
    ev = np.linalg.eigvalsh(0.5 * (diff + diff.T))
    return float(ev.min() / np.abs(c.Y.toarray()).max())


def test_no_double_counting_loewner_at_every_checkpoint():
    rng = np.random.default_rng(21)
    mesh = ring(12)
    topo = Topology(range(6), [(0, 1), (1, 2), (2, 3), (1, 4), (4, 5)])
    nodes = build(topo, mesh)
    rec = Recorder(AngularProfile(mesh))
    net = Network(nodes, topo, rng, link=HOSTILE, tick_s=0.02)
    schedule_stream(net, nodes, rec, rng, objects=[0], n=1, t_end=3.0, rate=5, m=2)
    checked = 0
    for t in np.arange(0.25, 4.0, 0.25):
        net.run(float(t))
        if 0 not in rec.central:
            continue
        for node in nodes.values():
            if 0 in node.object_ids:
                assert _loewner_gap(rec.central[0], node.information(0)[0]) >= -1e-12
                checked += 1
    assert checked > 30
    net.run_until_quiet(120.0)
    assert_all_equal_central(nodes, rec)


def test_loewner_check_detects_double_counting():
    """Negative control: a cycle of channel links (bypassing Topology) double counts."""
    mesh = ring(12)
    rng = np.random.default_rng(3)
    nodes = {
        0: FusionNode(0, mesh, neighbours=[1, 2]),
        1: FusionNode(1, mesh, neighbours=[0, 2]),
        2: FusionNode(2, mesh, neighbours=[0, 1]),
    }
    rec = Recorder(AngularProfile(mesh))
    for v in nodes:
        d, z, r = random_obs(rng, 3)
        rec.observe(nodes[v], 0, d, z, r)
    for _ in range(4):
        for v in sorted(nodes):
            for m in nodes[v].outbox():
                nodes[m.receiver].receive(m.to_bytes())
    assert min(_loewner_gap(rec.central[0], nd.information(0)[0]) for nd in nodes.values()) < -1e-6


def test_logdet_bounded_by_central_on_large_mesh():
    rng = np.random.default_rng(9)
    mesh = icosphere(3)  # N = 642
    topo = Topology.star(4)
    nodes = build(topo, mesh)
    rec = Recorder(AngularProfile(mesh))
    net = Network(nodes, topo, rng, link=HOSTILE, tick_s=0.02)
    schedule_stream(net, nodes, rec, rng, objects=[5], n=1, t_end=1.0, rate=3, m=30)
    for t in (0.3, 0.6, 0.9, 1.2):
        net.run(t)
        if 5 not in rec.central:
            continue
        ld_c = sparse_logdet(rec.central[5].Y)
        for node in nodes.values():
            if 5 in node.object_ids:
                ld = sparse_logdet(node.profile(5).Y)
                assert ld <= ld_c + 1e-9 * abs(ld_c)
    net.run_until_quiet(60.0)
    assert_all_equal_central(nodes, rec)


def test_late_joining_node_catches_up():
    rng = np.random.default_rng(4)
    mesh = icosphere(1)
    topo = Topology.chain(3)
    nodes = build(topo, mesh)
    rec = Recorder(AngularProfile(mesh))
    for v in nodes:
        d, z, r = random_obs(rng, 6)
        rec.observe(nodes[v], 2, d, z, r)
    net = Network(nodes, topo, rng, link=HOSTILE)
    net.run_until_quiet(60.0)
    # node 3 joins, linked to node 2, and has seen nothing
    topo2 = Topology(range(4), [(0, 1), (1, 2), (2, 3)])
    late = FusionNode(3, mesh, neighbours=[2], retransmit_s=0.2)
    nodes[2].add_link(3)
    nodes[3] = late
    d, z, r = random_obs(rng, 2)
    rec.observe(late, 2, d, z, r)
    net2 = Network(nodes, topo2, rng, link=HOSTILE)
    net2.run_until_quiet(60.0)
    assert_all_equal_central(nodes, rec)


def test_network_rejects_mismatched_nodes():
    mesh = ring(8)
    topo = Topology.chain(3)
    nodes = {
        0: FusionNode(0, mesh, neighbours=[1]),
        1: FusionNode(1, mesh, neighbours=[0]),
        2: FusionNode(2, mesh, neighbours=[1]),
    }
    from fusion.ddf import TopologyError

    with pytest.raises(TopologyError, match="node 1"):
        Network(nodes, topo, np.random.default_rng(0))


def test_latency_and_bandwidth_set_arrival_time():
    mesh = ring(8)
    topo = Topology.chain(2)
    nodes = build(topo, mesh, retransmit_s=100.0)
    nodes[0].observe_nodes(0, [1, 2], [1.0, 2.0], [1.0, 1.0])
    from fusion.ddf import message_size

    size = message_size(2, 2)  # node observations: 2 diagonal entries, 2 vector entries
    bw = 8.0 * size / 0.5  # the message occupies the link for 0.5 s
    link = LinkModel(latency_s=0.25, bandwidth_bps=bw)
    net = Network(nodes, topo, np.random.default_rng(0), link=link, tick_s=0.01)
    net.run(0.74)
    assert nodes[1].object_ids == []
    net.run(0.76)
    assert nodes[1].object_ids == [0]
    assert net.stats.per_link_bytes[(0, 1)] == size


def test_link_model_validation():
    from fusion.errors import FusionValueError

    with pytest.raises(FusionValueError, match=r"loss=1.5"):
        LinkModel(loss=1.5)
    with pytest.raises(FusionValueError, match=r"latency_s=-1"):
        LinkModel(latency_s=-1)
    with pytest.raises(FusionValueError, match=r"outages\[0\]"):
        LinkModel(outages=((2.0, 1.0),))
    with pytest.raises(FusionValueError, match="bandwidth_bps=0"):
        LinkModel(bandwidth_bps=0)


def test_congested_link_drops_tail_and_still_converges():
    rng = np.random.default_rng(13)
    mesh = icosphere(1)
    topo = Topology.chain(3)
    nodes = build(topo, mesh, retransmit_s=0.0)  # resend on every tick: offered load >> capacity
    rec = Recorder(AngularProfile(mesh))
    link = LinkModel(latency_s=0.02, bandwidth_bps=2e4, queue_s=0.2, loss=0.1)
    net = Network(nodes, topo, rng, link=link, tick_s=0.01)
    schedule_stream(net, nodes, rec, rng, objects=[0], n=1, t_end=1.0, rate=3, m=5)
    net.run_until_quiet(600.0)
    assert net.stats.queue_drops > 0
    assert_all_equal_central(nodes, rec)
