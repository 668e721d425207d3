"""The fixed sparsity pattern of a profile's information matrix, and where each entry lives.

The information matrix ``Y`` of an angular profile over a mesh with ``N`` nodes and state dimension
``n`` per node has size ``N n`` (node-major: state index ``node * n + component``). Its pattern is
fixed for the life of the profile: the ``n x n`` diagonal block of every node and the two ``n x n``
blocks of every mesh edge. Node observations add to diagonal blocks; barycentric observations add
to the blocks among a triangle's (or ring segment's) nodes, whose pairs are mesh edges. Every
update therefore writes into a precomputed position of the CSC ``data`` array: no reassembly.

CSC layout (sorted row indices). With the node-level pattern ``(nindptr, nindices)`` and
``cnt_b = nindptr[b+1] - nindptr[b]``, column ``b n + c`` holds, for each node ``a`` of node column
``b`` in order, rows ``a n .. a n + n - 1``; the entry of node block ``k`` (rank
``k - nindptr[b]`` in its column) at ``(r, c)`` sits at data position
``n^2 nindptr[b] + c cnt_b n + (k - nindptr[b]) n + r``.
"""

from __future__ import annotations

from functools import cached_property

import numpy as np
from numpy.typing import NDArray
from scipy.sparse import csc_matrix

from fusion.mesh import Mesh


