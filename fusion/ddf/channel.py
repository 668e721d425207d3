"""Per-link, per-object stream state: the channel filter and its send/ack bookkeeping.

Notation for a link between node ``i`` (here) and a peer ``j``, one object:

- ``T_i``: node i's observation information (own observations + everything received over its
  channel links), on the profile's fixed pattern: ``data`` (nnz,) and ``y`` (size,).
- ``R_j`` (:attr:`Stream.recv_data`, :attr:`Stream.recv_y`): the cumulative information node
  ``j`` has sent to ``i``, i.e. ``S_ji`` at version :attr:`Stream.recv_version`.
- ``S_ij = T_i - R_j``: what i knows that did not come from j (all of it for a CI link).

The channel filter (information common to both ends, as seen from i) is
``C_ij = R_j + S_ij(acked)``. A message on the link carries the new values of ``S_ij`` on the
entries touched since the last acknowledged version, which is exactly ``T_i - C_ij`` (the
classic channel-filter update) expressed so that the receiver can apply it from *any* version
at or after the acknowledged one: it overwrites ``R`` on those entries and adds the
difference to its own state. Hence:

- a lost message is recovered by the next one (each message is cumulative since the ack);
- a duplicate or an older message (``seq <= recv_version``) is ignored;
- the cost of a message is O(touched entries), independent of the mesh size.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

_EMPTY = np.empty(0, dtype=np.int32)
MAX_EPOCHS = 32
"""Unacknowledged epochs kept per stream before the oldest are merged (bounded memory)."""
SEQ_WINDOW = 1024
"""Most versions a stream runs ahead of its last acknowledged one. The sender cuts no new
version beyond ``acked + SEQ_WINDOW`` (changes wait, marked dirty, until an ack arrives), so a
receiver holding version ``r`` can only be sent versions up to ``r + SEQ_WINDOW``: a message
beyond that is forged or corrupt and is dropped without touching the stream."""


def _union(parts: list[NDArray[np.int32]]) -> NDArray[np.int32]:
    if not parts:
        return _EMPTY
    if len(parts) == 1:
        return parts[0]
    return np.unique(np.concatenate(parts)).astype(np.int32, copy=False)


class Stream:
    """Both directions of one (link, object) pair at one node.

    Parameters
    ----------
    nnz : int
        Entries of the information-matrix pattern.
    size : int
        Length of the information vector (``N * n``).
    kind : str
        ``"channel"`` or ``"ci"``.
    """

    __slots__ = (
        "_cache",
        "_dirty_d",
        "_dirty_y",
        "_epochs",
        "ack_due",
        "acked",
        "kind",
        "last_sent",
        "recv_data",
        "recv_version",
        "recv_y",
        "version",
    )

    def __init__(self, nnz: int, size: int, kind: str) -> None:
        self.kind = kind
        # receive side (the peer's stream)
        self.recv_data = np.zeros(nnz)
        self.recv_y = np.zeros(size)
        self.recv_version = 0
        self.ack_due = False
        # send side (our stream to the peer)
        self.version = 0
        self.acked = 0
        self.last_sent = -math.inf
        # unacknowledged epochs of changes, oldest first: (last version, data idx, y idx); a
        # group covers the versions after the previous group's last one
        self._epochs: list[tuple[int, NDArray[np.int32], NDArray[np.int32]]] = []
        self._dirty_d: list[NDArray[np.int32]] = []
        self._dirty_y: list[NDArray[np.int32]] = []
        self._cache: tuple[int, int, NDArray[np.int32], NDArray[np.int32]] | None = None

    # ----------------------------------------------------------------- send side
    def mark_dirty(self, d_idx: NDArray[np.int32], y_idx: NDArray[np.int32]) -> None:
        """Record entries of ``S`` that changed since the last cut version."""
        if len(d_idx):
            self._dirty_d.append(d_idx)
        if len(y_idx):
            self._dirty_y.append(y_idx)

    def cut_version(self) -> bool:
        """Close the current epoch of changes into a new stream version; True if one was cut."""
        if not (self._dirty_d or self._dirty_y) or self.version - self.acked >= SEQ_WINDOW:
            return False
        self.version += 1
        self._epochs.append((self.version, _union(self._dirty_d), _union(self._dirty_y)))
        self._dirty_d = []
        self._dirty_y = []
        if len(self._epochs) > MAX_EPOCHS:  # a silent peer: merge the two oldest groups
            (_, d0, y0), (v1, d1, y1) = self._epochs[0], self._epochs[1]
            self._epochs[0:2] = [(v1, _union([d0, d1]), _union([y0, y1]))]
        return True

    @property
    def unacked(self) -> bool:
        """True while the peer has not acknowledged the latest version."""
        return self.version > self.acked

    @property
    def pending(self) -> bool:
        """True while this stream has something to send (new changes, unacked data or an ack)."""
        return self.version > self.acked or bool(self._dirty_d or self._dirty_y) or self.ack_due

    def touched(self) -> tuple[NDArray[np.int32], NDArray[np.int32]]:
        """Sorted unique entries changed since the acked version (possibly a superset).

        A superset is harmless: a message carries current cumulative values, which the
        receiver may overwrite at any entry. Incremental: while no new ack arrives, each new
        version merges only its own epoch into the cached union.
        """
        c = self._cache
        if c is not None and c[1] == self.acked:
            if c[0] == self.version:
                return c[2], c[3]
            after, d_parts, y_parts = c[0], [c[2]], [c[3]]
        else:
            after, d_parts, y_parts = self.acked, [], []
        for last, ed, ey in self._epochs:
            if last > after:
                d_parts.append(ed)
                y_parts.append(ey)
        d = _union([a for a in d_parts if len(a)])
        y = _union([a for a in y_parts if len(a)])
        self._cache = (self.version, self.acked, d, y)
        return d, y

    def on_ack(self, ack: int) -> None:
        """Apply an acknowledgement (already checked ``ack <= version``); monotone."""
        if ack > self.acked:
            self._epochs = [e for e in self._epochs if e[0] > ack]
            self.acked = ack
