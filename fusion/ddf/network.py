"""In-process network model on a simulated clock (discrete events), deterministic for a seed.

Each directed link has a :class:`LinkModel`: latency, uniform jitter, bandwidth (FIFO
serialisation per direction), loss probability, duplication probability, reordering (an extra
delay with some probability) and scheduled outages. :meth:`Network.partition` takes a set of
nodes off the rest for a time window. Every message travels as bytes through
:mod:`fusion.ddf.wire`.

The clock advances from event to event (a priority queue ordered by time, ties by insertion
order). Nodes are polled for their outbox every ``tick_s`` simulated seconds; delivered
messages are applied at their arrival time. All randomness comes from the one
``numpy.random.Generator`` passed in, drawn in a fixed order, so a seed fixes the run.

With a ``key`` (:func:`fusion.ddf.load_key`) every message travels sealed with its HMAC-SHA256
tag (32 bytes more on the link, counted in the bandwidth) and is checked before decoding, as
over a real radio (:mod:`fusion.ddf.auth`). :meth:`Network.inject` puts arbitrary bytes on a
link (what anyone in radio range could send); what the receiver refuses is counted in
:class:`NetworkStats` (``auth_refused`` before decoding, ``refused`` by the node).
"""

from __future__ import annotations

import heapq
import itertools
import math
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field

import numpy as np

from fusion.ddf.auth import Authenticator
from fusion.ddf.errors import AuthenticationError, TopologyError
from fusion.ddf.node import FusionNode
from fusion.ddf.topology import Topology
from fusion.errors import FusionError, FusionValueError


