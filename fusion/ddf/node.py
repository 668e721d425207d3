"""A decentralised fusion node: local profiles per object, channel filters per link.

Every node holds, per tracked object, an :class:`~fusion.profile.AngularProfile` with

    Y = prior + T,    T = own observations + sum over channel links of what came over them,

where ``prior`` is the consistency model ``Hc^T Rc^-1 Hc`` (common knowledge: added once at
creation, never sent). Over each link it sends what the peer does not have yet (see
:mod:`fusion.ddf.channel`). On a tree of channel links every node ends with exactly the
centralised ``(Y, y)`` once the network goes quiet, whatever the loss, duplication or order of
delivery; no information is counted twice.

A link declared ``"ci"`` instead carries the sender's whole tree state ``T``; the receiver
keeps the latest one apart and fuses it into :meth:`FusionNode.estimate` by covariance
intersection (never into ``T``, so it cannot loop back into the tree).
"""

from __future__ import annotations

import dataclasses
import hashlib
from collections import Counter
from collections.abc import Iterable, Mapping
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fusion.ddf import kernels as _k
from fusion.ddf.channel import SEQ_WINDOW, Stream
from fusion.ddf.ci import CIResult, ci_fuse
from fusion.ddf.errors import (
    CapacityError,
    DDFError,
    MeshMismatchError,
    OutOfWindowError,
    TopologyError,
    UnknownObjectError,
    UnknownSenderError,
    WireFormatError,
)
from fusion.ddf.topology import LINK_KINDS, Topology
from fusion.ddf.wire import KIND_CHANNEL, KIND_CI, KIND_NAMES, Message, decode
from fusion.errors import FusionValueError
from fusion.mesh import Mesh
from fusion.profile import AngularProfile
from fusion.strict import StrictModeError, active, after_update

_KIND_CODE = {"channel": KIND_CHANNEL, "ci": KIND_CI}
_U32 = 2**32 - 1


DEFAULT_MAX_OBJECTS = 256
"""Objects a node without a whitelist tracks at most (each costs ``O(nnz)`` per link)."""
DEFAULT_MAX_OBJECT_BYTES = 256 << 20
"""Memory a node without a whitelist spends on object state at most (see ``max_object_bytes``)."""

SYM_RTOL = 1e-9
"""Relative tolerance of the symmetry / non-negative-diagonal check on received values."""


def _as_checked_arrays(m: Message) -> Message:
    """A :class:`Message` built in process: 1-D int32 / float64 arrays of matching lengths."""
    try:
        di = np.ascontiguousarray(m.data_idx, dtype=np.int32)
        dv = np.ascontiguousarray(m.data_val, dtype=np.float64)
        yi = np.ascontiguousarray(m.y_idx, dtype=np.int32)
        yv = np.ascontiguousarray(m.y_val, dtype=np.float64)
    except (TypeError, ValueError) as e:
        raise WireFormatError(f"message arrays cannot be read as int32/float64: {e}") from e
    if di.ndim != 1 or dv.shape != di.shape or yi.ndim != 1 or yv.shape != yi.shape:
        raise WireFormatError(
            f"message data_idx/data_val shapes {di.shape}/{dv.shape} and y_idx/y_val shapes "
            f"{yi.shape}/{yv.shape} must be 1-D and match pairwise"
        )
    if not (np.array_equal(di, m.data_idx) and np.array_equal(yi, m.y_idx)):
        raise WireFormatError("message indices do not fit in int32")
    if di is m.data_idx and dv is m.data_val and yi is m.y_idx and yv is m.y_val:
        return m
    return dataclasses.replace(m, data_idx=di, data_val=dv, y_idx=yi, y_val=yv)


def mesh_fingerprint16(mesh: Mesh) -> bytes:
    """16 bytes identifying a mesh on the wire (hash of :attr:`Mesh.fingerprint`)."""
    return hashlib.blake2b(mesh.fingerprint.encode(), digest_size=16).digest()


