"""Numba kernels of a sparse Cholesky factorisation ``A = L L^T`` (simplicial and supernodal).

All kernels work on an already permuted, structurally symmetric CSC pattern with sorted row
indices.  ``L`` is stored column by column, the diagonal first in each column and the
off-diagonal rows in increasing order.  The symbolic phase (elimination tree, row and column
structure of ``L``) runs once per pattern.  Two numeric phases write the same ``L``: a
left-looking column factorisation that walks the precomputed row structure
(:func:`numeric_cholesky`), and a left-looking supernodal one on dense row-major blocks
(:func:`supernodal_cholesky`, the default).

These are internal kernels used by :mod:`fusion.recovery`; they do not validate their input.
"""

from __future__ import annotations

import numba as nb
import numpy as np

__all__ = [
    "etree",
    "locate",
    "numeric_cholesky",
    "solve_lower",
    "solve_lower_transpose",
    "supernodal_cholesky",
    "supernodal_symbolic",
    "symbolic_cholesky",
]


@nb.njit(cache=True, nogil=True)
def etree(Ap: np.ndarray, Ai: np.ndarray, n: int) -> np.ndarray:
    """Elimination tree (Liu's algorithm with path compression).

    Parameters
    ----------
    Ap, Ai : (n+1,), (nnz,) int64
        CSC pattern of the symmetric matrix (both triangles may be present).
    n : int
        Order.

    Returns
    -------
    (n,) int64
        ``parent[k]``, -1 for a root.
    """
    parent = np.full(n, -1, dtype=np.int64)
    ancestor = np.full(n, -1, dtype=np.int64)
    for k in range(n):
        for p in range(Ap[k], Ap[k + 1]):
            i = Ai[p]
            while i != -1 and i < k:
                inext = ancestor[i]
                ancestor[i] = k
                if inext == -1:
                    parent[i] = k
                i = inext
    return parent


@nb.njit(cache=True, nogil=True)
def symbolic_cholesky(Ap: np.ndarray, Ai: np.ndarray, n: int, parent: np.ndarray):
    """Column and row structure of the Cholesky factor.

    Parameters
    ----------
    Ap, Ai : (n+1,), (nnz,) int64
        CSC pattern of the permuted symmetric matrix.
    n : int
        Order.
    parent : (n,) int64
        Elimination tree.

    Returns
    -------
    Lp : (n+1,) int64
        Column pointers of ``L`` (diagonal first in each column).
    Li : (nnzL,) int64
        Row indices of ``L``, increasing within a column.
    Rp : (n+1,) int64
        Row pointers of the strictly lower part of ``L``.
    Rpos : (nnzL - n,) int64
        For row ``k``, positions in ``Li``/``Lx`` of its off-diagonal entries ``L[k, i]``.
    Rcol : (nnzL - n,) int64
        The column ``i`` of each of those entries.
    """
    flag = np.full(n, -1, dtype=np.int64)
    counts = np.ones(n, dtype=np.int64)
    rcounts = np.zeros(n, dtype=np.int64)
    for k in range(n):
        flag[k] = k
        for p in range(Ap[k], Ap[k + 1]):
            i = Ai[p]
            if i >= k:
                continue
            while flag[i] != k:
                flag[i] = k
                counts[i] += 1
                rcounts[k] += 1
                i = parent[i]
    Lp = np.zeros(n + 1, dtype=np.int64)
    Rp = np.zeros(n + 1, dtype=np.int64)
    for k in range(n):
        Lp[k + 1] = Lp[k] + counts[k]
        Rp[k + 1] = Rp[k] + rcounts[k]
    Li = np.empty(Lp[n], dtype=np.int64)
    Rpos = np.empty(Rp[n], dtype=np.int64)
    Rcol = np.empty(Rp[n], dtype=np.int64)
    nxt = Lp[:-1].copy()
    for k in range(n):
        Li[nxt[k]] = k
        nxt[k] += 1
    flag[:] = -1
    for k in range(n):
        flag[k] = k
        r = Rp[k]
        for p in range(Ap[k], Ap[k + 1]):
            i = Ai[p]
            if i >= k:
                continue
            while flag[i] != k:
                flag[i] = k
                q = nxt[i]
                Li[q] = k
                nxt[i] = q + 1
                Rpos[r] = q
                Rcol[r] = i
                r += 1
                i = parent[i]
    return Lp, Li, Rp, Rpos, Rcol


