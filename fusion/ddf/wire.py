"""Compact, versioned binary wire format of DDF messages.

Layout (version 1, little-endian, no padding)::

    offset size  field
    0      4     magic  b"APDF"
    4      1     format version (1)
    5      1     link kind: 0 = channel filter, 1 = covariance intersection
    6      2     flags (reserved, 0)
    8      4     sender node id           (uint32)
    12     4     receiver node id         (uint32)
    16     4     object id                (uint32)
    20     4     seq   version of the sender's stream carried by this message (uint32)
    24     4     base  version the sender last saw acknowledged (uint32, base <= seq)
    28     4     ack   version of the receiver's stream the sender has applied (uint32)
    32     2     n     state components per mesh node (uint16)
    34     4     N     mesh nodes (uint32)
    38     16    mesh fingerprint (first 16 bytes of the hex digest)
    54     8     model fingerprint (mesh, n and consistency prior)
    62     4     kd    number of information-matrix entries (uint32)
    66     4     ky    number of information-vector entries (uint32)
    70     4*kd  data indices, int32, strictly increasing, into the profile's fixed CSC pattern
    ..     8*kd  data values, float64
    ..     4*ky  y indices, int32, strictly increasing, into the state vector
    ..     8*ky  y values, float64
    end-4  4     CRC32 of every byte before it (uint32)

A message of ``k`` pattern entries and ``j`` vector entries is ``74 + 12 k + 12 j`` bytes: it
grows with the number of touched entries, never with the mesh size. The CRC only catches
accidents; over a link others can send on, transports given a key append a 32-byte
HMAC-SHA256 tag to every datagram and check it before :func:`decode` sees the bytes
(:mod:`fusion.ddf.auth`).

:func:`decode` checks the framing (length, magic, version, CRC, counts, sorted indices, finite
values). The receiving node then checks the addressing (receiver, sender, link kind), the mesh
and model fingerprints, the object id, index ranges, the stream fields (``ack`` not ahead of
what it sent, ``base`` not ahead of what it holds) and the content: the set of matrix entries
must be closed under transposition, with symmetric values (relative ``1e-9``) and a
non-negative diagonal.
"""

from __future__ import annotations

import struct
import zlib
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from fusion.ddf.errors import WireFormatError

MAGIC = b"APDF"
FORMAT_VERSION = 1
KIND_CHANNEL = 0
KIND_CI = 1
KIND_NAMES = {KIND_CHANNEL: "channel", KIND_CI: "ci"}

_HEADER = struct.Struct("<4sBBHIIIIIIHI16s8sII")
HEADER_SIZE = _HEADER.size
CRC_SIZE = 4
_U32 = 2**32 - 1


def message_size(kd: int, ky: int) -> int:
    """Encoded size in bytes of a message with ``kd`` matrix and ``ky`` vector entries."""
    return HEADER_SIZE + 12 * kd + 12 * ky + CRC_SIZE


@dataclass(frozen=True, eq=False)
class Message:
    """One DDF message of one link stream (one object, one direction of one link).

    The values are the sender's *cumulative* stream values on the entries touched since
    ``base`` (the last version the receiver acknowledged), so a receiver that holds any version
    ``>= base`` reaches version ``seq`` exactly by overwriting those entries.

    Attributes
    ----------
    sender, receiver, object_id : int
        Node ids and the tracked object id (uint32).
    seq, base, ack : int
        Stream version carried, version it is relative to, and the version of the reverse
        stream the sender has applied (uint32).
    kind : int
        :data:`KIND_CHANNEL` or :data:`KIND_CI`.
    n, N : int
        State components per mesh node and mesh nodes.
    mesh_fp : bytes
        16 bytes of the mesh fingerprint.
    model_fp : bytes
        8 bytes identifying mesh, n and consistency prior.
    data_idx : (kd,) int32
        Strictly increasing indices into the information matrix pattern.
    data_val : (kd,) float64
    y_idx : (ky,) int32
        Strictly increasing indices into the information vector.
    y_val : (ky,) float64
    """

    sender: int
    receiver: int
    object_id: int
    seq: int
    base: int
    ack: int
    kind: int
    n: int
    N: int
    mesh_fp: bytes
    model_fp: bytes
    data_idx: NDArray[np.int32]
    data_val: NDArray[np.float64]
    y_idx: NDArray[np.int32]
    y_val: NDArray[np.float64]

    @property
    def carries_data(self) -> bool:
        """True when the message carries a stream version (``seq > base``)."""
        return self.seq > self.base

    @property
    def nbytes(self) -> int:
        """Encoded size in bytes."""
        return message_size(len(self.data_idx), len(self.y_idx))

    def to_bytes(self) -> bytes:
        """Encode (see the module docstring for the layout)."""
        return encode(self)


def _check_u32(name: str, v: int) -> int:
    v = int(v)
    if not 0 <= v <= _U32:
        raise WireFormatError(f"message field {name}={v} is outside uint32 [0, {_U32}]")
    return v