@dataclass
class _Object:
    profile: AngularProfile
    t_data: NDArray[np.float64]
    t_y: NDArray[np.float64]
    streams: dict[int, Stream]


class FusionNode:
    """One platform's decentralised fusion node.

    Parameters
    ----------
    node_id : int
        This node's id (uint32), unique in the network.
    mesh : Mesh
        The network's agreed viewing-direction mesh.
    n : int
        State components per mesh node.
    rc, F, rc_scaling, trend
        Consistency model (and the prior's trend, :mod:`fusion.trend`), passed to
        :class:`~fusion.profile.AngularProfile`; all nodes of a network must agree (checked on
        every message through a model fingerprint). Messages carry observation information
        only, so the trend changes nothing on the wire but the fingerprint.
    neighbours : mapping of int to str, or iterable of int
        Peers and link kinds (``"channel"`` or ``"ci"``); a plain iterable means channel links.
    objects : iterable of int, optional
        If given, the only object ids this node accepts (others raise
        :class:`UnknownObjectError`); if None any id is tracked on first sight, up to
        ``max_objects``.
    max_objects : int
        Without a whitelist, the most objects tracked; an observation or message that would
        add one more raises :class:`~fusion.ddf.errors.CapacityError` (counted in
        :attr:`refusals`). Bounds the memory a stream of forged object ids can take.
    max_object_bytes : int
        Without a whitelist, also at most this many bytes of object state: an object costs
        ``8 (2 + links) (nnz + N n)`` bytes, so on a large mesh fewer than ``max_objects``
        are tracked (at least one).
    retransmit_s : float
        Minimum time between resends of an unacknowledged version when :meth:`outbox` is
        given a clock (new versions and acks are always sent at once).
    ci_tol : float
        Tolerance on the covariance-intersection weight.
    """

    def __init__(
        self,
        node_id: int,
        mesh: Mesh,
        n: int = 1,
        *,
        rc: ArrayLike | float = 1.0,
        F: ArrayLike | None = None,
        rc_scaling: str = "none",
        trend: str = "none",
        neighbours: Mapping[int, str] | Iterable[int] = (),
        objects: Iterable[int] | None = None,
        retransmit_s: float = 0.0,
        ci_tol: float = 1e-4,
        max_objects: int = DEFAULT_MAX_OBJECTS,
        max_object_bytes: int = DEFAULT_MAX_OBJECT_BYTES,
    ) -> None:
        node_id = int(node_id)
        for name, v in (("max_objects", max_objects), ("max_object_bytes", max_object_bytes)):
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise FusionValueError(f"{name}={v!r}; expected an integer >= 1")
        self.max_object_bytes = int(max_object_bytes)
        if not 0 <= node_id <= _U32:
            raise FusionValueError(f"node_id={node_id} is outside uint32 [0, {_U32}]")
        if not (retransmit_s >= 0.0 and np.isfinite(retransmit_s)):
            raise FusionValueError(f"retransmit_s={retransmit_s} must be finite and >= 0")
        self.node_id = node_id
        self.mesh = mesh
        self._template = AngularProfile(mesh, n=n, rc=rc, F=F, rc_scaling=rc_scaling,
                                        trend=trend)  # type: ignore[arg-type]
        t = self._template
        self.n = int(n)
        self.size = int(t.size)
        self.nnz = len(t.indices)
        self._mesh_fp = mesh_fingerprint16(mesh)
        h = hashlib.blake2b(digest_size=8)
        h.update(mesh.fingerprint.encode())
        h.update(np.int64(self.n).tobytes())
        h.update(np.ascontiguousarray(t.indptr, dtype=np.int64).tobytes())
        h.update(np.ascontiguousarray(t.indices, dtype=np.int64).tobytes())
        h.update(np.ascontiguousarray(t.prior_data, dtype=np.float64).tobytes())
        if t.trend != "none":  # without a trend the fingerprint is the one it always was
            h.update(f"trend={t.trend}".encode())
        self._model_fp = h.digest()
        self._tpos, self._is_diag = t.pattern.transpose_map
        self._objects_allowed = None if objects is None else frozenset(int(o) for o in objects)
        self.max_objects = (
            int(max_objects) if self._objects_allowed is None else len(self._objects_allowed)
        )
        self.refusals: Counter[str] = Counter()
        """Refused messages and observations, by error class name (e.g. ``CapacityError``)."""
        self.retransmit_s = float(retransmit_s)
        self.ci_tol = float(ci_tol)
        self._links: dict[int, str] = {}
        self._objects: dict[int, _Object] = {}
        items = (
            neighbours.items()
            if isinstance(neighbours, Mapping)
            else ((p, "channel") for p in neighbours)
        )
        for peer, kind in items:
            self.add_link(peer, kind)

    @classmethod
    def from_topology(
        cls, topology: Topology, node_id: int, mesh: Mesh, n: int = 1, **kwargs
    ) -> FusionNode:
        """A node with the neighbours ``topology`` gives ``node_id``."""
        return cls(node_id, mesh, n, neighbours=topology.neighbours(node_id), **kwargs)

    # ------------------------------------------------------------------ topology
    @property
    def links(self) -> dict[int, str]:
        """Peers mapped to link kind (a copy)."""
        return dict(self._links)

    def add_link(self, peer: int, kind: str = "channel") -> None:
        """Open a link to ``peer``; the peer is then sent everything this node knows.

        This is how a late-joining node catches up: its neighbours add the link and their whole
        current information reaches it over the link (and on through it if it relays).

        Raises
        ------
        TopologyError
            ``peer`` is this node, already linked, or ``kind`` unknown.
        """
        peer = int(peer)
        if kind not in LINK_KINDS:
            raise TopologyError(f"link to {peer}: kind {kind!r}; expected one of {LINK_KINDS}")
        if peer == self.node_id:
            raise TopologyError(f"node {self.node_id} cannot link to itself")
        if not 0 <= peer <= _U32:
            raise TopologyError(f"peer id {peer} is outside uint32")
        if peer in self._links:
            raise TopologyError(
                f"node {self.node_id} already has a {self._links[peer]} link to {peer}"
            )
        self._links[peer] = kind
        for obj in self._objects.values():
            st = Stream(self.nnz, self.size, kind)
            st.mark_dirty(
                self._closed(np.flatnonzero(obj.t_data)),
                np.flatnonzero(obj.t_y).astype(np.int32),
            )
            obj.streams[peer] = st

    # ------------------------------------------------------------------- objects
    @property
    def object_ids(self) -> list[int]:
        """Ids of the objects tracked so far, sorted."""
        return sorted(self._objects)

    def _check_object_id(self, object_id: int) -> int:
        oid = int(object_id)
        if not 0 <= oid <= _U32:
            raise UnknownObjectError(f"object id {oid} is outside uint32 [0, {_U32}]")
        if self._objects_allowed is not None and oid not in self._objects_allowed:
            raise UnknownObjectError(
                f"object id {oid} is not tracked by node {self.node_id}; "
                f"known ids: {sorted(self._objects_allowed)}"
            )
        return oid

    @property
    def object_capacity(self) -> int:
        """Objects this node may track: the whitelist's size, or the ``max_objects`` and
        ``max_object_bytes`` bound for the current number of links."""
        if self._objects_allowed is not None:
            return self.max_objects
        per_object = 8 * (2 + len(self._links)) * (self.nnz + self.size)
        return max(1, min(self.max_objects, self.max_object_bytes // per_object))

    def _check_capacity(self, oid: int) -> None:
        if oid in self._objects:
            return
        cap = self.object_capacity
        if len(self._objects) >= cap:
            self.refusals["CapacityError"] += 1
            raise CapacityError(
                f"node {self.node_id} already tracks {len(self._objects)} objects, its maximum "
                f"(max_objects={self.max_objects}, max_object_bytes={self.max_object_bytes}: "
                f"{cap} on this mesh); object {oid} refused"
            )

    def _object(self, oid: int) -> _Object:
        obj = self._objects.get(oid)
        if obj is None:
            obj = _Object(
                profile=self._template.copy(),
                t_data=np.zeros(self.nnz),
                t_y=np.zeros(self.size),
                streams={p: Stream(self.nnz, self.size, k) for p, k in self._links.items()},
            )
            self._objects[oid] = obj
        return obj

    def _get(self, object_id: int) -> _Object:
        oid = self._check_object_id(object_id)
        if oid not in self._objects:
            raise UnknownObjectError(
                f"node {self.node_id} has no information on object {oid} yet; "
                f"tracked: {sorted(self._objects)}"
            )
        return self._objects[oid]

    # -------------------------------------------------------------- observations
    def observe(
        self,
        object_id: int,
        directions: ArrayLike,
        z: ArrayLike,
        R: ArrayLike,
        method: str | None = None,
    ) -> None:
        """Fuse local observations of ``object_id`` (see :meth:`AngularProfile.observe`).

        Parameters
        ----------
        directions : (m, 3) or (3,) float
            Unit viewing directions in the object frame (norms within 1e-3 of 1 normalised).
        z : (m,) or (m, n) float
            One observation also as ``(n,)``.
        R : scalar, (m,), (m, n) or (m, n, n) float
            One observation also as ``(n,)`` or ``(n, n)`` (:mod:`fusion.observation`).
        method : {"nearest", "barycentric"}, optional
            Default :func:`fusion.observation.default_method`, the same as
            :meth:`AngularProfile.observe` (nearest without faces, barycentric with faces).
        """
        oid = self._check_object_id(object_id)
        self._check_capacity(oid)
        obj = self._objects.get(oid)
        prof = (obj.profile if obj is not None else self._template).copy()
        prof.observe(directions, z, R, method=method)
        self._absorb_local(oid, prof)

    def observe_nodes(self, object_id: int, nodes: ArrayLike, z: ArrayLike, R: ArrayLike) -> None:
        """Fuse local observations at mesh nodes (see :meth:`AngularProfile.observe_nodes`)."""
        oid = self._check_object_id(object_id)
        self._check_capacity(oid)
        obj = self._objects.get(oid)
        prof = (obj.profile if obj is not None else self._template).copy()
        prof.observe_nodes(nodes, z, R)
        self._absorb_local(oid, prof)

    def _absorb_local(self, oid: int, updated: AngularProfile) -> None:
        obj = self._object(oid)
        dd = np.asarray(updated.data) - obj.profile.data
        dy = np.asarray(updated.y) - obj.profile.y
        di = self._closed(np.flatnonzero(dd))
        yi = np.flatnonzero(dy).astype(np.int32)
        obj.profile = updated
        obj.t_data[di] += dd[di]
        obj.t_y[yi] += dy[yi]
        for st in obj.streams.values():
            st.mark_dirty(di, yi)
        self._after_update(oid)

    def _after_update(self, oid: int) -> None:
        """Strict mode (:mod:`fusion.strict`): the profile's invariants and ``Y = prior + T``."""
        stats = active()
        if stats is None:
            return
        obj = self._objects[oid]
        where = f"node {self.node_id}, object {oid}"
        after_update(obj.profile, where)
        scale = stats.tol * max(1.0, float(np.abs(obj.profile.data).max(initial=0.0)))
        for name, have, want in (
            ("Y", obj.profile.data, self._template.prior_data + obj.t_data),
            ("y", obj.profile.y, obj.t_y),
        ):
            err = np.abs(have - want)
            if err.size and err.max() > scale * 1e3:
                k = int(np.argmax(err))
                raise StrictModeError(
                    f"{where}: {name} is not prior + tree information at entry {k}: "
                    f"{have[k]!r} vs {want[k]!r}"
                )

    def _closed(self, idx: NDArray) -> NDArray[np.int32]:
        """Sorted unique pattern entries ``idx`` together with their transposes."""
        return np.union1d(idx, self._tpos[idx]).astype(np.int32)

    # ------------------------------------------------------------------ sending
    def has_pending(self) -> bool:
        """True while some link has changes to send, unacknowledged data, or an ack owed."""
        return any(st.pending for obj in self._objects.values() for st in obj.streams.values())

    def outbox(self, now: float | None = None) -> list[Message]:
        """Messages to send now, at most one per (neighbour, object).

        Parameters
        ----------
        now : float, optional
            Current time (s). With a clock, an unacknowledged version is resent only every
            :attr:`retransmit_s`; without one it is resent on every call.

        Returns
        -------
        list of Message
            Sorted by (object id, peer). Encode with :meth:`Message.to_bytes`.
        """
        out: list[Message] = []
        for oid in sorted(self._objects):
            obj = self._objects[oid]
            for peer in sorted(obj.streams):
                st = obj.streams[peer]
                new = st.cut_version()
                resend = st.unacked and (
                    new or now is None or now - st.last_sent >= self.retransmit_s
                )
                if not (resend or st.ack_due):
                    continue
                out.append(self._build(oid, obj, peer, st, resend))
                st.ack_due = False
                if resend:
                    st.last_sent = -np.inf if now is None else float(now)
        return out

    def _build(self, oid: int, obj: _Object, peer: int, st: Stream, carry: bool) -> Message:
        if carry:
            di, yi = st.touched()
            if st.kind == "channel":
                dv = obj.t_data[di] - st.recv_data[di]
                yv = obj.t_y[yi] - st.recv_y[yi]
            else:
                dv = obj.t_data[di]
                yv = obj.t_y[yi]
            seq = st.version
        else:
            di = yi = np.empty(0, dtype=np.int32)
            dv = yv = np.empty(0)
            seq = st.acked
        return Message(
            sender=self.node_id,
            receiver=peer,
            object_id=oid,
            seq=seq,
            base=st.acked,
            ack=st.recv_version,
            kind=_KIND_CODE[st.kind],
            n=self.n,
            N=self.mesh.N,
            mesh_fp=self._mesh_fp,
            model_fp=self._model_fp,
            data_idx=di,
            data_val=dv,
            y_idx=yi,
            y_val=yv,
        )

    # ---------------------------------------------------------------- receiving
    def receive(self, message: Message | bytes | bytearray | memoryview) -> bool:
        """Apply one message (or its bytes). All checks happen before any state changes.

        Returns
        -------
        bool
            True if the message advanced the received stream, False if it was stale (a
            duplicate, an older version, or an ack only).

        Raises
        ------
        WireFormatError
            Malformed bytes, indices out of the pattern, or protocol fields out of order.
        UnknownSenderError
            Addressed to another node, or from a node that is not a neighbour, or over a link
            of the other kind.
        UnknownObjectError
            An object id this node does not accept.
        MeshMismatchError
            Another mesh, state size or consistency model.
        OutOfWindowError
            A version more than :data:`~fusion.ddf.channel.SEQ_WINDOW` ahead of the one held.
        CapacityError
            A new object beyond ``max_objects``.

        Every refusal is counted in :attr:`refusals`, by error class.
        """
        try:
            return self._receive(message)
        except DDFError as e:
            if not isinstance(e, CapacityError):  # counted where raised
                self.refusals[type(e).__name__] += 1
            raise

    def _receive(self, message: Message | bytes | bytearray | memoryview) -> bool:
        m = (
            _as_checked_arrays(message)
            if isinstance(message, Message)
            else decode(message, check_entries=False)
        )
        if m.receiver != self.node_id:
            raise UnknownSenderError(
                f"message from {m.sender} is addressed to node {m.receiver}, "
                f"this is node {self.node_id}"
            )
        kind = self._links.get(m.sender)
        if kind is None:
            raise UnknownSenderError(
                f"node {self.node_id} got a message from unknown sender {m.sender}; "
                f"neighbours: {sorted(self._links)}"
            )
        if _KIND_CODE[kind] != m.kind:
            raise UnknownSenderError(
                f"message from {m.sender} is of link kind {KIND_NAMES.get(m.kind, m.kind)!r} but "
                f"the link is {kind!r}"
            )
        if m.mesh_fp != self._mesh_fp or m.N != self.mesh.N:
            raise MeshMismatchError(
                f"message from {m.sender} is for a mesh with N={m.N}, fingerprint "
                f"{m.mesh_fp.hex()}; node {self.node_id} uses N={self.mesh.N}, "
                f"{self._mesh_fp.hex()}"
            )
        if m.n != self.n:
            raise MeshMismatchError(
                f"message from {m.sender} has n={m.n}; node {self.node_id} uses n={self.n}"
            )
        if m.model_fp != self._model_fp:
            raise MeshMismatchError(
                f"message from {m.sender} uses consistency model {m.model_fp.hex()}; node "
                f"{self.node_id} uses {self._model_fp.hex()} (rc, F, rc_scaling, trend must agree)"
            )
        oid = self._check_object_id(m.object_id)
        self._check_entries(m, oid)
        obj = self._objects.get(oid)
        st = obj.streams[m.sender] if obj is not None else None
        version = st.version if st is not None else 0
        recv_version = st.recv_version if st is not None else 0
        if m.ack > version:
            raise WireFormatError(
                f"message from {m.sender} on object {oid} acknowledges version {m.ack}, but node "
                f"{self.node_id} has only sent up to {version}"
            )
        if m.carries_data and m.seq > recv_version + SEQ_WINDOW:
            raise OutOfWindowError(
                f"message from {m.sender} on object {oid} carries version {m.seq}, more than "
                f"{SEQ_WINDOW} ahead of the {recv_version} node {self.node_id} holds: dropped"
            )
        advance = m.carries_data and m.seq > recv_version
        if advance and m.base > recv_version:
            raise WireFormatError(
                f"message from {m.sender} on object {oid} is relative to version {m.base}, but "
                f"node {self.node_id} holds {recv_version} of that stream "
                f"(it never acknowledged {m.base})"
            )
        if obj is None and not m.carries_data:
            return False  # an ack for an object never seen: nothing to track
        if obj is None:
            self._check_capacity(oid)
        # ---- all checks passed: commit
        if obj is None:
            obj = self._object(oid)
            st = obj.streams[m.sender]
        assert st is not None
        st.on_ack(m.ack)
        if m.carries_data:
            st.ack_due = True
        if not advance:
            return False
        di, yi = m.data_idx, m.y_idx
        if st.kind == "channel":
            _k.apply_channel(
                di, m.data_val, yi, m.y_val, st.recv_data, st.recv_y,
                obj.t_data, obj.t_y, obj.profile.data, obj.profile.y,
            )  # fmt: skip
            obj.profile.mark_modified()  # written in place: its observation statistics go
            for peer, other in obj.streams.items():
                if peer != m.sender:
                    other.mark_dirty(di, yi)
        else:
            _k.apply_ci(di, m.data_val, yi, m.y_val, st.recv_data, st.recv_y)
        st.recv_version = m.seq
        self._after_update(oid)
        return True

    def _check_entries(self, m: Message, oid: int) -> None:
        """Indices sorted and in range, values finite, matrix entries symmetric, diagonal >= 0."""
        code, k = _k.check_entries(
            m.data_idx, m.data_val, m.y_idx, m.y_val, self.nnz, self.size,
            self._tpos, self._is_diag, SYM_RTOL,
        )  # fmt: skip
        if code == _k.OK:
            return
        where = f"message from {m.sender} on object {oid}"
        if code in (_k.BAD_DATA_ORDER, _k.BAD_Y_ORDER):
            name, idx = ("data", m.data_idx) if code == _k.BAD_DATA_ORDER else ("y", m.y_idx)
            raise WireFormatError(
                f"{where}: {name} indices must be non-negative and strictly increasing; "
                f"entry {k} is {int(idx[k])} after {int(idx[k - 1]) if k else 'the start'}"
            )
        if code == _k.BAD_DATA_RANGE:
            raise WireFormatError(
                f"{where}: data index {int(m.data_idx[k])} (entry {k}) is outside the pattern "
                f"[0, {self.nnz})"
            )
        if code == _k.BAD_Y_RANGE:
            raise WireFormatError(
                f"{where}: y index {int(m.y_idx[k])} (entry {k}) is outside [0, {self.size})"
            )
        if code in (_k.NON_FINITE_DATA, _k.NON_FINITE_Y):
            val = m.data_val if code == _k.NON_FINITE_DATA else m.y_val
            raise WireFormatError(f"{where} carries a non-finite value {val[k]!r} (entry {k})")
        p = int(m.data_idx[k])
        if code == _k.NO_TRANSPOSE:
            raise WireFormatError(
                f"{where}: pattern entry {p} comes without its transposed entry "
                f"{int(self._tpos[p])}"
            )
        if code == _k.ASYMMETRIC:
            j = int(np.searchsorted(m.data_idx, self._tpos[p]))
            raise WireFormatError(
                f"{where}: information matrix not symmetric at pattern entry {p} (value "
                f"{m.data_val[k]!r}, transposed {m.data_val[j]!r})"
            )
        raise WireFormatError(
            f"{where}: negative diagonal information {m.data_val[k]!r} at pattern entry {p}; "
            "expected >= 0"
        )

    # ---------------------------------------------------------------- reading
    def profile(self, object_id: int) -> AngularProfile:
        """The node's tree-fused profile of ``object_id`` (prior + T), a copy."""
        return self._get(object_id).profile.copy()

    def information(self, object_id: int) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """``(data (nnz,), y (size,))`` of the tree-fused profile, prior included (copies)."""
        p = self._get(object_id).profile
        return np.array(p.data, copy=True), np.array(p.y, copy=True)

    def ci_state(
        self, object_id: int, peer: int
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]] | None:
        """The latest observation information received over the CI link from ``peer``."""
        obj = self._get(object_id)
        st = obj.streams.get(int(peer))
        if st is None or st.kind != "ci":
            raise UnknownSenderError(f"node {self.node_id} has no CI link to {peer}")
        if st.recv_version == 0:
            return None
        return st.recv_data.copy(), st.recv_y.copy()

    def fused_profile(self, object_id: int) -> tuple[AngularProfile, list[CIResult]]:
        """The profile with every CI neighbour's state fused in by covariance intersection.

        The tree state is intersected in turn with each CI peer's latest state (sorted by peer
        id): ``Y = w Ya + (1 - w) Yb``, ``w`` maximising ``log det Y``. Without CI links (or
        before any CI state arrived) this is the tree profile.
        """
        obj = self._get(object_id)
        prof = obj.profile.copy()
        prior = np.asarray(self._template.prior_data)
        a_data, a_y = obj.t_data.copy(), obj.t_y.copy()
        results: list[CIResult] = []
        for peer in sorted(obj.streams):
            st = obj.streams[peer]
            if st.kind != "ci" or st.recv_version == 0:
                continue
            res = ci_fuse(prof, prior, a_data, a_y, st.recv_data, st.recv_y, tol=self.ci_tol)
            results.append(res)
            a_data, a_y = res.obs_data, res.obs_y
        if results:
            prof.add_information(a_data - obj.t_data, a_y - obj.t_y)
        return prof, results

    def estimate(self, object_id: int):
        """Estimate (mean, marginal variance, log det) of the fused profile of ``object_id``.

        Raises
        ------
        UnknownObjectError
            No information on ``object_id`` yet.
        fusion.errors.NotObservableError
            The information matrix is singular.
        """
        prof, _ = self.fused_profile(object_id)
        return prof.estimate()

    def __repr__(self) -> str:
        return (
            f"FusionNode(id={self.node_id}, N={self.mesh.N}, n={self.n}, links={self._links}, "
            f"objects={self.object_ids})"
        )