@nb.njit(cache=True, nogil=True)
def locate(Lp: np.ndarray, Li: np.ndarray, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
    """Positions in ``L`` storage of lower-triangle entries ``(rows[t], cols[t])``, -1 if absent."""
    m = rows.size
    out = np.full(m, -1, dtype=np.int64)
    for t in range(m):
        r = rows[t]
        c = cols[t]
        lo = Lp[c]
        hi = Lp[c + 1]
        while lo < hi:
            mid = (lo + hi) >> 1
            v = Li[mid]
            if v < r:
                lo = mid + 1
            else:
                hi = mid
        if lo < Lp[c + 1] and Li[lo] == r:
            out[t] = lo
    return out


@nb.njit(cache=True, nogil=True)
def numeric_cholesky(
    Ap: np.ndarray,
    Ai: np.ndarray,
    Ax: np.ndarray,
    n: int,
    Lp: np.ndarray,
    Li: np.ndarray,
    Rp: np.ndarray,
    Rpos: np.ndarray,
    Rcol: np.ndarray,
    Lx: np.ndarray,
    tol: float,
):
    """Left-looking numeric Cholesky into the precomputed structure.

    Parameters
    ----------
    Ap, Ai, Ax : CSC arrays of the permuted matrix (both triangles; only rows >= column used).
    n : int
        Order.
    Lp, Li, Rp, Rpos, Rcol : structure from :func:`symbolic_cholesky`.
    Lx : (nnzL,) float64
        Output values (overwritten).
    tol : float
        A pivot ``d_j`` with ``d_j <= tol * A_jj`` stops the factorisation.

    Returns
    -------
    status : int
        -1 on success, otherwise the column whose pivot failed.
    pivot : float
        The failing pivot ``d_j`` (or the smallest ``d_j / A_jj`` on success).
    ajj : float
        ``A_jj`` of the failing column (0 on success).
    """
    x = np.zeros(n, dtype=np.float64)
    worst = np.inf
    for j in range(n):
        ajj = 0.0
        for p in range(Ap[j], Ap[j + 1]):
            i = Ai[p]
            if i >= j:
                x[i] = Ax[p]
                if i == j:
                    ajj = Ax[p]
        for t in range(Rp[j], Rp[j + 1]):
            p = Rpos[t]
            ljk = Lx[p]
            for q in range(p, Lp[Rcol[t] + 1]):
                x[Li[q]] -= Lx[q] * ljk
        d = x[j]
        x[j] = 0.0
        if not (d > tol * ajj) or not (ajj > 0.0):
            for q in range(Lp[j] + 1, Lp[j + 1]):
                x[Li[q]] = 0.0
            return j, d, ajj
        rel = d / ajj
        if rel < worst:
            worst = rel
        ljj = np.sqrt(d)
        Lx[Lp[j]] = ljj
        inv = 1.0 / ljj
        for q in range(Lp[j] + 1, Lp[j + 1]):
            r = Li[q]
            Lx[q] = x[r] * inv
            x[r] = 0.0
    return -1, worst, 0.0


@nb.njit(cache=True, nogil=True)
def solve_lower(Lp: np.ndarray, Li: np.ndarray, Lx: np.ndarray, b: np.ndarray) -> None:
    """In place ``b <- L^{-1} b``; ``b`` is (n, m) C-contiguous."""
    n = Lp.size - 1
    m = b.shape[1]
    for j in range(n):
        p0 = Lp[j]
        inv = 1.0 / Lx[p0]
        for c in range(m):
            b[j, c] *= inv
        for q in range(p0 + 1, Lp[j + 1]):
            r = Li[q]
            v = Lx[q]
            for c in range(m):
                b[r, c] -= v * b[j, c]


@nb.njit(cache=True, nogil=True)
def solve_lower_transpose(Lp: np.ndarray, Li: np.ndarray, Lx: np.ndarray, b: np.ndarray) -> None:
    """In place ``b <- L^{-T} b``; ``b`` is (n, m) C-contiguous."""
    n = Lp.size - 1
    m = b.shape[1]
    for j in range(n - 1, -1, -1):
        p0 = Lp[j]
        for q in range(p0 + 1, Lp[j + 1]):
            r = Li[q]
            v = Lx[q]
            for c in range(m):
                b[j, c] -= v * b[r, c]
        inv = 1.0 / Lx[p0]
        for c in range(m):
            b[j, c] *= inv


@nb.njit(cache=True, nogil=True)
def inverse_block(Lp: np.ndarray, Li: np.ndarray, Lx: np.ndarray, parent: np.ndarray,
                  pos: np.ndarray) -> np.ndarray:
    """``X = (L L^T)^{-1}[pos][:, pos]`` by triangular solves of unit vectors, restricted.

    ``pos`` (m,) are permuted (elimination-order) indices, strictly increasing.  The solves
    visit only the elimination-tree ancestors of ``pos`` (the rows of ``L^{-1} e_p`` and all
    that ``L^{-T}`` needs to reach the rows ``pos``), and in the forward solve a column is
    touched only from its own row on.

    Returns
    -------
    (m, m) float64
    """
    n = Lp.size - 1
    m = pos.size
    slot = np.full(n, -1, dtype=np.int64)
    for c in range(m):  # mark the ancestor closure of pos
        j = pos[c]
        while j >= 0 and slot[j] < 0:
            slot[j] = 0
            j = parent[j]
    rows = np.flatnonzero(slot >= 0)
    for t in range(rows.size):
        slot[rows[t]] = t
    X = np.zeros((rows.size, m))
    for c in range(m):
        X[slot[pos[c]], c] = 1.0
    a = 0
    for t in range(rows.size):  # forward: X <- L^{-1} X, columns c with pos[c] <= j only
        j = rows[t]
        while a < m and pos[a] <= j:
            a += 1
        xj = X[t]
        inv = 1.0 / Lx[Lp[j]]
        for c in range(a):
            xj[c] *= inv
        for q in range(Lp[j] + 1, Lp[j + 1]):
            xr = X[slot[Li[q]]]
            v = Lx[q]
            for c in range(a):
                xr[c] -= v * xj[c]
    for t in range(rows.size - 1, -1, -1):  # backward: X <- L^{-T} X
        j = rows[t]
        xj = X[t]
        for q in range(Lp[j] + 1, Lp[j + 1]):
            xr = X[slot[Li[q]]]
            v = Lx[q]
            for c in range(m):
                xj[c] -= v * xr[c]
        inv = 1.0 / Lx[Lp[j]]
        for c in range(m):
            xj[c] *= inv
    out = np.empty((m, m))
    for c in range(m):
        out[c] = X[slot[pos[c]]]
    return out


@nb.njit(cache=True, nogil=True)
def supernodal_symbolic(Lp: np.ndarray, Li: np.ndarray, sn: np.ndarray):
    """Dense-block layout and update lists of a supernodal factorisation.

    Supernode ``s`` (columns ``f..l``, ``w = l - f + 1``) has rows ``R_s`` = the rows of column
    ``f`` (``h`` of them, the first ``w`` being ``f..l``); its values are stored as a dense
    row-major ``(h, w)`` block at ``X[xoff[s] : xoff[s] + h*w]``.

    Returns
    -------
    sn_of : (n,) int64
        Supernode of each column.
    xoff : (ns+1,) int64
        Block offsets.
    up_ptr : (ns+1,) int64
        For target supernode ``s``, updates ``up_ptr[s] .. up_ptr[s+1]-1``.
    up_d, up_p1, up_p2 : int64 arrays
        Each update: source supernode ``d`` and the range ``[p1, p2)`` of rows of ``R_d`` that
        fall in the columns of ``s`` (rows ``R_d[p1:]`` are updated).
    """
    n = Lp.size - 1
    ns = sn.size - 1
    sn_of = np.empty(n, dtype=np.int64)
    xoff = np.zeros(ns + 1, dtype=np.int64)
    for s in range(ns):
        f = sn[s]
        w = sn[s + 1] - f
        h = Lp[f + 1] - Lp[f]
        xoff[s + 1] = xoff[s] + h * w
        for t in range(f, f + w):
            sn_of[t] = s
    counts = np.zeros(ns, dtype=np.int64)
    for d in range(ns):
        f = sn[d]
        w = sn[d + 1] - f
        q0 = Lp[f]
        h = Lp[f + 1] - q0
        p = w
        while p < h:
            t = sn_of[Li[q0 + p]]
            counts[t] += 1
            while p < h and sn_of[Li[q0 + p]] == t:
                p += 1
    up_ptr = np.zeros(ns + 1, dtype=np.int64)
    for s in range(ns):
        up_ptr[s + 1] = up_ptr[s] + counts[s]
    m = up_ptr[ns]
    up_d = np.empty(m, dtype=np.int64)
    up_p1 = np.empty(m, dtype=np.int64)
    up_p2 = np.empty(m, dtype=np.int64)
    nxt = up_ptr[:-1].copy()
    for d in range(ns):
        f = sn[d]
        w = sn[d + 1] - f
        q0 = Lp[f]
        h = Lp[f + 1] - q0
        p = w
        while p < h:
            t = sn_of[Li[q0 + p]]
            p1 = p
            while p < h and sn_of[Li[q0 + p]] == t:
                p += 1
            k = nxt[t]
            up_d[k] = d
            up_p1[k] = p1
            up_p2[k] = p
            nxt[t] = k + 1
    return sn_of, xoff, up_ptr, up_d, up_p1, up_p2


# Reassociation lets LLVM vectorise the dot products; no NaN/Inf assumptions are made.
_FAST = {"reassoc", "contract"}


@nb.njit(cache=True, nogil=True, fastmath=_FAST)
def supernodal_cholesky(
    Ap: np.ndarray,
    Ai: np.ndarray,
    Ax: np.ndarray,
    Lp: np.ndarray,
    Li: np.ndarray,
    sn: np.ndarray,
    xoff: np.ndarray,
    up_ptr: np.ndarray,
    up_d: np.ndarray,
    up_p1: np.ndarray,
    up_p2: np.ndarray,
    Lx: np.ndarray,
    tol: float,
):
    """Supernodal left-looking numeric Cholesky; writes the simplicial ``Lx``.

    Same contract and return value as :func:`numeric_cholesky` (status -1 on success, else the
    failing column with its pivot and diagonal).
    """
    n = Lp.size - 1
    ns = sn.size - 1
    X = np.zeros(xoff[ns], dtype=np.float64)
    rel = np.full(n, -1, dtype=np.int64)
    worst = np.inf
    for s in range(ns):
        f = sn[s]
        w = sn[s + 1] - f
        q0 = Lp[f]
        h = Lp[f + 1] - q0
        Xs = X[xoff[s] : xoff[s + 1]].reshape(h, w)
        for r in range(h):
            rel[Li[q0 + r]] = r
        # assemble A (rows >= column) into the block
        adiag = np.empty(w, dtype=np.float64)
        for t in range(w):
            j = f + t
            adiag[t] = 0.0
            for p in range(Ap[j], Ap[j + 1]):
                i = Ai[p]
                if i >= j:
                    Xs[rel[i], t] = Ax[p]
                    if i == j:
                        adiag[t] = Ax[p]
        # updates from descendants
        for u in range(up_ptr[s], up_ptr[s + 1]):
            d = up_d[u]
            p1 = up_p1[u]
            p2 = up_p2[u]
            fd = sn[d]
            wd = sn[d + 1] - fd
            qd = Lp[fd]
            hd = Lp[fd + 1] - qd
            Xd = X[xoff[d] : xoff[d + 1]].reshape(hd, wd)
            nr = hd - p1
            nc = p2 - p1
            for a in range(nr):
                ia = p1 + a
                ra = rel[Li[qd + ia]]
                for b in range(min(a + 1, nc)):
                    ib = p1 + b
                    acc = 0.0
                    for t in range(wd):
                        acc += Xd[ia, t] * Xd[ib, t]
                    Xs[ra, Li[qd + ib] - f] -= acc
        # dense Cholesky of the diagonal block (lower, row-major), with the pivot check
        for j in range(w):
            dj = Xs[j, j]
            for v in range(j):
                dj -= Xs[j, v] * Xs[j, v]
            aj = adiag[j]
            if not (dj > tol * aj) or not (aj > 0.0):
                for r in range(h):
                    rel[Li[q0 + r]] = -1
                return f + j, dj, aj
            rl = dj / aj
            if rl < worst:
                worst = rl
            ljj = np.sqrt(dj)
            Xs[j, j] = ljj
            inv = 1.0 / ljj
            for i in range(j + 1, w):
                acc = Xs[i, j]
                for v in range(j):
                    acc -= Xs[i, v] * Xs[j, v]
                Xs[i, j] = acc * inv
        # below-diagonal rows: X_B <- X_B L_SS^{-T} (row-wise forward substitution)
        for i in range(w, h):
            for t in range(w):
                acc = Xs[i, t]
                for v in range(t):
                    acc -= Xs[i, v] * Xs[t, v]
                Xs[i, t] = acc / Xs[t, t]
        for r in range(h):
            rel[Li[q0 + r]] = -1
        # copy out to the simplicial storage: column f+t has rows R_s[t:]
        for t in range(w):
            base = Lp[f + t]
            for r in range(t, h):
                Lx[base + r - t] = Xs[r, t]
    return -1, worst, 0.0