def encode(m: Message) -> bytes:
    """Encode a :class:`Message` to bytes.

    Raises
    ------
    WireFormatError
        A field out of range or index/value arrays of unequal length.
    """
    kd, ky = len(m.data_idx), len(m.data_val)
    if kd != len(m.data_val) or len(m.y_idx) != len(m.y_val):
        raise WireFormatError(
            f"data_idx/data_val lengths {len(m.data_idx)}/{len(m.data_val)} and y_idx/y_val "
            f"lengths {len(m.y_idx)}/{len(m.y_val)} must match pairwise"
        )
    ky = len(m.y_idx)
    if m.kind not in KIND_NAMES:
        raise WireFormatError(f"message kind={m.kind} unknown; expected one of {KIND_NAMES}")
    if len(m.mesh_fp) != 16 or len(m.model_fp) != 8:
        raise WireFormatError(
            f"mesh_fp/model_fp must be 16/8 bytes, got {len(m.mesh_fp)}/{len(m.model_fp)}"
        )
    if not 0 <= m.n <= 0xFFFF:
        raise WireFormatError(f"message field n={m.n} is outside uint16")
    header = _HEADER.pack(
        MAGIC,
        FORMAT_VERSION,
        m.kind,
        0,
        _check_u32("sender", m.sender),
        _check_u32("receiver", m.receiver),
        _check_u32("object_id", m.object_id),
        _check_u32("seq", m.seq),
        _check_u32("base", m.base),
        _check_u32("ack", m.ack),
        m.n,
        _check_u32("N", m.N),
        m.mesh_fp,
        m.model_fp,
        kd,
        ky,
    )
    body = b"".join(
        (
            header,
            np.ascontiguousarray(m.data_idx, dtype="<i4").tobytes(),
            np.ascontiguousarray(m.data_val, dtype="<f8").tobytes(),
            np.ascontiguousarray(m.y_idx, dtype="<i4").tobytes(),
            np.ascontiguousarray(m.y_val, dtype="<f8").tobytes(),
        )
    )
    return body + struct.pack("<I", zlib.crc32(body))


def _strictly_increasing(a: NDArray, name: str) -> None:
    if len(a) and (a[0] < 0 or (len(a) > 1 and not bool(np.all(a[1:] > a[:-1])))):
        bad = int(np.flatnonzero(np.diff(a) <= 0)[0]) + 1 if a[0] >= 0 else 0
        raise WireFormatError(
            f"message {name} must be non-negative and strictly increasing; "
            f"entry {bad} is {int(a[bad])}"
        )


def decode(buf: bytes | bytearray | memoryview, check_entries: bool = True) -> Message:
    """Decode bytes into a :class:`Message`, checking length, magic, version, CRC and counts.

    The returned arrays are read-only views of ``buf``. With ``check_entries=False`` the
    per-entry checks (sorted indices, finite values) are left to the caller
    (:meth:`FusionNode.receive` does them in one compiled pass with its own checks).

    Raises
    ------
    WireFormatError
        Truncated or corrupt bytes, an unsupported version, unsorted indices or non-finite values.
    """
    mv = memoryview(buf).cast("B")
    size = len(mv)
    if size < HEADER_SIZE + CRC_SIZE:
        raise WireFormatError(
            f"message is {size} bytes; at least {HEADER_SIZE + CRC_SIZE} expected (truncated)"
        )
    if bytes(mv[:4]) != MAGIC:
        raise WireFormatError(f"message magic {bytes(mv[:4])!r} is not {MAGIC!r}")
    if mv[4] != FORMAT_VERSION:
        raise WireFormatError(
            f"message format version {mv[4]} is not supported (expected {FORMAT_VERSION})"
        )
    (crc,) = struct.unpack_from("<I", mv, size - CRC_SIZE)
    actual = zlib.crc32(mv[: size - CRC_SIZE])
    if crc != actual:
        raise WireFormatError(
            f"message CRC32 {crc:#010x} does not match the content ({actual:#010x}): corrupt"
        )
    (_, _, kind, flags, sender, receiver, obj, seq, base, ack, n, nn, mesh_fp, model_fp, kd, ky) = (
        _HEADER.unpack_from(mv, 0)
    )
    expected = message_size(kd, ky)
    if size != expected:
        raise WireFormatError(
            f"message is {size} bytes but its counts kd={kd}, ky={ky} need {expected}"
        )
    if kind not in KIND_NAMES:
        raise WireFormatError(f"message kind={kind} unknown; expected one of {KIND_NAMES}")
    if flags != 0:
        raise WireFormatError(f"message flags={flags:#06x} unsupported (expected 0)")
    if base > seq:
        raise WireFormatError(f"message base={base} is after its seq={seq}")
    if seq == base and (kd or ky):
        raise WireFormatError(f"message with seq == base == {seq} must not carry entries")
    o = HEADER_SIZE
    data_idx = np.frombuffer(mv, dtype="<i4", count=kd, offset=o)
    o += 4 * kd
    data_val = np.frombuffer(mv, dtype="<f8", count=kd, offset=o)
    o += 8 * kd
    y_idx = np.frombuffer(mv, dtype="<i4", count=ky, offset=o)
    o += 4 * ky
    y_val = np.frombuffer(mv, dtype="<f8", count=ky, offset=o)
    if check_entries:
        _strictly_increasing(data_idx, "data indices")
        _strictly_increasing(y_idx, "y indices")
        if not (np.isfinite(data_val).all() and np.isfinite(y_val).all()):
            raise WireFormatError("message carries non-finite (nan/inf) values")
    return Message(
        sender=sender,
        receiver=receiver,
        object_id=obj,
        seq=seq,
        base=base,
        ack=ack,
        kind=kind,
        n=n,
        N=nn,
        mesh_fp=mesh_fp,
        model_fp=model_fp,
        data_idx=data_idx,
        data_val=data_val,
        y_idx=y_idx,
        y_val=y_val,
    )
