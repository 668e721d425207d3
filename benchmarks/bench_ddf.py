"""Benchmark of the decentralised fusion layer (fusion.ddf).

Figures:

- ``msg_bytes``: bytes of one channel-filter message carrying 10 random barycentric observations
  (<= 30 touched nodes), keyed by mesh size N (icosphere levels 3, 4, 5: N = 642, 2562, 10242).
- ``bytes_vs_touched``: at N = 2562, message bytes against the number of touched mesh nodes.
- ``msgs_per_s``: messages received per second (decode + checks + channel update + profile
  update, from bytes) at N = 2562 with <= 50 touched nodes per message, by a node with two
  links (so each message is also queued for relay); best of 3 passes over the same messages.
  ``encode_per_s``: the sender side (outbox + encode).
- ``converge_s``: simulated seconds until every node of a 3-node chain holds the centralised
  information (1e-9 relative) after one burst of observations at t = 0, with 100 ms latency
  and 30 % loss per link direction (median over seeds; ``converge_s_all`` lists them);
  ``quiet_s``: until the network is quiet (all acknowledged).

Usage: ``python benchmarks/bench_ddf.py [--json] [--quick]``. With ``--json`` the last line
printed is one JSON object.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from fusion.ddf import FusionNode, LinkModel, Network, Topology
from fusion.mesh import icosphere
from fusion.profile import AngularProfile


def _dirs(rng: np.random.Generator, m: int) -> np.ndarray:
    d = rng.normal(size=(m, 3))
    return d / np.linalg.norm(d, axis=1, keepdims=True)


def _one_message(mesh, d, rng) -> tuple[int, int]:
    a = FusionNode(0, mesh, neighbours=[1])
    a.observe(0, d, rng.normal(size=len(d)), np.full(len(d), 0.1))
    (m,) = a.outbox()
    return len(m.to_bytes()), len(m.y_idx)


def bench_bytes(levels, rng) -> tuple[dict, dict]:
    d = _dirs(rng, 10)
    by_n = {}
    meshes = {}
    for lv in levels:
        mesh = icosphere(lv)
        meshes[lv] = mesh
        nbytes, touched = _one_message(mesh, d, rng)
        by_n[str(mesh.N)] = {"bytes": nbytes, "touched_nodes": touched}
    mesh = meshes.get(4) or icosphere(4)
    vs = {}
    for m in (1, 5, 20, 50, 200, 1000, 5000):
        nbytes, touched = _one_message(mesh, _dirs(rng, m), rng)
        vs[str(touched)] = nbytes
    return by_n, vs


def bench_rate(rng, n_msgs: int) -> dict:
    mesh = icosphere(4)  # N = 2562
    a = FusionNode(0, mesh, neighbours=[1])
    b0 = FusionNode(1, mesh, neighbours=[0, 2])
    raw: list[bytes] = []
    touched = []
    t_enc = 0.0
    for _ in range(n_msgs):
        m_obs = int(rng.integers(1, 17))  # <= 16 triangles -> <= 48 touched nodes
        a.observe(0, _dirs(rng, m_obs), rng.normal(size=m_obs), rng.uniform(0.05, 1, m_obs))
        t0 = time.perf_counter()
        msgs = a.outbox()
        bs = [m.to_bytes() for m in msgs]
        t_enc += time.perf_counter() - t0
        (m,) = [mm for mm in msgs if mm.receiver == 1]
        touched.append(len(m.y_idx))
        raw.extend(bs)
        b0.receive(bs[0])
        for back in b0.outbox():  # acks back to a, so the next message is relative to this one
            if back.receiver == 0:
                a.receive(back.to_bytes())
    dt = np.inf
    for _ in range(3):  # best of 3 passes (the machine may be shared)
        b = FusionNode(1, mesh, neighbours=[0, 2])
        t0 = time.perf_counter()
        for r in raw:
            b.receive(r)
        dt = min(dt, time.perf_counter() - t0)
    ref = b0.information(0)
    got = b.information(0)
    assert np.array_equal(ref[0], got[0]) and np.array_equal(ref[1], got[1])
    return {
        "msgs_per_s": len(raw) / dt,
        "encode_per_s": len(raw) / t_enc,
        "rate_touched_max": int(max(touched)),
        "rate_touched_mean": float(np.mean(touched)),
        "rate_msg_bytes_mean": float(np.mean([len(r) for r in raw])),
        "rate_n_msgs": len(raw),
    }


def bench_converge(seeds, level: int = 3, m: int = 20) -> dict:
    conv, quiet = [], []
    mesh = icosphere(level)
    link = LinkModel(latency_s=0.1, loss=0.3)
    for seed in seeds:
        rng = np.random.default_rng(seed)
        topo = Topology.chain(3)
        nodes = {v: FusionNode.from_topology(topo, v, mesh, retransmit_s=0.25) for v in topo.nodes}
        central = AngularProfile(mesh)
        for v in topo.nodes:
            d = _dirs(rng, m)
            z, r = rng.normal(size=m), rng.uniform(0.05, 1, m)
            nodes[v].observe(0, d, z, r)
            central.observe(d, z, r)
        net = Network(nodes, topo, rng, link=link, tick_s=0.01)
        scale = np.abs(central.data).max()
        t_conv = None
        while t_conv is None:
            net.run(net.now + 0.01)
            if all(
                0 in nd.object_ids
                and np.abs(nd.information(0)[0] - central.data).max() <= 1e-9 * scale
                and np.abs(nd.information(0)[1] - central.y).max() <= 1e-9 * np.abs(central.y).max()
                for nd in nodes.values()
            ):
                t_conv = net.now
            if net.now > 120:
                raise RuntimeError(f"seed {seed}: no convergence in 120 s")
        conv.append(t_conv)
        quiet.append(net.run_until_quiet(240.0))
    return {
        "converge_s": float(np.median(conv)),
        "converge_s_mean": float(np.mean(conv)),
        "converge_s_max": float(np.max(conv)),
        "converge_s_all": [round(c, 3) for c in conv],
        "quiet_s": float(np.median(quiet)),
        "converge_setup": "3-node chain, latency 100 ms, loss 0.3 per direction, "
        f"retransmit 0.25 s, tick 10 ms, N={mesh.N}, {m} observations per node at t=0",
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--json", action="store_true", help="print one JSON object last")
    ap.add_argument("--quick", action="store_true", help="smaller runs")
    args = ap.parse_args()
    rng = np.random.default_rng(0)
    res: dict = {}
    t0 = time.perf_counter()
    by_n, vs = bench_bytes((3, 4) if args.quick else (3, 4, 5), rng)
    res["msg_bytes"] = {k: v["bytes"] for k, v in by_n.items()}
    res["msg_touched_nodes"] = {k: v["touched_nodes"] for k, v in by_n.items()}
    res["bytes_vs_touched"] = vs
    res.update(bench_rate(rng, 500 if args.quick else 4000))
    res.update(bench_converge(range(5 if args.quick else 21)))
    res["bench_wall_s"] = time.perf_counter() - t0
    if not args.json:
        for k, v in res.items():
            print(f"{k:>22}: {v}")
    else:
        print(json.dumps(res))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
