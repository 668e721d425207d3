"""DDF under forged traffic (issue 15, section 4): bounded objects, sequence window, bounded
fragment reassembly, HMAC-SHA256 authentication, and a seeded forged-traffic fuzz."""

from __future__ import annotations

import dataclasses
import socket
import struct
import time

import numpy as np
import pytest

from fusion.ddf import (
    AuthenticationError,
    Authenticator,
    CapacityError,
    FusionNode,
    KeyFileError,
    LinkModel,
    Network,
    OutOfWindowError,
    Topology,
    load_key,
)
from fusion.ddf.channel import SEQ_WINDOW
from fusion.ddf.node import DEFAULT_MAX_OBJECTS
from fusion.ddf.udp import FRAG_MAGIC, UdpEndpoint
from fusion.ddf.wire import Message, encode
from fusion.errors import FusionError
from fusion.mesh import ring
from fusion.profile import AngularProfile
from tests.fusion.ddf_helpers import node_snapshot, random_obs, same_snapshot

KEY = bytes(range(32))
_FRAG = struct.Struct("<4sIHH")


def _pair(mesh, **kw):
    return FusionNode(0, mesh, neighbours=[1], **kw), FusionNode(1, mesh, neighbours=[0], **kw)


def _observed_pair(mesh, oid, seed, m, **kw):
    """Two linked nodes with ``m`` random observations each of ``oid``, and the central profile."""
    a, b = _pair(mesh, **kw)
    central = AngularProfile(mesh)
    rng = np.random.default_rng(seed)
    for node in (a, b):
        d, z, r = random_obs(rng, m)
        node.observe(oid, d, z, r)
        central.observe(d, z, r)
    return a, b, central, rng


def _exchange(a, b, rounds=30):
    for _ in range(rounds):
        for src, dst in ((a, b), (b, a)):
            for m in src.outbox():
                dst.receive(m.to_bytes())
        if not (a.has_pending() or b.has_pending()):
            return


def _genuine(mesh) -> Message:
    """A real message from node 1 to node 0 (template of forgeries with valid fingerprints)."""
    b = FusionNode(1, mesh, neighbours=[0])
    b.observe_nodes(9, [0, 1], [1.0, 2.0], 0.5)
    return b.outbox()[0]


# ------------------------------------------------------------------ bounded object set
def test_default_object_set_is_bounded_and_refusals_counted():
    mesh = ring(8)
    a = FusionNode(0, mesh, neighbours=[1])  # no whitelist: the library default
    g = _genuine(mesh)
    n_forged = 3000
    refused = 0
    for oid in range(1000, 1000 + n_forged):
        try:
            a.receive(encode(dataclasses.replace(g, object_id=oid)))
        except CapacityError:
            refused += 1
    assert len(a.object_ids) == DEFAULT_MAX_OBJECTS
    assert refused == n_forged - DEFAULT_MAX_OBJECTS == a.refusals["CapacityError"]
    with pytest.raises(CapacityError, match="max_objects=256"):
        a.observe_nodes(5, [0], [1.0], 1.0)
    a.observe_nodes(1000, [0], [1.0], 1.0)  # known objects still work
    small = FusionNode(0, mesh, neighbours=[1], max_objects=2)
    small.observe_nodes(1, [0], [1.0], 1.0)
    small.observe_nodes(2, [0], [1.0], 1.0)
    with pytest.raises(CapacityError):
        small.observe_nodes(3, [0], [1.0], 1.0)
    assert small.object_ids == [1, 2]
    # on a large mesh the memory bound is the tighter one
    from fusion.mesh import icosphere

    big = FusionNode(0, icosphere(4), neighbours=[1], max_object_bytes=4 << 20)
    per_object = 8 * 3 * (big.nnz + big.size)
    assert big.object_capacity == (4 << 20) // per_object < DEFAULT_MAX_OBJECTS
    for oid in range(big.object_capacity):
        big.observe_nodes(oid, [0], [1.0], 1.0)
    with pytest.raises(CapacityError, match="max_object_bytes=4194304"):
        big.observe_nodes(10_000, [0], [1.0], 1.0)


