"""Shared helpers of the DDF tests: random observation streams and a central reference."""

from __future__ import annotations

import numpy as np

from fusion.profile import AngularProfile


def random_directions(rng: np.random.Generator, m: int) -> np.ndarray:
    """(m, 3) uniformly random unit vectors."""
    d = rng.normal(size=(m, 3))
    return d / np.linalg.norm(d, axis=1, keepdims=True)


def random_obs(rng: np.random.Generator, m: int, n: int = 1):
    """Random (directions (m,3), z (m,) or (m,n), R (m,) or (m,n,n) SPD)."""
    d = random_directions(rng, m)
    if n == 1:
        return d, rng.normal(size=m), rng.uniform(0.05, 1.0, size=m)
    a = rng.normal(size=(m, n, n))
    r = a @ np.swapaxes(a, 1, 2) + 0.2 * np.eye(n)
    return d, rng.normal(size=(m, n)), r


def rel_err(a: np.ndarray, b: np.ndarray) -> float:
    """max |a - b| / max |b|."""
    return float(np.abs(a - b).max() / max(np.abs(b).max(), 1e-300))


class Recorder:
    """Applies observations to a node and to a central profile (per object) holding all of them."""

    def __init__(self, template: AngularProfile) -> None:
        self.template = template
        self.central: dict[int, AngularProfile] = {}

    def observe(self, node, object_id, d, z, r, method="barycentric") -> None:
        node.observe(object_id, d, z, r, method=method)
        c = self.central.setdefault(object_id, self.template.copy())
        c.observe(d, z, r, method=method)


def node_snapshot(node) -> dict:
    """Copies of every object's profile, tree state and per-link stream state of a node."""
    snap = {}
    for oid in node.object_ids:
        o = node._objects[oid]
        snap[oid] = (
            o.profile.data.copy(),
            o.profile.y.copy(),
            o.t_data.copy(),
            o.t_y.copy(),
            {
                p: (s.recv_version, s.version, s.acked, s.ack_due, s.recv_data.copy())
                for p, s in o.streams.items()
            },
        )
    return snap


def same_snapshot(s1: dict, s2: dict) -> bool:
    """True if two :func:`node_snapshot` results are equal."""
    if s1.keys() != s2.keys():
        return False
    for k in s1:
        a, b = s1[k], s2[k]
        if not all(np.array_equal(x, y) for x, y in zip(a[:4], b[:4], strict=True)):
            return False
        if a[4].keys() != b[4].keys():
            return False
        for p in a[4]:
            if a[4][p][:4] != b[4][p][:4] or not np.array_equal(a[4][p][4], b[4][p][4]):
                return False
    return True


def udp_peer_main(conn, spec: dict) -> None:
    """Child-process side of the UDP test: one node, its observations, exchange until quiet.

    ``spec``: node_id, peer_id, peer_addr, level, observations [(oid, d, z, r)], drop, seed,
    max_datagram. Sends back ("port", port) then ("done", quiet, {oid: (data, y)}, rejected).
    """
    from fusion.ddf import FusionNode
    from fusion.ddf.udp import UdpEndpoint
    from fusion.mesh import icosphere

    mesh = icosphere(spec["level"])
    node = FusionNode(spec["node_id"], mesh, neighbours=[spec["peer_id"]], retransmit_s=0.05)
    for oid, d, z, r in spec["observations"]:
        node.observe(oid, d, z, r)
    rng = np.random.default_rng(spec["seed"])
    with UdpEndpoint(node, drop=spec["drop"], rng=rng, max_datagram=spec["max_datagram"]) as ep:
        ep.set_peer(spec["peer_id"], spec["peer_addr"])
        conn.send(("port", ep.address[1]))
        quiet = ep.run_until_quiet(quiet_s=1.0, max_s=spec["max_s"])
        info = {oid: node.information(oid) for oid in node.object_ids}
        conn.send(("done", quiet, info, list(ep.rejected)))
    conn.close()
