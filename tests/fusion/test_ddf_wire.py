"""Wire format: exact round trip, size law, and rejection of bad bytes with state untouched."""

from __future__ import annotations

import struct
import zlib

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fusion.ddf import (
    FusionNode,
    MeshMismatchError,
    Message,
    UnknownObjectError,
    UnknownSenderError,
    WireFormatError,
    decode,
    encode,
    message_size,
)
from fusion.ddf.wire import HEADER_SIZE
from fusion.errors import FusionError
from fusion.mesh import icosphere, ring
from tests.fusion.ddf_helpers import node_snapshot, random_obs, same_snapshot

MESH = icosphere(1)


def _pair(mesh=MESH, **kw):
    a = FusionNode(1, mesh, neighbours=[2], **kw)
    b = FusionNode(2, mesh, neighbours=[1], objects=[4, 9], **kw)
    return a, b


def _first_message(a: FusionNode, oid=4, seed=0) -> bytes:
    d, z, r = random_obs(np.random.default_rng(seed), 3)
    a.observe(oid, d, z, r)
    (m,) = [m for m in a.outbox() if m.object_id == oid]
    return m.to_bytes()


def test_round_trip_exact():
    rng = np.random.default_rng(1)
    kd, ky = 37, 11
    m = Message(
        sender=3,
        receiver=2**32 - 1,
        object_id=123456,
        seq=9,
        base=4,
        ack=7,
        kind=1,
        n=2,
        N=642,
        mesh_fp=bytes(range(16)),
        model_fp=b"abcdefgh",
        data_idx=np.sort(rng.choice(10_000, kd, replace=False)).astype(np.int32),
        data_val=rng.normal(size=kd) * 10.0 ** rng.integers(-300, 300, kd),
        y_idx=np.sort(rng.choice(500, ky, replace=False)).astype(np.int32),
        y_val=rng.normal(size=ky),
    )
    b = encode(m)
    assert len(b) == message_size(kd, ky) == HEADER_SIZE + 12 * (kd + ky) + 4
    m2 = decode(b)
    for f in ("sender", "receiver", "object_id", "seq", "base", "ack", "kind", "n", "N"):
        assert getattr(m2, f) == getattr(m, f)
    assert m2.mesh_fp == m.mesh_fp and m2.model_fp == m.model_fp
    for f in ("data_idx", "data_val", "y_idx", "y_val"):
        assert np.array_equal(getattr(m2, f), getattr(m, f))  # bit-exact
    assert encode(m2) == b


def test_message_size_independent_of_mesh_size():
    sizes = []
    for level in (1, 3):
        mesh = icosphere(level)
        a, _ = _pair(mesh)
        # the same single observation direction on both meshes
        a.observe(4, [[0.3, 0.5, np.sqrt(1 - 0.34)]], [1.0], [0.1])
        (m,) = a.outbox()
        sizes.append(len(m.to_bytes()))
        # a barycentric observation touches 3 nodes: 3 diagonal + 6 off-diagonal entries, 3 y
        assert len(m.data_idx) == 9 and len(m.y_idx) == 3
    assert sizes[0] == sizes[1] == message_size(9, 3)


def test_valid_message_applies_then_duplicate_is_ignored():
    a, b = _pair()
    raw = _first_message(a)
    assert b.receive(raw) is True
    snap = node_snapshot(b)
    assert b.receive(raw) is False  # duplicate: stale, no change to the information
    after = node_snapshot(b)
    assert np.array_equal(snap[4][0], after[4][0]) and np.array_equal(snap[4][1], after[4][1])


