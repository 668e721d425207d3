"""UDP transport for :class:`~fusion.ddf.node.FusionNode` messages (plain sockets).

Each node owns one :class:`UdpEndpoint`: a non-blocking UDP socket, the address of every
neighbour, and a loop that sends the node's outbox and applies what arrives. Messages are the
bytes of :mod:`fusion.ddf.wire`; one larger than ``max_datagram`` is split into fragments::

    offset size  field
    0      4     magic b"APFG"
    4      4     message id (uint32, per sender)
    8      2     fragment index (uint16)
    10     2     fragment count (uint16)
    12     ...   bytes of the message

With a ``key`` every datagram (fragment header and bytes) is followed by its 32-byte
HMAC-SHA256 tag (:mod:`fusion.ddf.auth`); a datagram whose tag does not match is refused before
its header is read, and counted in :attr:`UdpEndpoint.auth_refused`.

A message with a lost fragment is simply lost (the channel filter's next message recovers it).
Reassembly is bounded: incomplete messages are dropped after ``fragment_timeout_s``, and the
bytes held for them never exceed ``max_reassembly_bytes`` (the oldest go first; a message that
declares more fragments than fit is refused outright). Datagrams from an address that is not a
registered neighbour, malformed fragments and messages the node rejects are counted in
:attr:`UdpEndpoint.rejected` and otherwise ignored: a network endpoint must not crash on bad
input. Loops are bounded by a wall-clock limit.
"""

from __future__ import annotations

import itertools
import select
import socket
import struct
import time
from collections import OrderedDict
from collections.abc import Mapping

import numpy as np

from fusion.ddf.auth import TAG_SIZE, Authenticator
from fusion.ddf.errors import AuthenticationError, TransportError
from fusion.ddf.node import FusionNode
from fusion.errors import FusionError, FusionValueError

FRAG_MAGIC = b"APFG"
_FRAG = struct.Struct("<4sIHH")
_MAX_PENDING = 64
_MAX_REJECTED = 1000


class _Partial:
    """The fragments of one incomplete message."""

    __slots__ = ("nbytes", "parts", "t0")

    def __init__(self, t0: float, parts: list[bytes | None]) -> None:
        self.t0 = t0
        self.parts = parts
        self.nbytes = 0