class ProfilePattern:
    """Pattern and position tables for one ``(mesh, n)``; shared by every profile on them.

    Parameters
    ----------
    mesh : Mesh
    n : int
        State dimension per node.

    Attributes
    ----------
    indptr : (N n + 1,) int64
    indices : (nnz,) int32
        The CSC pattern (read-only).
    nnz : int
        ``n^2 (N + 2E)``.
    """

    def __init__(self, mesh: Mesh, n: int) -> None:
        self.mesh = mesh
        self.n = n
        big_n = mesh.N
        e = mesh.edges
        rows = np.concatenate([np.arange(big_n), e[:, 0], e[:, 1]])
        cols = np.concatenate([np.arange(big_n), e[:, 1], e[:, 0]])
        order = np.lexsort((rows, cols))
        self._keys = cols[order] * big_n + rows[order]  # sorted: node-level CSC order
        nrows = rows[order]
        counts = np.bincount(cols, minlength=big_n)
        nindptr = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
        self.node_indptr = nindptr
        self.node_indices = nrows
        # expanded pattern
        col_cnt = np.repeat(counts * n, n)  # entries in each expanded column
        self.indptr = np.concatenate([[0], np.cumsum(col_cnt)]).astype(np.int64)
        blk_rows = (nrows[:, None] * n + np.arange(n)).reshape(-1)  # per node column, rows
        # for each expanded column b n + c, rows are the rows of node column b, expanded
        for_cols = np.repeat(np.arange(big_n), n)
        starts = nindptr[for_cols] * n
        stops = nindptr[for_cols + 1] * n
        idx = _ranges(starts, stops)
        self.indices = blk_rows[idx].astype(np.int32)
        self.nnz = int(self.indptr[-1])
        for a in (self.indptr, self.indices, self.node_indptr, self.node_indices):
            a.setflags(write=False)

    # ----------------------------------------------------------- lookup
    def node_block(self, row: NDArray, col: NDArray) -> NDArray[np.int64]:
        """Node-level block index of ``(row, col)`` node pairs (any shape, must be in pattern)."""
        key = np.asarray(col, dtype=np.int64) * self.mesh.N + np.asarray(row, dtype=np.int64)
        k = np.searchsorted(self._keys, key)
        k = np.minimum(k, len(self._keys) - 1)
        if not np.array_equal(self._keys[k], key):
            bad = np.flatnonzero((self._keys[k] != key).ravel())[0]
            raise KeyError(f"node pair ({np.ravel(row)[bad]}, {np.ravel(col)[bad]}) not in pattern")
        return k

    def positions(self, blocks: NDArray, cols: NDArray) -> NDArray[np.int64]:
        """Data positions of node blocks.

        Parameters
        ----------
        blocks : (...) int
            Node-level block indices.
        cols : (...) int
            The node column of each block.

        Returns
        -------
        (..., n, n) int64
            ``out[..., r, c]`` is the position of the block's entry ``(r, c)``.
        """
        n = self.n
        nind = self.node_indptr
        cnt = nind[cols + 1] - nind[cols]
        base = n * n * nind[cols] + (blocks - nind[cols]) * n
        r = np.arange(n)
        return (
            base[..., None, None]
            + r[:, None]
            + (np.arange(n)[None, :] * (cnt * n)[..., None, None])
        ).astype(np.int64)

    @cached_property
    def diag_pos(self) -> NDArray[np.int64]:
        """(N, n, n) data positions of each node's diagonal block."""
        a = np.arange(self.mesh.N)
        out = self.positions(self.node_block(a, a), a)
        out.setflags(write=False)
        return out

    @cached_property
    def edge_pos(self) -> tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.int64],
                                NDArray[np.int64]]:
        """Data positions (E, n, n) of the blocks ``(i,i)``, ``(j,j)``, ``(i,j)``, ``(j,i)``."""
        i, j = self.mesh.edges[:, 0], self.mesh.edges[:, 1]
        out = (
            self.diag_pos[i],
            self.diag_pos[j],
            self.positions(self.node_block(i, j), j),
            self.positions(self.node_block(j, i), i),
        )
        for a in out:
            a.setflags(write=False)
        return out

    @cached_property
    def cell_pos(self) -> NDArray[np.int64]:
        """(C, k, k, n, n) data positions of the blocks among each cell's nodes."""
        cells = self.mesh.cells
        rows = cells[:, :, None]
        cols = cells[:, None, :]
        rows, cols = np.broadcast_arrays(rows, cols)
        out = self.positions(self.node_block(rows, cols), cols)
        out.setflags(write=False)
        return out

    @cached_property
    def transpose_map(self) -> tuple[NDArray[np.int64], NDArray[np.bool_]]:
        """Position of the transposed entry of every pattern entry, and which are diagonal.

        Returns
        -------
        tpos : (nnz,) int64
            ``data[tpos[k]]`` is the entry ``(c, r)`` of the entry ``k`` at ``(r, c)``.
        is_diag : (nnz,) bool
        """
        size = self.mesh.N * self.n
        rows = np.asarray(self.indices, dtype=np.int64)
        cols = np.repeat(np.arange(size, dtype=np.int64), np.diff(self.indptr))
        keys = cols * size + rows  # sorted: CSC with sorted row indices
        tpos = np.searchsorted(keys, rows * size + cols)
        is_diag = rows == cols
        for a in (tpos, is_diag):
            a.setflags(write=False)
        return tpos, is_diag

    def csc(self, data: NDArray[np.float64]) -> csc_matrix:
        """The matrix with this pattern and ``data`` (no copy of the pattern arrays)."""
        size = self.mesh.N * self.n
        m = csc_matrix((data, self.indices, self.indptr), shape=(size, size))
        m.has_sorted_indices = True
        return m

    @cached_property
    def recovery(self):
        """The symbolic factorisation shared by every recovery on this pattern (lazy)."""
        from fusion.recovery import SparseRecovery

        return SparseRecovery(self.indptr, self.indices, self.n, node_xyz=self.mesh.nodes)


def _ranges(starts: NDArray, stops: NDArray) -> NDArray[np.int64]:
    """Concatenation of ``arange(s, t)`` for each pair, vectorised."""
    lens = stops - starts
    total = int(lens.sum())
    if total == 0:
        return np.zeros(0, dtype=np.int64)
    offs = np.repeat(starts - np.concatenate([[0], np.cumsum(lens)[:-1]]), lens)
    return np.arange(total) + offs


def pattern_for(mesh: Mesh, n: int) -> ProfilePattern:
    """The :class:`ProfilePattern` of ``(mesh, n)``, built once and kept on the mesh instance."""
    cache = mesh.__dict__.setdefault("_pattern_cache", {})
    if n not in cache:
        cache[n] = ProfilePattern(mesh, n)
    return cache[n]