@dataclass(frozen=True)
class LinkModel:
    """Behaviour of one direction of a link.

    Attributes
    ----------
    latency_s : float
        Fixed propagation delay (s).
    jitter_s : float
        Extra delay drawn uniformly in [0, jitter_s] per message (s); reorders messages
        sent closer together than the jitter.
    bandwidth_bps : float
        Bits per second; each message occupies the link for ``8 * bytes / bandwidth`` s, in
        FIFO order (``inf``: no serialisation delay).
    loss : float
        Probability that a message is dropped.
    duplicate : float
        Probability that a delivered message is delivered a second time (own jitter).
    reorder : float
        Probability that a message is held back by an extra ``reorder_delay_s``.
    reorder_delay_s : float
    outages : tuple of (t0, t1)
        Windows ``[t0, t1)`` in which the link drops everything sent or arriving.
    queue_s : float
        Drop-tail limit of the send queue: a message that would wait longer than this for the
        link (bandwidth backlog) is dropped, as a router would.
    """

    latency_s: float = 0.01
    jitter_s: float = 0.0
    bandwidth_bps: float = math.inf
    loss: float = 0.0
    duplicate: float = 0.0
    reorder: float = 0.0
    reorder_delay_s: float = 0.0
    outages: tuple[tuple[float, float], ...] = ()
    queue_s: float = 1.0

    def __post_init__(self) -> None:
        for name in ("latency_s", "jitter_s", "reorder_delay_s", "queue_s"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise FusionValueError(f"LinkModel.{name}={v}; expected a finite value >= 0")
        if not self.bandwidth_bps > 0:
            raise FusionValueError(f"LinkModel.bandwidth_bps={self.bandwidth_bps}; expected > 0")
        for name in ("loss", "duplicate", "reorder"):
            v = getattr(self, name)
            if not 0.0 <= v <= 1.0:
                raise FusionValueError(f"LinkModel.{name}={v}; expected a probability in [0, 1]")
        for k, w in enumerate(self.outages):
            if len(w) != 2 or not w[0] <= w[1]:
                raise FusionValueError(
                    f"LinkModel.outages[{k}]={w!r}; expected (t0, t1) with t0 <= t1"
                )

    def down(self, t: float) -> bool:
        """True if ``t`` falls in an outage window."""
        return any(t0 <= t < t1 for t0, t1 in self.outages)


@dataclass
class NetworkStats:
    """Counters of a :class:`Network` run."""

    sent: int = 0
    delivered: int = 0
    lost: int = 0
    duplicated: int = 0
    queue_drops: int = 0
    bytes_sent: int = 0
    per_link_bytes: dict[tuple[int, int], int] = field(default_factory=dict)
    injected: int = 0
    auth_refused: int = 0
    refused: int = 0


class Network:
    """Simulated network of :class:`FusionNode` objects.

    Parameters
    ----------
    nodes : mapping of int to FusionNode
        Nodes by id (their links must match ``topology``).
    topology : Topology
    rng : numpy.random.Generator
        The only source of randomness.
    link : LinkModel
        Default model of every link direction.
    link_models : mapping of (src, dst) to LinkModel, optional
        Per-direction overrides.
    tick_s : float
        Outbox polling period (s).
    key : bytes, optional
        Shared link key: authenticate every message with HMAC-SHA256 (module notes).
    """

    def __init__(
        self,
        nodes: Mapping[int, FusionNode],
        topology: Topology,
        rng: np.random.Generator,
        link: LinkModel | None = None,
        link_models: Mapping[tuple[int, int], LinkModel] | None = None,
        tick_s: float = 0.01,
        key: bytes | None = None,
    ) -> None:
        self._auth = None if key is None else Authenticator(key)
        if not (math.isfinite(tick_s) and tick_s > 0):
            raise FusionValueError(f"tick_s={tick_s}; expected a finite value > 0")
        if set(nodes) != set(topology.nodes):
            raise TopologyError(
                f"network nodes {sorted(nodes)} differ from the topology's {list(topology.nodes)}"
            )
        for v, node in nodes.items():
            want = topology.neighbours(v)
            if node.node_id != v or node.links != want:
                raise TopologyError(
                    f"node {v} (id {node.node_id}) has links {node.links}; "
                    f"the topology gives {want}"
                )
        self.nodes = dict(nodes)
        self.topology = topology
        self.rng = rng
        self.tick_s = float(tick_s)
        default = link or LinkModel()
        self._models: dict[tuple[int, int], LinkModel] = {}
        for ln in topology.links:
            for s, d in ((ln.a, ln.b), (ln.b, ln.a)):
                self._models[(s, d)] = default
        for key, m in (link_models or {}).items():
            if key not in self._models:
                raise TopologyError(f"link_models key {key} is not a link of the topology")
            self._models[key] = m
        self._busy: dict[tuple[int, int], float] = dict.fromkeys(self._models, 0.0)
        self._partitions: list[tuple[float, float, frozenset[int]]] = []
        self._queue: list[tuple[float, int, str, object]] = []
        self._counter = itertools.count()
        self._in_flight = 0
        self._user_events = 0
        self.now = 0.0
        self.stats = NetworkStats()
        self._next_tick = 0.0

    # ---------------------------------------------------------------- scheduling
    def link_model(self, src: int, dst: int) -> LinkModel:
        """The model of direction ``src -> dst``."""
        return self._models[(src, dst)]

    def partition(self, t0: float, t1: float, group: Iterable[int]) -> None:
        """Cut every link between ``group`` and the other nodes during ``[t0, t1)``."""
        g = frozenset(int(v) for v in group)
        unknown = g - set(self.nodes)
        if unknown:
            raise TopologyError(f"partition names unknown nodes {sorted(unknown)}")
        if not t0 <= t1:
            raise FusionValueError(f"partition window ({t0}, {t1}) needs t0 <= t1")
        self._partitions.append((float(t0), float(t1), g))

    def schedule(self, t: float, fn: Callable[[], None]) -> None:
        """Call ``fn()`` at simulated time ``t`` (e.g. to inject observations)."""
        if t < self.now:
            raise FusionValueError(f"cannot schedule at t={t} < now={self.now}")
        self._user_events += 1
        heapq.heappush(self._queue, (float(t), next(self._counter), "user", fn))

    def _down(self, s: int, d: int, t: float) -> bool:
        if self._models[(s, d)].down(t):
            return True
        return any(t0 <= t < t1 and ((s in g) != (d in g)) for t0, t1, g in self._partitions)

    # ---------------------------------------------------------------- transport
    def _transmit(self, data: bytes, s: int, d: int) -> None:
        m = self._models[(s, d)]
        rng = self.rng
        self.stats.sent += 1
        self.stats.bytes_sent += len(data)
        self.stats.per_link_bytes[(s, d)] = self.stats.per_link_bytes.get((s, d), 0) + len(data)
        u = rng.random(5)  # fixed number of draws per message: loss, jitter, reorder, dup, jitter2
        start = max(self.now, self._busy[(s, d)])
        if start - self.now > m.queue_s:  # drop-tail: the link's queue is full
            self.stats.lost += 1
            self.stats.queue_drops += 1
            return
        done = start + (0.0 if math.isinf(m.bandwidth_bps) else 8.0 * len(data) / m.bandwidth_bps)
        self._busy[(s, d)] = done
        if self._down(s, d, self.now) or u[0] < m.loss:
            self.stats.lost += 1
            return
        t = done + m.latency_s + m.jitter_s * u[1]
        if u[2] < m.reorder:
            t += m.reorder_delay_s
        self._push_delivery(t, s, d, data)
        if u[3] < m.duplicate:
            self.stats.duplicated += 1
            self._push_delivery(done + m.latency_s + m.jitter_s * u[4], s, d, data)

    def _push_delivery(self, t: float, s: int, d: int, data: bytes) -> None:
        self._in_flight += 1
        heapq.heappush(self._queue, (t, next(self._counter), "deliver", (s, d, data)))

    def _poll(self) -> None:
        for v in sorted(self.nodes):
            for msg in self.nodes[v].outbox(self.now):
                raw = msg.to_bytes()
                self._transmit(raw if self._auth is None else self._auth.seal(raw), v,
                               msg.receiver)

    def inject(self, t: float, src: int, dst: int, data: bytes) -> None:
        """Deliver raw ``data`` to node ``dst`` at time ``t`` as if sent over link ``src -> dst``.

        No loss or delay is applied: this is traffic from a third party in radio range (tests
        of forged or replayed datagrams). It is authenticated and decoded as any other.
        """
        if (src, dst) not in self._models:
            raise TopologyError(f"inject: ({src}, {dst}) is not a link of the topology")
        if t < self.now:
            raise FusionValueError(f"cannot inject at t={t} < now={self.now}")
        self.stats.injected += 1
        self._push_delivery(float(t), src, dst, bytes(data))

    def _deliver(self, d: int, data: bytes) -> None:
        if self._auth is not None:
            try:
                data = self._auth.open(data)  # type: ignore[assignment]
            except AuthenticationError:
                self.stats.auth_refused += 1
                return
        try:
            self.nodes[d].receive(data)
        except FusionError:  # a radio does not crash on input: counted (and by the node)
            self.stats.refused += 1

    # -------------------------------------------------------------------- running
    def quiet(self) -> bool:
        """No message in flight, no scheduled event, and no node with anything to send."""
        return (
            self._in_flight == 0
            and self._user_events == 0
            and not any(n.has_pending() for n in self.nodes.values())
        )

    def step(self) -> None:
        """Process the next event (a poll tick, a delivery or a scheduled call)."""
        if self._queue and self._queue[0][0] < self._next_tick:
            t, _, kind, payload = heapq.heappop(self._queue)
            self.now = max(self.now, t)
            if kind == "deliver":
                self._in_flight -= 1
                s, d, data = payload  # type: ignore[misc]
                if self._down(s, d, self.now):
                    self.stats.lost += 1
                    return
                self.stats.delivered += 1
                self._deliver(d, data)
            else:
                self._user_events -= 1
                payload()  # type: ignore[operator]
            return
        self.now = max(self.now, self._next_tick)
        self._next_tick += self.tick_s
        self._poll()

    def run(self, until: float) -> None:
        """Advance the clock to ``until`` (s)."""
        while True:
            nxt = min(self._next_tick, self._queue[0][0]) if self._queue else self._next_tick
            if nxt > until:
                break
            self.step()
        self.now = max(self.now, until)

    def run_until_quiet(self, max_time: float) -> float:
        """Run until :meth:`quiet` (checked after every event); return the time it happened.

        Raises
        ------
        FusionValueError
            Not quiet by ``max_time`` simulated seconds.
        """
        while not self.quiet():
            if self.now > max_time:
                raise FusionValueError(
                    f"network not quiet by t={max_time} s: {self._in_flight} messages in flight, "
                    f"pending nodes {[v for v, n in self.nodes.items() if n.has_pending()]}"
                )
            self.step()
        return self.now
