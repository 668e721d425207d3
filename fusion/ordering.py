"""Fill-reducing orderings for the node graph of an angular profile.

The sparsity pattern of the information matrix never changes (observations touch only the node
diagonal blocks and the mesh edges), so one ordering serves every factorisation.  Two nested
dissection variants are provided:

* geometric: each subset of nodes is split at the median of its projection on the subset's
  principal axis (node coordinates, e.g. unit viewing directions);
* graph: the same, but the key is the breadth-first distance from a pseudo-peripheral node of the
  subset (no coordinates needed).

The separator of a split is the smaller of the two boundary layers (nodes of one half that have a
neighbour in the other half).  Nested dissection orders each half recursively, then the separator.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import breadth_first_order, shortest_path

from fusion.errors import FusionValueError

__all__ = ["adjacency_from_pattern", "nested_dissection"]

_LEAF = 24
_MULTI = 400  # subsets at least this large try several split directions
_ANGLES = (np.pi / 4, np.pi / 2, 3 * np.pi / 4)


def adjacency_from_pattern(
    indptr: np.ndarray, indices: np.ndarray, size: int, n: int = 1
) -> sp.csr_matrix:
    """Node adjacency graph (no self loops) of a node-major block pattern.

    Parameters
    ----------
    indptr : (size+1,) int
        CSC column pointers of the scalar pattern.
    indices : (nnz,) int
        CSC row indices of the scalar pattern.
    size : int
        Number of scalar unknowns, ``N*n``.
    n : int
        Block size (state dimension per node).

    Returns
    -------
    scipy.sparse.csr_matrix
        (N, N) symmetric 0/1 adjacency of the nodes.
    """
    N = size // n
    cols = np.repeat(np.arange(size, dtype=np.int64), np.diff(indptr)) // n
    rows = np.asarray(indices, dtype=np.int64) // n
    off = rows != cols
    g = sp.coo_matrix(
        (np.ones(int(off.sum()), dtype=np.int8), (rows[off], cols[off])), shape=(N, N)
    ).tocsr()
    g = ((g + g.T) > 0).astype(np.int8).tocsr()
    g.sort_indices()
    return g


def _boundary(graph: sp.csr_matrix, side: np.ndarray, label: np.ndarray, other: int) -> np.ndarray:
    """Nodes of ``side`` having at least one neighbour whose label is ``other``."""
    indptr = graph.indptr
    starts = indptr[side]
    counts = indptr[side + 1] - starts
    if counts.sum() == 0:
        return side[:0]
    owner = np.repeat(np.arange(side.size), counts)
    offs = np.arange(counts.sum()) - np.repeat(np.cumsum(counts) - counts, counts)
    nbr = graph.indices[np.repeat(starts, counts) + offs]
    hit = np.zeros(side.size, dtype=bool)
    hit[owner[label[nbr] == other]] = True
    return side[hit]


def _geometric_keys(xyz: np.ndarray, subset: np.ndarray, graph: sp.csr_matrix) -> list[np.ndarray]:
    """Projections on the principal axis and on directions in the two main principal axes."""
    x = xyz[subset]
    x = x - x.mean(axis=0)
    _, vec = np.linalg.eigh(x.T @ x)
    a, b = vec[:, -1], vec[:, -2]
    if subset.size < _MULTI:
        return [x @ a]
    dirs = [a] + [np.cos(t) * a + np.sin(t) * b for t in _ANGLES]
    return [x @ d for d in dirs]


def _graph_keys(
    xyz: np.ndarray | None, subset: np.ndarray, graph: sp.csr_matrix
) -> list[np.ndarray]:
    sub = graph[subset][:, subset]
    start = 0
    for _ in range(2):  # pseudo-peripheral node by repeated BFS
        order = breadth_first_order(sub, start, directed=False, return_predecessors=False)
        start = int(order[-1])
    dist = shortest_path(sub, indices=start, unweighted=True, directed=False)
    dist = np.where(np.isfinite(dist), dist, dist[np.isfinite(dist)].max() + 1.0)
    return [dist]


def nested_dissection(graph: sp.csr_matrix, xyz: np.ndarray | None = None) -> np.ndarray:
    """Nested-dissection elimination order of a node graph.

    Parameters
    ----------
    graph : scipy.sparse.csr_matrix
        (N, N) symmetric adjacency of the nodes (the diagonal is ignored).
    xyz : (N, d) float, optional
        Node coordinates.  When given, splits are geometric (median plane orthogonal to the
        principal axis of the subset); otherwise breadth-first level sets are used.

    Returns
    -------
    (N,) int64
        ``order[k]`` is the node eliminated k-th (a permutation of ``range(N)``).
    """
    N = graph.shape[0]
    if xyz is not None:
        xyz = np.asarray(xyz, dtype=np.float64)
        if xyz.ndim != 2 or xyz.shape[0] != N or not np.all(np.isfinite(xyz)):
            raise FusionValueError(
                f"node_xyz: expected a finite ({N}, d) array, got shape {xyz.shape}"
            )
        keyfun = _geometric_keys
    else:
        keyfun = _graph_keys
    graph = graph.tocsr()
    label = np.full(N, -1, dtype=np.int8)
    out = np.empty(N, dtype=np.int64)
    # Explicit stack; each task fills out[lo:lo+len(subset)].  Halves first, separator last.
    stack: list[tuple[np.ndarray, int]] = [(np.arange(N, dtype=np.int64), 0)]
    while stack:
        subset, lo = stack.pop()
        m = subset.size
        if m <= _LEAF:
            out[lo : lo + m] = subset
            continue
        best = None
        for key in keyfun(xyz, subset, graph):
            order = np.argsort(key, kind="stable")
            lft = subset[order[: m // 2]]
            rgt = subset[order[m // 2 :]]
            label[lft] = 0
            label[rgt] = 1
            sep_l = _boundary(graph, lft, label, 1)
            sep_r = _boundary(graph, rgt, label, 0)
            label[subset] = -1
            if sep_l.size <= sep_r.size:
                cand = (sep_l.size, np.setdiff1d(lft, sep_l, assume_unique=True), rgt, sep_l)
            else:
                cand = (sep_r.size, lft, np.setdiff1d(rgt, sep_r, assume_unique=True), sep_r)
            if best is None or cand[0] < best[0]:
                best = cand
        _, left, right, sep = best
        if left.size == 0 or right.size == 0:  # degenerate split (e.g. a clique): stop here
            out[lo : lo + m] = subset
            continue
        out[lo + m - sep.size : lo + m] = sep
        stack.append((left, lo))
        stack.append((right, lo + left.size))
    return out
