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

A message with a lost fragment is simply lost (the channel filter's next message recovers it).
Datagrams from an address that is not a registered neighbour, malformed fragments and messages
the node rejects are counted in :attr:`UdpEndpoint.rejected` and otherwise ignored: a network
endpoint must not crash on bad input. Loops are bounded by a wall-clock limit.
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

from fusion.ddf.errors import TransportError
from fusion.ddf.node import FusionNode
from fusion.errors import FusionError, FusionValueError

FRAG_MAGIC = b"APFG"
_FRAG = struct.Struct("<4sIHH")
_MAX_PENDING = 64
_MAX_REJECTED = 1000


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
    ) -> None:
        if not _FRAG.size < max_datagram <= 65_507:
            raise FusionValueError(f"max_datagram={max_datagram}; expected ({_FRAG.size}, 65507]")
        if not 0.0 <= drop <= 1.0:
            raise FusionValueError(f"drop={drop}; expected a probability in [0, 1]")
        if drop > 0 and rng is None:
            raise FusionValueError("drop > 0 needs an rng (numpy.random.Generator)")
        self.node = node
        self.max_datagram = int(max_datagram)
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
        self._partial: OrderedDict[tuple[tuple[str, int], int], list[bytes | None]] = OrderedDict()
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
        chunk = self.max_datagram - _FRAG.size
        for m in msgs:
            addr = self._peers.get(m.receiver)
            if addr is None:
                raise TransportError(
                    f"node {self.node.node_id} has no address for neighbour {m.receiver}"
                )
            raw = m.to_bytes()
            count = -(-len(raw) // chunk)
            if count > 0xFFFF:
                raise TransportError(f"message of {len(raw)} bytes needs {count} > 65535 fragments")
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
        if len(data) < _FRAG.size:
            self._reject(
                f"datagram of {len(data)} bytes from {addr} is shorter than a fragment header"
            )
            return
        magic, mid, k, count = _FRAG.unpack_from(data)
        if magic != FRAG_MAGIC or count == 0 or k >= count:
            self._reject(f"bad fragment header from {addr}: magic {magic!r}, index {k}/{count}")
            return
        self._last_rx = time.monotonic()
        if count == 1:
            self._deliver(data[_FRAG.size :], addr)
            return
        key = (addr, mid)
        parts = self._partial.get(key)
        if parts is None or len(parts) != count:
            parts = [None] * count
            self._partial[key] = parts
            while len(self._partial) > _MAX_PENDING:
                self._partial.popitem(last=False)
        parts[k] = data[_FRAG.size :]
        if all(p is not None for p in parts):
            del self._partial[key]
            self._deliver(b"".join(parts), addr)  # type: ignore[arg-type]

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
