"""Network topology of fusion nodes: channel-filter links must form a tree (forest).

Channel filters are exact only when there is one path between any two nodes. A cycle of
channel links would let information come back around and be counted twice, so it is refused
with an error that names the cycle. A link declared ``"ci"`` (covariance intersection) may
close a cycle: it never claims to know what is common, and it fuses conservatively.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

from fusion.ddf.errors import TopologyError

LINK_KINDS = ("channel", "ci")


@dataclass(frozen=True)
class Link:
    """An undirected link between two nodes.

    Attributes
    ----------
    a, b : int
        Node ids, ``a < b``.
    kind : str
        ``"channel"`` (channel filter, exact on trees) or ``"ci"`` (covariance intersection).
    """

    a: int
    b: int
    kind: str = "channel"


class Topology:
    """A validated set of nodes and links.

    Parameters
    ----------
    nodes : iterable of int
        Node ids (non-negative, unique).
    links : iterable of (a, b) or (a, b, kind)
        Undirected links; ``kind`` is ``"channel"`` (default) or ``"ci"``.

    Raises
    ------
    TopologyError
        A self link, a duplicate link, a link to an unknown node, an unknown kind, or a cycle
        of channel links (the message names the cycle, e.g. ``0 -> 1 -> 2 -> 0``).
    """

    def __init__(self, nodes: Iterable[int], links: Iterable[tuple]) -> None:
        node_list = [int(v) for v in nodes]
        if len(set(node_list)) != len(node_list):
            dup = sorted({v for v in node_list if node_list.count(v) > 1})
            raise TopologyError(f"topology nodes must be unique; repeated: {dup}")
        for v in node_list:
            if v < 0 or v > 2**32 - 1:
                raise TopologyError(f"topology node id {v} is outside uint32")
        self._nodes = tuple(sorted(node_list))
        known = set(self._nodes)
        parent = {v: v for v in self._nodes}
        adj: dict[int, list[int]] = {v: [] for v in self._nodes}
        seen: set[tuple[int, int]] = set()
        out: list[Link] = []
        for k, spec in enumerate(links):
            spec = tuple(spec)
            if len(spec) not in (2, 3):
                raise TopologyError(f"link {k} = {spec!r}; expected (a, b) or (a, b, kind)")
            a, b = int(spec[0]), int(spec[1])
            kind = spec[2] if len(spec) == 3 else "channel"
            if kind not in LINK_KINDS:
                raise TopologyError(
                    f"link {k} ({a}, {b}) kind {kind!r}; expected one of {LINK_KINDS}"
                )
            for v in (a, b):
                if v not in known:
                    raise TopologyError(
                        f"link {k} ({a}, {b}) names unknown node {v}; nodes: {self._nodes}"
                    )
            if a == b:
                raise TopologyError(f"link {k} is a self link on node {a}")
            a, b = min(a, b), max(a, b)
            if (a, b) in seen:
                raise TopologyError(f"link {k} ({a}, {b}) is given twice")
            seen.add((a, b))
            if kind == "channel":
                ra, rb = _find(parent, a), _find(parent, b)
                if ra == rb:
                    path = _path(adj, a, b)
                    cycle = " -> ".join(str(v) for v in [*path, a])
                    raise TopologyError(
                        f"channel link {k} ({a}, {b}) closes the cycle {cycle}; channel filters "
                        "need a tree. Remove a link or declare one of them kind='ci'",
                        cycle=(*path, a),
                    )
                parent[ra] = rb
                adj[a].append(b)
                adj[b].append(a)
            out.append(Link(a, b, kind))
        self._links = tuple(out)

    @property
    def nodes(self) -> tuple[int, ...]:
        """Node ids, sorted."""
        return self._nodes

    @property
    def links(self) -> tuple[Link, ...]:
        """Links in the order given."""
        return self._links

    def neighbours(self, node: int, kind: str | None = None) -> dict[int, str]:
        """Neighbours of ``node`` mapped to the link kind (optionally only one kind)."""
        if node not in self._nodes:
            raise TopologyError(f"node {node} is not in the topology; nodes: {self._nodes}")
        res: dict[int, str] = {}
        for ln in self._links:
            if kind is not None and ln.kind != kind:
                continue
            if ln.a == node:
                res[ln.b] = ln.kind
            elif ln.b == node:
                res[ln.a] = ln.kind
        return res

    @classmethod
    def chain(cls, n: int) -> Topology:
        """``0 - 1 - ... - (n-1)``."""
        return cls(range(n), [(i, i + 1) for i in range(n - 1)])

    @classmethod
    def star(cls, n: int) -> Topology:
        """Node 0 linked to every other node."""
        return cls(range(n), [(0, i) for i in range(1, n)])

    @classmethod
    def random_tree(cls, n: int, rng) -> Topology:
        """A uniformly random recursive tree on ``n`` nodes (node i links to a random j < i)."""
        return cls(range(n), [(int(rng.integers(0, i)), i) for i in range(1, n)])

    def __repr__(self) -> str:
        links = [(ln.a, ln.b, ln.kind) for ln in self._links]
        return f"Topology(nodes={list(self._nodes)}, links={links})"


def _find(parent: dict[int, int], v: int) -> int:
    while parent[v] != v:
        parent[v] = parent[parent[v]]
        v = parent[v]
    return v


def _path(adj: dict[int, list[int]], a: int, b: int) -> list[int]:
    """Nodes on the unique tree path from ``a`` to ``b`` (both included)."""
    prev = {a: a}
    stack = [a]
    while stack:
        v = stack.pop()
        if v == b:
            break
        for w in adj[v]:
            if w not in prev:
                prev[w] = v
                stack.append(w)
    path = [b]
    while path[-1] != a:
        path.append(prev[path[-1]])
    return path[::-1]
