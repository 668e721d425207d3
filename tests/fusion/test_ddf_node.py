"""FusionNode protocol: burst recovery, stale/duplicate messages, prior once, chaos schedules."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fusion.ddf import FusionNode, Topology, TopologyError, UnknownObjectError
from fusion.mesh import icosphere, ring
from fusion.profile import AngularProfile
from tests.fusion.ddf_helpers import Recorder, random_obs, rel_err

MESH = icosphere(1)


def _pair():
    return FusionNode(0, MESH, neighbours=[1]), FusionNode(1, MESH, neighbours=[0])


def test_message_carries_observation_information_only():
    a, _ = _pair()
    c = AngularProfile(MESH)
    d, z, r = random_obs(np.random.default_rng(0), 2)
    a.observe(3, d, z, r)
    c.observe(d, z, r)
    (m,) = a.outbox()
    obs = c.obs_data
    assert np.array_equal(np.sort(m.data_idx), np.flatnonzero(obs))  # exactly the touched entries
    assert np.allclose(m.data_val, obs[m.data_idx], rtol=1e-15, atol=0)  # no prior in them
    assert np.allclose(m.y_val, c.y[m.y_idx], rtol=1e-15, atol=0)
    assert len(m.data_idx) < c.nnz // 4


def test_prior_counted_once_at_every_node():
    a, b = _pair()
    d, z, r = random_obs(np.random.default_rng(1), 3)
    a.observe(3, d, z, r)
    for _ in range(3):  # several rounds, acks and resends
        for m in a.outbox():
            b.receive(m.to_bytes())
        for m in b.outbox():
            a.receive(m.to_bytes())
    c = AngularProfile(MESH)
    c.observe(d, z, r)
    for node in (a, b):
        data, y = node.information(3)
        assert rel_err(data, c.data) < 1e-15 and rel_err(y, c.y) < 1e-15
        node.profile(3).check_invariants()
    assert not a.has_pending() and not b.has_pending()


def test_lost_message_recovered_by_next_burst_and_stale_ignored():
    a, b = _pair()
    rng = np.random.default_rng(2)
    c = AngularProfile(MESH)
    obs = [random_obs(rng, 2) for _ in range(3)]
    sent = []
    for d, z, r in obs:
        a.observe(7, d, z, r)
        c.observe(d, z, r)
        (m,) = a.outbox()
        sent.append(m.to_bytes())
    assert [m for m in a.outbox()] != []  # unacked: still resending
    # only the last one arrives: it is cumulative since the (never) acked version 0
    assert b.receive(sent[2]) is True
    assert rel_err(b.information(7)[0], c.data) < 1e-14
    before = b.information(7)
    # older versions and duplicates arriving late change nothing
    assert b.receive(sent[0]) is False
    assert b.receive(sent[1]) is False
    assert b.receive(sent[2]) is False
    after = b.information(7)
    assert np.array_equal(before[0], after[0]) and np.array_equal(before[1], after[1])
    # the ack stops the resends
    (ack,) = b.outbox()
    assert not ack.carries_data and ack.ack == 3
    a.receive(ack.to_bytes())
    assert a.outbox() == [] and not a.has_pending()


def test_message_relative_to_acked_version_only_carries_new_entries():
    a, b = _pair()
    a.observe_nodes(1, [0, 1], [1.0, 2.0], [0.5, 0.5])
    b.receive(a.outbox()[0])
    a.receive(b.outbox()[0])  # ack of version 1
    a.observe_nodes(1, [5], [3.0], [0.5])
    (m,) = a.outbox()
    assert m.base == 1 and m.seq == 2
    assert list(m.y_idx) == [5] and len(m.data_idx) == 1


def test_retransmit_interval_with_clock():
    a = FusionNode(0, MESH, neighbours=[1], retransmit_s=1.0)
    a.observe_nodes(1, [0], [1.0], [1.0])
    assert len(a.outbox(now=0.0)) == 1
    assert a.outbox(now=0.5) == []
    assert len(a.outbox(now=1.0)) == 1


def test_object_and_link_errors():
    a = FusionNode(0, MESH, neighbours=[1], objects=[1, 2])
    with pytest.raises(UnknownObjectError, match="object id 3 is not tracked"):
        a.observe_nodes(3, [0], [1.0], [1.0])
    with pytest.raises(UnknownObjectError, match="no information on object 2"):
        a.estimate(2)
    with pytest.raises(TopologyError, match="already has a channel link to 1"):
        a.add_link(1)
    with pytest.raises(TopologyError, match="itself"):
        a.add_link(0)
    with pytest.raises(TopologyError, match="kind 'tree'"):
        a.add_link(4, "tree")
    # a failing observation leaves the node untouched
    a.observe_nodes(1, [0], [1.0], [1.0])
    before = a.information(1)
    with pytest.raises(Exception, match=r"R|variance|positive"):
        a.observe_nodes(1, [0], [1.0], [-1.0])
    assert np.array_equal(before[0], a.information(1)[0])


@settings(max_examples=25, deadline=None)
@given(
    seed=st.integers(0, 2**31 - 1),
    n_nodes=st.integers(2, 6),
    steps=st.integers(20, 150),
    p_dup=st.floats(0.0, 0.5),
)
def test_chaos_schedule_exact_after_reliable_phase(seed, n_nodes, steps, p_dup):
    """Adversarial delivery: any order, drops, duplicates; then quiet delivery -> exact."""
    rng = np.random.default_rng(seed)
    mesh = ring(9)
    topo = Topology.random_tree(n_nodes, rng)
    nodes = {v: FusionNode.from_topology(topo, v, mesh) for v in topo.nodes}
    rec = Recorder(AngularProfile(mesh))
    pool: list[bytes] = []
    dest: list[int] = []
    for _ in range(steps):
        act = rng.random()
        if act < 0.25:
            v = int(rng.integers(n_nodes))
            d, z, r = random_obs(rng, int(rng.integers(1, 3)))
            rec.observe(nodes[v], int(rng.integers(2)), d, z, r)
        elif act < 0.5:
            v = int(rng.integers(n_nodes))
            for m in nodes[v].outbox():
                pool.append(m.to_bytes())
                dest.append(m.receiver)
        elif pool:
            k = int(rng.integers(len(pool)))
            if act < 0.9:
                nodes[dest[k]].receive(pool[k])
            if act >= 0.9 or rng.random() >= p_dup:  # keep it in the pool -> duplicate later
                pool.pop(k)
                dest.pop(k)
    # late arrivals of everything still in flight, in random order
    for k in rng.permutation(len(pool)):
        nodes[dest[k]].receive(pool[k])
    for _ in range(4 * n_nodes + 4):
        for v in sorted(nodes):
            for m in nodes[v].outbox():
                nodes[m.receiver].receive(m.to_bytes())
    assert not any(nd.has_pending() for nd in nodes.values())
    for oid, c in rec.central.items():
        for nd in nodes.values():
            data, y = nd.information(oid)
            assert rel_err(data, c.data) <= 1e-9 and rel_err(y, c.y) <= 1e-9


def test_silent_peer_bounded_memory_then_exact():
    from fusion.ddf.channel import MAX_EPOCHS

    a, b = _pair()
    rng = np.random.default_rng(8)
    c = AngularProfile(MESH)
    kept = []
    for k in range(100):  # the peer hears nothing for 100 versions
        d, z, r = random_obs(rng, 1)
        a.observe(2, d, z, r)
        c.observe(d, z, r)
        (m,) = a.outbox()
        if k in (40, 41):
            kept.append(m.to_bytes())
    st = a._objects[2].streams[1]
    assert st.version == 100 and len(st._epochs) <= MAX_EPOCHS
    b.receive(kept[0])  # an old version arrives and is acknowledged
    a.receive(b.outbox()[0])
    assert st.acked == 41
    assert b.receive(kept[1]) is True  # version 42, still relative to version 0
    a.receive(b.outbox()[0])
    (m,) = a.outbox()
    assert m.base == 42
    b.receive(m)
    assert rel_err(b.information(2)[0], c.data) < 1e-13
    assert rel_err(b.information(2)[1], c.y) < 1e-13