# ------------------------------------------------------------------ sequence window
def test_seq_2_pow_32_minus_1_is_dropped_and_the_nodes_converge():
    mesh = ring(16)
    a, b, central, rng = _observed_pair(mesh, 3, seed=5, m=6)
    _exchange(a, b)
    forged = dataclasses.replace(
        b.outbox()[0] if b.has_pending() else _genuine(mesh), object_id=3, seq=2**32 - 1,
        base=0, ack=0, data_idx=np.array([0], dtype=np.int32), data_val=np.array([1e6]),
        y_idx=np.array([0], dtype=np.int32), y_val=np.array([1e6]),
    )
    before = node_snapshot(a)
    with pytest.raises(OutOfWindowError, match="4294967295"):
        a.receive(encode(forged))
    assert same_snapshot(before, node_snapshot(a)) and a.refusals["OutOfWindowError"] == 1
    for _ in range(20):  # 20 more rounds of genuine traffic: no errors, same answer
        d, z, r = random_obs(rng, 2)
        b.observe(3, d, z, r)
        central.observe(d, z, r)
        _exchange(a, b)
    for node in (a, b):
        np.testing.assert_allclose(node.profile(3).data, central.data, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(node.profile(3).y, central.y, rtol=1e-12, atol=1e-12)
    assert sum(a.refusals.values()) == 1 and sum(b.refusals.values()) == 0


def test_a_silent_peer_holds_the_sender_within_the_window():
    mesh = ring(8)
    a, b = _pair(mesh)
    central = AngularProfile(mesh)
    last = None
    for k in range(SEQ_WINDOW + 50):  # b never answers: no ack reaches a
        a.observe_nodes(1, [k % 8], [float(k)], 1.0)
        central.observe_nodes([k % 8], [float(k)], 1.0)
        last = a.outbox()[-1]
    assert a._objects[1].streams[1].version == SEQ_WINDOW  # no version beyond the window
    b.receive(last.to_bytes())  # the latest one reaches b: acked, the rest follows
    _exchange(a, b)
    np.testing.assert_allclose(b.profile(1).data, central.data, rtol=1e-12)
    np.testing.assert_allclose(b.profile(1).y, central.y, rtol=1e-12)


# ------------------------------------------------------------------ UDP fragments
def test_udp_fragment_reassembly_is_capped_and_expires():
    mesh = ring(8)
    node = FusionNode(0, mesh, neighbours=[1])
    attacker = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    attacker.bind(("127.0.0.1", 0))
    cap = 256 * 1024
    with UdpEndpoint(node, max_datagram=1400, max_reassembly_bytes=cap,
                     fragment_timeout_s=0.5) as ep:
        ep.set_peer(1, attacker.getsockname())
        body = bytes(1400 - _FRAG.size)
        for mid in range(1500):  # 1500 messages that never complete (2 MB of fragments)
            attacker.sendto(_FRAG.pack(FRAG_MAGIC, mid, 0, 3) + body, ep.address)
            if mid % 50 == 49:
                ep.poll(0.01)
        while ep.poll(0.05):
            pass
        assert ep.reassembly_bytes <= cap
        assert ep.fragments_evicted > 1000
        # a message declaring more than the cap in fragments is refused outright
        attacker.sendto(_FRAG.pack(FRAG_MAGIC, 99_999, 0, 60_000) + body, ep.address)
        ep.poll(0.2)
        assert "reassembly holds at most" in ep.rejected[-1]
        held = ep.reassembly_bytes
        assert held > 0
        time.sleep(0.6)
        attacker.sendto(_FRAG.pack(FRAG_MAGIC, 123_456, 0, 2) + body, ep.address)
        ep.poll(0.2)
        assert ep.fragments_expired > 0 and ep.reassembly_bytes == len(body)
    with UdpEndpoint(node, max_datagram=1400, max_reassembly_bytes=48 * 1024) as ep:
        ep.set_peer(1, attacker.getsockname())
        # declares 30 x 1386 bytes (fits), but its last fragment is 60 kB: over the limit
        attacker.sendto(_FRAG.pack(FRAG_MAGIC, 5, 0, 30) + body, ep.address)
        attacker.sendto(_FRAG.pack(FRAG_MAGIC, 5, 29, 30) + bytes(60_000), ep.address)
        time.sleep(0.05)
        while ep.poll(0.05):
            pass
        assert ep.reassembly_bytes == 0 and "grew past" in ep.rejected[-1]
    attacker.close()
    assert node.object_ids == []


# ------------------------------------------------------------------ keys and HMAC
def test_load_key_reads_hex_and_refuses_bad_files(tmp_path):
    good = tmp_path / "ddf.key"
    good.write_text(KEY.hex() + "\n")
    assert load_key(good) == KEY
    cases = {
        "absent.key": (None, "cannot read DDF key file"),
        "short.key": ("abcd", "at least 32 bytes"),
        "nothex.key": ("zz" * 40, "hexadecimal text"),
        "big.key": ("00" * 5000, "at most 4096 bytes"),
    }
    for name, (text, msg) in cases.items():
        p = tmp_path / name
        if text is not None:
            p.write_text(text)
        with pytest.raises(KeyFileError, match=msg) as info:
            load_key(p)
        assert name in str(info.value)
    with pytest.raises(KeyFileError, match="not a regular file"):
        load_key(tmp_path)
    with pytest.raises(KeyFileError, match="at least 32 bytes"):
        Authenticator(b"short")


def test_authenticator_refuses_wrong_key_and_tampering():
    auth, other = Authenticator(KEY), Authenticator(bytes(32))
    sealed = auth.seal(b"hello datagram")
    assert bytes(auth.open(sealed)) == b"hello datagram"
    for bad in (other.seal(b"hello datagram"), sealed[:-1] + bytes([sealed[-1] ^ 1]),
                bytes([sealed[0] ^ 1]) + sealed[1:], sealed[:10], b"hello datagram"):
        with pytest.raises(AuthenticationError):
            auth.open(bad)


def test_udp_with_a_key_converges_and_refuses_keyless_datagrams():
    mesh = ring(12)
    a, b, central, _ = _observed_pair(mesh, 2, seed=8, m=5, retransmit_s=0.02)
    with UdpEndpoint(a, key=KEY) as ea, UdpEndpoint(b, key=KEY) as eb:
        ea.set_peer(1, eb.address)
        eb.set_peer(0, ea.address)
        t0 = time.monotonic()
        while time.monotonic() - t0 < 10 and (a.has_pending() or b.has_pending()
                                              or time.monotonic() - t0 < 0.3):
            for ep in (ea, eb):
                ep.send_outbox()
                ep.poll(0.005)
        # forged traffic at b from a's address: plain messages with a valid CRC, no tag
        g = _genuine(mesh)
        raw_sock = ea._sock  # the forger shares a's address (spoofed source)
        for k in range(50):
            forged = encode(dataclasses.replace(g, sender=0, receiver=1, object_id=100 + k))
            raw_sock.sendto(_FRAG.pack(FRAG_MAGIC, k, 0, 1) + forged, eb.address)
        # and a datagram sealed with the wrong key
        other = FusionNode(0, mesh, neighbours=[1])
        other.observe_nodes(7, [0], [1.0], 1.0)
        for m in other.outbox():
            raw_sock.sendto(Authenticator(bytes(32)).seal(
                _FRAG.pack(FRAG_MAGIC, 999, 0, 1) + m.to_bytes()), eb.address)
        time.sleep(0.1)
        while eb.poll(0.05):
            pass
        assert eb.auth_refused == 51
        assert b.object_ids == [2]  # nothing forged got in
    for node in (a, b):
        np.testing.assert_allclose(node.profile(2).data, central.data, rtol=1e-12, atol=1e-12)


# ------------------------------------------------------------------ forged-traffic fuzz
def _forge(rng: np.random.Generator, g: Message, nnz: int, size: int) -> Message:
    """A message with a valid CRC and fields drawn around and beyond the valid ranges."""

    def pick(valid, *bad):
        return valid if rng.random() < 0.7 else bad[int(rng.integers(len(bad)))]

    u32 = lambda: int(rng.integers(0, 2**32))  # noqa: E731
    seq = int(pick(int(rng.integers(1, 8)), 2**32 - 1, u32(), 0, SEQ_WINDOW + 3))
    base = int(min(seq, pick(0, int(rng.integers(0, seq + 1)), seq)))
    kd = int(rng.integers(0, 6)) if seq > base else 0
    ky = int(rng.integers(0, 4)) if seq > base else 0
    di = np.sort(rng.choice(pick(nnz, nnz + 5, 2**31 - 1), size=kd, replace=False)).astype(
        np.int32) if kd else np.empty(0, np.int32)
    yi = np.sort(rng.choice(pick(size, size + 5), size=ky, replace=False)).astype(
        np.int32) if ky else np.empty(0, np.int32)
    if rng.random() < 0.1 and kd > 1:
        di = di[::-1].copy()
    dv = rng.normal(size=kd) * pick(1.0, 1e300, -5.0)
    yv = rng.normal(size=ky)
    if rng.random() < 0.05 and kd:
        dv[0] = np.nan
    return dataclasses.replace(
        g, sender=int(pick(1, 0, 2, u32())), receiver=int(pick(0, 1, u32())),
        object_id=int(pick(int(rng.integers(0, 400)), u32())), seq=seq, base=base,
        ack=int(pick(0, 1, u32())), kind=int(pick(0, 1)), n=int(pick(1, 2)),
        N=int(pick(g.N, g.N + 1)), mesh_fp=pick(g.mesh_fp, bytes(16)),
        model_fp=pick(g.model_fp, bytes(8)), data_idx=di, data_val=dv, y_idx=yi, y_val=yv,
    )


def test_fuzz_forged_messages_without_a_key():
    rng = np.random.default_rng(15)
    mesh = ring(8)
    a = FusionNode(0, mesh, neighbours=[1])
    g = _genuine(mesh)
    counts = {"cases": 0, "refused": 0, "accepted": 0, "traceback": 0, "changed_on_refusal": 0}
    for _ in range(1500):
        m = _forge(rng, g, a.nnz, a.size)
        try:
            raw = encode(m)
        except FusionError:
            continue
        if rng.random() < 0.2:  # random byte damage on top (CRC then fails, or the framing)
            b = bytearray(raw)
            b[int(rng.integers(0, len(b)))] ^= 0xFF
            raw = bytes(b)
        counts["cases"] += 1
        before = node_snapshot(a)
        try:
            a.receive(raw)
            counts["accepted"] += 1
        except FusionError:
            counts["refused"] += 1
            counts["changed_on_refusal"] += not same_snapshot(before, node_snapshot(a))
        except Exception:  # what the fuzz counts
            counts["traceback"] += 1
        for obj in a._objects.values():  # what got in keeps the invariants (strict mode too)
            assert np.isfinite(obj.profile.data).all()
    print(counts)
    assert counts["cases"] >= 1000
    assert counts["traceback"] == 0 and counts["changed_on_refusal"] == 0
    assert len(a.object_ids) <= DEFAULT_MAX_OBJECTS
    assert sum(a.refusals.values()) == counts["refused"]


def test_fuzz_forged_datagrams_with_a_key_change_nothing():
    """1200 forged datagrams on an authenticated network: all refused before decoding, and the
    nodes end exactly where the same run without them ends."""

    def run(inject: bool):
        rng = np.random.default_rng(21)
        mesh = ring(16)
        topo = Topology.chain(3)
        nodes = {v: FusionNode.from_topology(topo, v, mesh, retransmit_s=0.05) for v in range(3)}
        for v in range(3):
            d, z, r = random_obs(rng, 4)
            nodes[v].observe(1, d, z, r)
        net = Network(nodes, topo, np.random.default_rng(0), link=LinkModel(latency_s=0.01),
                      key=KEY)
        sent: list[tuple[int, int, bytes]] = []
        transmit = net._transmit

        def record(data, s, d):
            sent.append((s, d, data))
            transmit(data, s, d)

        net._transmit = record  # type: ignore[method-assign]
        net.run(0.2)
        if inject:
            frng = np.random.default_rng(99)
            g = _genuine(mesh)
            for k in range(1200):
                t = net.now + 0.001 * (k % 100)
                s, d = ((0, 1), (1, 0), (1, 2), (2, 1))[k % 4]
                kind = k % 4
                if kind == 0:  # plain forged message, valid CRC, no tag
                    data = encode(dataclasses.replace(_forge(frng, g, 96, 16), sender=s,
                                                      receiver=d))
                elif kind == 1:  # sealed under another key
                    data = Authenticator(bytes(32)).seal(encode(dataclasses.replace(
                        g, sender=s, receiver=d, object_id=1, seq=2**32 - 1)))
                elif kind == 2:  # a captured genuine datagram with one bit flipped
                    _, _, cap = sent[int(frng.integers(len(sent)))]
                    b = bytearray(cap)
                    b[int(frng.integers(len(b)))] ^= 1 << int(frng.integers(8))
                    data = bytes(b)
                else:  # random bytes
                    data = frng.integers(0, 256, size=int(frng.integers(0, 300)),
                                         dtype=np.uint8).tobytes()
                net.inject(t, s, d, data)
        net.run_until_quiet(60.0)
        return nodes, net.stats

    ref, _ = run(False)
    nodes, stats = run(True)
    assert stats.injected == 1200 and stats.auth_refused == 1200 and stats.refused == 0
    for v in range(3):
        assert sum(nodes[v].refusals.values()) == 0
        np.testing.assert_array_equal(nodes[v].information(1)[0], ref[v].information(1)[0])
        np.testing.assert_array_equal(nodes[v].information(1)[1], ref[v].information(1)[1])