@settings(max_examples=150, deadline=None)
@given(cut=st.integers(0, 10_000), pos=st.integers(0, 10_000), flip=st.integers(1, 255))
def test_fuzz_truncated_or_corrupted_bytes_rejected_state_untouched(cut, pos, flip):
    a, b = _pair()
    b.receive(_first_message(a, oid=9, seed=5))  # b holds some state already
    raw = _first_message(a, oid=4, seed=6)
    before = node_snapshot(b)
    truncated = raw[: cut % len(raw)]
    corrupt = bytearray(raw)
    corrupt[pos % len(raw)] ^= flip
    for bad in (truncated, bytes(corrupt)):
        with pytest.raises(WireFormatError):
            b.receive(bad)
        assert same_snapshot(before, node_snapshot(b))


def _recrc(buf: bytearray) -> bytes:
    body = bytes(buf[:-4])
    return body + struct.pack("<I", zlib.crc32(body))


def _patched(raw: bytes, offset: int, fmt: str, value) -> bytes:
    buf = bytearray(raw)
    struct.pack_into(fmt, buf, offset, value)
    return _recrc(buf)


@pytest.mark.parametrize(
    ("offset", "fmt", "value", "exc", "match"),
    [
        (0, "<4s", b"XXXX", WireFormatError, "magic"),
        (4, "<B", 2, WireFormatError, "version 2"),
        (5, "<B", 7, WireFormatError, "kind=7"),
        (5, "<B", 1, UnknownSenderError, "link kind 'ci'"),
        (8, "<I", 77, UnknownSenderError, "unknown sender 77"),
        (12, "<I", 5, UnknownSenderError, "addressed to node 5"),
        (16, "<I", 5, UnknownObjectError, "object id 5"),
        (24, "<I", 99, WireFormatError, "base=99"),
        (28, "<I", 3, WireFormatError, "acknowledges version 3"),
        (32, "<H", 2, MeshMismatchError, "n=2"),
        (34, "<I", 43, MeshMismatchError, "N=43"),
        (38, "<16s", b"0123456789abcdef", MeshMismatchError, "fingerprint"),
        (54, "<8s", b"01234567", MeshMismatchError, "consistency model"),
        (62, "<I", 1, WireFormatError, "counts"),
        (-1, "<i", 10**6, WireFormatError, "outside the pattern"),
        (HEADER_SIZE, "<i", -1, WireFormatError, "non-negative"),
        (HEADER_SIZE + 4, "<i", 0, WireFormatError, "strictly increasing"),
    ],
)
def test_crafted_valid_crc_messages_rejected(offset, fmt, value, exc, match):
    a, b = _pair()
    raw = _first_message(a)
    if offset == -1:  # the last data index
        offset = HEADER_SIZE + 4 * (struct.unpack_from("<I", raw, 62)[0] - 1)
    before = node_snapshot(b)
    with pytest.raises(exc, match=match):
        b.receive(_patched(raw, offset, fmt, value))
    assert same_snapshot(before, node_snapshot(b))
    assert issubclass(exc, FusionError)


def test_non_finite_values_rejected():
    a, b = _pair()
    raw = _first_message(a)
    kd = struct.unpack_from("<I", raw, 62)[0]
    bad = _patched(raw, HEADER_SIZE + 4 * kd, "<d", float("nan"))
    with pytest.raises(WireFormatError, match="non-finite"):
        b.receive(bad)
    assert b.object_ids == []


def test_mesh_mismatch_between_nodes():
    a = FusionNode(1, ring(12), neighbours=[2])
    b = FusionNode(2, ring(13), neighbours=[1])
    a.observe(0, [[1.0, 0.0, 0.0]], [1.0], [1.0])
    (m,) = a.outbox()
    with pytest.raises(MeshMismatchError, match="N=12"):
        b.receive(m.to_bytes())
    c = FusionNode(2, ring(12), neighbours=[1], rc=2.0)
    with pytest.raises(MeshMismatchError, match="consistency model"):
        c.receive(m)
    assert b.object_ids == [] and c.object_ids == []


