"""The same exchange over UDP between two processes (loopback) as in-process."""

from __future__ import annotations

import multiprocessing as mp

import numpy as np
import pytest

from fusion.ddf import FusionNode, LinkModel, Network, Topology
from fusion.ddf.udp import UdpEndpoint
from fusion.mesh import icosphere
from fusion.profile import AngularProfile
from tests.fusion.ddf_helpers import random_obs, rel_err, udp_peer_main


def _observations(seed: int, m: int):
    rng = np.random.default_rng(seed)
    out = []
    for oid in (1, 2):
        for _ in range(3):
            out.append((oid, *random_obs(rng, m)))
    return out


def _in_process(level, obs_a, obs_b):
    mesh = icosphere(level)
    topo = Topology.chain(2)
    nodes = {v: FusionNode.from_topology(topo, v, mesh, retransmit_s=0.05) for v in (0, 1)}
    central = {oid: AngularProfile(mesh) for oid in (1, 2)}
    for v, obs in ((0, obs_a), (1, obs_b)):
        for oid, d, z, r in obs:
            nodes[v].observe(oid, d, z, r)
            central[oid].observe(d, z, r)
    net = Network(nodes, topo, np.random.default_rng(0), link=LinkModel(latency_s=0.01))
    net.run_until_quiet(60.0)
    return nodes, central


@pytest.mark.parametrize(
    ("level", "m", "drop", "max_datagram"),
    [(2, 4, 0.0, 60_000), (3, 200, 0.2, 12_000)],  # second: lossy sockets, fragmented messages
)
def test_udp_two_processes_match_in_process(level, m, drop, max_datagram):
    obs_a, obs_b = _observations(10 + level, m), _observations(20 + level, m)
    ref_nodes, central = _in_process(level, obs_a, obs_b)

    ctx = mp.get_context("spawn")
    parent_conn, child_conn = ctx.Pipe()
    node = FusionNode(0, icosphere(level), neighbours=[1], retransmit_s=0.05)
    for oid, d, z, r in obs_a:
        node.observe(oid, d, z, r)
    with UdpEndpoint(
        node, drop=drop, rng=np.random.default_rng(1), max_datagram=max_datagram
    ) as ep:
        spec = dict(
            node_id=1,
            peer_id=0,
            peer_addr=ep.address,
            level=level,
            observations=obs_b,
            drop=drop,
            seed=2,
            max_datagram=max_datagram,
            max_s=20.0,
        )
        proc = ctx.Process(target=udp_peer_main, args=(child_conn, spec), daemon=True)
        proc.start()
        try:
            assert parent_conn.poll(30.0), "peer process did not report its port"
            tag, port = parent_conn.recv()
            assert tag == "port"
            ep.set_peer(1, ("127.0.0.1", port))
            assert ep.run_until_quiet(quiet_s=1.0, max_s=20.0)
            assert parent_conn.poll(30.0), "peer process did not finish"
            tag, quiet_b, info_b, rejected_b = parent_conn.recv()
        finally:
            proc.join(10.0)
            if proc.is_alive():
                proc.terminate()
                proc.join(5.0)
    assert tag == "done" and quiet_b
    assert ep.rejected == [] and rejected_b == []
    if drop:
        assert ep.dropped > 0
    if max_datagram < 60_000:
        assert ep.sent + ep.dropped > ep.messages_sent  # messages went out in fragments
    for oid in (1, 2):
        ref_a, ref_b = ref_nodes[0].information(oid), ref_nodes[1].information(oid)
        got_a = node.information(oid)
        got_b = info_b[oid]
        for got, ref in ((got_a, ref_a), (got_b, ref_b)):
            assert rel_err(got[0], ref[0]) <= 1e-12 and rel_err(got[1], ref[1]) <= 1e-12
            assert rel_err(got[0], central[oid].data) <= 1e-9
            assert rel_err(got[1], central[oid].y) <= 1e-9


def test_udp_rejects_strangers_without_crashing():
    mesh = icosphere(1)
    a = FusionNode(0, mesh, neighbours=[1])
    b = FusionNode(1, mesh, neighbours=[0])
    c = FusionNode(2, mesh, neighbours=[0])  # not a neighbour of 0 in a's view
    with UdpEndpoint(a) as ea, UdpEndpoint(b) as eb, UdpEndpoint(c) as ec:
        ea.set_peer(1, eb.address)
        eb.set_peer(0, ea.address)
        # c forges itself as the neighbour "1"-less sender; a has not registered its address
        ec._peers[0] = ea.address  # test hook: c sends to a anyway
        c.observe(5, [[0.0, 0.0, 1.0]], [1.0], [1.0])
        ec.send_outbox()
        eb._sock.sendto(b"garbage", ea.address)
        eb._sock.sendto(b"APFG" + bytes(8) + b"junk", ea.address)
        for _ in range(50):
            ea.poll(0.02)
            if len(ea.rejected) >= 3:
                break
        assert len(ea.rejected) == 3
        assert "unregistered address" in ea.rejected[0]
        assert any(
            "shorter than a fragment header" in r or "bad fragment" in r for r in ea.rejected
        )
        assert a.object_ids == []