class UdpEndpoint:
    """A fusion node's UDP socket.

    Parameters
    ----------
    node : FusionNode
    host, port : str, int
        Address to bind (port 0 picks a free one; see :attr:`address`).
    peers : mapping of int to (host, port), optional
        Neighbour addresses (can be set later with :meth:`set_peer`).
    max_datagram : int
        Largest datagram sent, header included (bytes).
    drop : float
        Probability of dropping each outgoing datagram (testing retransmission over real
        sockets); needs ``rng`` when > 0.
    rng : numpy.random.Generator, optional
    key : bytes, optional
        Shared link key (:func:`fusion.ddf.load_key`): authenticate every datagram with
        HMAC-SHA256 and refuse those without the right tag. None: no authentication.
    max_reassembly_bytes : int
        Most bytes held for incomplete fragmented messages.
    fragment_timeout_s : float
        Age after which an incomplete message's fragments are dropped.
    """

    def __init__(
        self,
        node: FusionNode,
        host: str = "127.0.0.1",
        port: int = 0,
        peers: Mapping[int, tuple[str, int]] | None = None,
        max_datagram: int = 60_000,
        drop: float = 0.0,
        rng: np.random.Generator | None = None,
        key: bytes | None = None,
        max_reassembly_bytes: int = 32 << 20,
        fragment_timeout_s: float = 2.0,
    ) -> None:
        self._auth = None if key is None else Authenticator(key)
        overhead = _FRAG.size + (0 if key is None else TAG_SIZE)
        if not overhead < max_datagram <= 65_507:
            raise FusionValueError(f"max_datagram={max_datagram}; expected ({overhead}, 65507]")
        if not max_reassembly_bytes >= max_datagram:
            raise FusionValueError(
                f"max_reassembly_bytes={max_reassembly_bytes}; expected >= max_datagram "
                f"({max_datagram})"
            )
        if not (np.isfinite(fragment_timeout_s) and fragment_timeout_s > 0):
            raise FusionValueError(f"fragment_timeout_s={fragment_timeout_s}; expected > 0")
        if not 0.0 <= drop <= 1.0:
            raise FusionValueError(f"drop={drop}; expected a probability in [0, 1]")
        if drop > 0 and rng is None:
            raise FusionValueError("drop > 0 needs an rng (numpy.random.Generator)")
        self.node = node
        self.max_datagram = int(max_datagram)
        self._chunk = self.max_datagram - overhead
        self.max_reassembly_bytes = int(max_reassembly_bytes)
        self.fragment_timeout_s = float(fragment_timeout_s)
        self.drop = float(drop)
        self.rng = rng
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self._sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 22)
            self._sock.bind((host, port))
        except OSError as e:
            self._sock.close()
            raise TransportError(f"cannot bind UDP socket to {host}:{port}: {e}") from e
        self._sock.setblocking(False)
        self._peers: dict[int, tuple[str, int]] = {}
        self._by_addr: dict[tuple[str, int], int] = {}
        for pid, addr in (peers or {}).items():
            self.set_peer(pid, addr)
        self._ids = itertools.count()
        # incomplete messages, oldest first: key -> (first arrival, parts, bytes held)
        self._partial: OrderedDict[tuple[tuple[str, int], int], _Partial] = OrderedDict()
        self._partial_bytes = 0
        self.fragments_expired = 0
        self.fragments_evicted = 0
        self.auth_refused = 0
        self.sent = 0
        self.messages_sent = 0
        self.dropped = 0
        self.received = 0
        self.applied = 0
        self.rejected: list[str] = []  # the first _MAX_REJECTED reasons
        self.n_rejected = 0
        self._last_rx = time.monotonic()

    @property
    def address(self) -> tuple[str, int]:
        """The bound (host, port)."""
        host, port = self._sock.getsockname()[:2]
        return host, port

    def set_peer(self, peer: int, addr: tuple[str, int]) -> None:
        """Register the address of neighbour ``peer``."""
        peer = int(peer)
        if peer not in self.node.links:
            raise FusionValueError(
                f"peer {peer} is not a neighbour of node {self.node.node_id}; "
                f"neighbours: {sorted(self.node.links)}"
            )
        a = (socket.gethostbyname(addr[0]), int(addr[1]))
        self._peers[peer] = a
        self._by_addr[a] = peer

    def close(self) -> None:
        """Close the socket."""
        self._sock.close()

    def __enter__(self) -> UdpEndpoint:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # ------------------------------------------------------------------ sending
    def _sendto(self, datagram: bytes, addr: tuple[str, int]) -> None:
        if self._auth is not None:
            datagram = self._auth.seal(datagram)
        if self.drop > 0 and self.rng is not None and self.rng.random() < self.drop:
            self.dropped += 1
            return
        try:
            self._sock.sendto(datagram, addr)
            self.sent += 1
        except (BlockingIOError, ConnectionRefusedError):  # like a lost datagram
            self.dropped += 1

    def send_outbox(self, now: float | None = None) -> int:
        """Send the node's outbox; return the number of messages.

        Counters: :attr:`messages_sent` (messages), :attr:`sent` (datagrams that left),
        :attr:`dropped` (datagrams dropped by ``drop`` or a full socket buffer).
        """
        msgs = self.node.outbox(time.monotonic() if now is None else now)
        chunk = self._chunk
        for m in msgs:
            addr = self._peers.get(m.receiver)
            if addr is None:
                raise TransportError(
                    f"node {self.node.node_id} has no address for neighbour {m.receiver}"
                )
            raw = m.to_bytes()
            count = -(-len(raw) // chunk)
            if count > 0xFFFF or count * chunk > self.max_reassembly_bytes:
                raise TransportError(
                    f"message of {len(raw)} bytes needs {count} fragments of {chunk} bytes, more "
                    f"than 65535 or than max_reassembly_bytes={self.max_reassembly_bytes} (set "
                    "it higher on every endpoint)"
                )
            mid = next(self._ids) & 0xFFFFFFFF
            self.messages_sent += 1
            for k in range(count):
                self._sendto(
                    _FRAG.pack(FRAG_MAGIC, mid, k, count) + raw[k * chunk : (k + 1) * chunk], addr
                )
        return len(msgs)

    # ---------------------------------------------------------------- receiving
    def _reject(self, why: str) -> None:
        self.n_rejected += 1
        if len(self.rejected) < _MAX_REJECTED:
            self.rejected.append(why)

    def _datagram(self, data: bytes, addr: tuple[str, int]) -> None:
        self.received += 1
        if addr not in self._by_addr:
            self._reject(f"datagram from unregistered address {addr[0]}:{addr[1]}")
            return
        if self._auth is not None:
            try:
                data = bytes(self._auth.open(data))
            except AuthenticationError as e:
                self.auth_refused += 1
                self._reject(f"datagram from {addr[0]}:{addr[1]} refused: {e}")
                return
        if len(data) < _FRAG.size:
            self._reject(
                f"datagram of {len(data)} bytes from {addr} is shorter than a fragment header"
            )
            return
        magic, mid, k, count = _FRAG.unpack_from(data)
        if magic != FRAG_MAGIC or count == 0 or k >= count:
            self._reject(f"bad fragment header from {addr}: magic {magic!r}, index {k}/{count}")
            return
        now = time.monotonic()
        self._last_rx = now
        body = data[_FRAG.size :]
        if count == 1:
            self._deliver(body, addr)
            return
        self._expire(now)
        # all fragments but the last have the sender's chunk size: the message's size follows
        if k < count - 1 and count * len(body) > self.max_reassembly_bytes:
            self._reject(
                f"fragment from {addr} of a message of {count} fragments of {len(body)} bytes; "
                f"reassembly holds at most {self.max_reassembly_bytes} bytes"
            )
            return
        key = (addr, mid)
        part = self._partial.get(key)
        if part is None or len(part.parts) != count:
            if part is not None:
                self._drop_partial(key)
            part = _Partial(now, [None] * count)
            self._partial[key] = part
        old = part.parts[k]
        part.parts[k] = body
        grow = len(body) - (0 if old is None else len(old))
        part.nbytes += grow
        self._partial_bytes += grow
        while self._partial_bytes > self.max_reassembly_bytes or len(self._partial) > _MAX_PENDING:
            oldest = next(iter(self._partial))
            self._drop_partial(oldest)
            self.fragments_evicted += 1
            if oldest == key:  # this message alone is over the limit
                self._reject(
                    f"message {mid} from {addr} grew past the {self.max_reassembly_bytes}-byte "
                    "reassembly limit: dropped"
                )
                return
        if all(p is not None for p in part.parts):
            self._drop_partial(key)
            self._deliver(b"".join(part.parts), addr)  # type: ignore[arg-type]

    def _drop_partial(self, key: tuple[tuple[str, int], int]) -> None:
        part = self._partial.pop(key)
        self._partial_bytes -= part.nbytes

    def _expire(self, now: float) -> None:
        while self._partial:
            key, part = next(iter(self._partial.items()))
            if now - part.t0 < self.fragment_timeout_s:
                break
            self._drop_partial(key)
            self.fragments_expired += 1

    @property
    def reassembly_bytes(self) -> int:
        """Bytes held now for incomplete fragmented messages."""
        return self._partial_bytes

    def _deliver(self, raw: bytes, addr: tuple[str, int]) -> None:
        try:
            if self.node.receive(raw):
                self.applied += 1
        except FusionError as e:
            self._reject(f"message from {addr[0]}:{addr[1]} rejected: {e}")

    def poll(self, timeout: float) -> int:
        """Wait up to ``timeout`` s for datagrams and process all that are ready."""
        n = 0
        r, _, _ = select.select([self._sock], [], [], max(0.0, timeout))
        while r:
            try:
                data, addr = self._sock.recvfrom(65_535)
            except (BlockingIOError, ConnectionRefusedError):
                break
            self._datagram(data, addr[:2])
            n += 1
        return n

    def run_until_quiet(
        self, quiet_s: float = 0.5, max_s: float = 10.0, poll_s: float = 0.01
    ) -> bool:
        """Exchange until nothing is pending here and nothing arrived for ``quiet_s`` seconds.

        Returns
        -------
        bool
            True if quiet was reached, False if ``max_s`` ran out first.
        """
        t0 = time.monotonic()
        self._last_rx = t0
        while True:
            now = time.monotonic()
            if not self.node.has_pending() and now - self._last_rx >= quiet_s:
                return True
            if now - t0 >= max_s:
                return False
            self.send_outbox(now)
            self.poll(poll_s)