def test_encode_rejects_out_of_range_fields():
    m = Message(
        1,
        2,
        3,
        1,
        0,
        0,
        0,
        1,
        12,
        bytes(16),
        bytes(8),
        np.zeros(1, np.int32),
        np.zeros(2),
        np.zeros(0, np.int32),
        np.zeros(0),
    )
    with pytest.raises(WireFormatError, match="lengths"):
        encode(m)
    m = Message(
        1,
        2,
        2**32,
        1,
        0,
        0,
        0,
        1,
        12,
        bytes(16),
        bytes(8),
        np.zeros(0, np.int32),
        np.zeros(0),
        np.zeros(0, np.int32),
        np.zeros(0),
    )
    with pytest.raises(WireFormatError, match="object_id=4294967296"):
        encode(m)


def _with_values(raw: bytes, fn) -> bytes:
    m = decode(raw)
    vals = np.array(m.data_val, copy=True)
    fn(m, vals)
    return encode(
        Message(
            m.sender,
            m.receiver,
            m.object_id,
            m.seq,
            m.base,
            m.ack,
            m.kind,
            m.n,
            m.N,
            m.mesh_fp,
            m.model_fp,
            m.data_idx,
            vals,
            m.y_idx,
            m.y_val,
        )
    )


def test_asymmetric_or_negative_information_rejected():
    a, b = _pair()
    raw = _first_message(a)
    tpl = a._template
    rows = tpl.indices
    cols = np.repeat(np.arange(tpl.size), np.diff(tpl.indptr))

    def skew(m, v):
        k = int(np.flatnonzero(rows[m.data_idx] != cols[m.data_idx])[0])
        v[k] += 0.5

    def negdiag(m, v):
        k = int(np.flatnonzero(rows[m.data_idx] == cols[m.data_idx])[0])
        v[k] = -1.0

    before = node_snapshot(b)
    with pytest.raises(WireFormatError, match="not symmetric at pattern entry"):
        b.receive(_with_values(raw, skew))
    with pytest.raises(WireFormatError, match="negative diagonal"):
        b.receive(_with_values(raw, negdiag))
    m = decode(raw)
    keep = np.ones(len(m.data_idx), bool)
    keep[int(np.flatnonzero(rows[m.data_idx] != cols[m.data_idx])[0])] = False
    lopsided = Message(
        m.sender,
        m.receiver,
        m.object_id,
        m.seq,
        m.base,
        m.ack,
        m.kind,
        m.n,
        m.N,
        m.mesh_fp,
        m.model_fp,
        m.data_idx[keep],
        m.data_val[keep],
        m.y_idx,
        m.y_val,
    )
    with pytest.raises(WireFormatError, match="without its transposed entry"):
        b.receive(lopsided.to_bytes())
    assert same_snapshot(before, node_snapshot(b))
    assert b.receive(raw) is True  # the genuine message still applies


@settings(max_examples=100, deadline=None)
@given(junk=st.binary(min_size=0, max_size=300), keep_header=st.booleans())
def test_fuzz_random_bytes_rejected(junk, keep_header):
    a, b = _pair()
    raw = _first_message(a)
    data = (raw[:8] + junk) if keep_header else junk
    before = node_snapshot(b)
    with pytest.raises(WireFormatError):
        b.receive(data)
    with pytest.raises(WireFormatError):
        decode(data)
    assert same_snapshot(before, node_snapshot(b))


def test_in_process_message_arrays_checked():
    a, b = _pair()
    m = decode(_first_message(a))
    import dataclasses

    bad = dataclasses.replace(m, data_val=m.data_val[:-1])
    with pytest.raises(WireFormatError, match="match pairwise"):
        b.receive(bad)
    bad = dataclasses.replace(m, y_idx=m.y_idx.astype(np.int64) + 2**33)
    with pytest.raises(WireFormatError, match="int32"):
        b.receive(bad)
    assert b.object_ids == []
    assert b.receive(dataclasses.replace(m, data_idx=m.data_idx.astype(np.int64))) is True
