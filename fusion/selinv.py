"""Selected inversion (Takahashi recursion) on a simplicial Cholesky factor.

For ``A = L L^T`` the inverse ``Z = A^{-1}`` satisfies ``Z L = L^{-T}``.  Column ``j`` of that
identity, restricted to the rows ``S_j`` of column ``j`` of ``L`` (and ``j`` itself), gives

    Z[i, j] = -(1 / L_jj) * sum_{k in S_j} Z[i, k] L[k, j]            (i in S_j)
    Z[j, j] = (1 / L_jj - sum_{k in S_j} Z[k, j] L[k, j]) / L_jj

Every ``Z[i, k]`` needed (``i, k`` in ``S_j``) lies on the pattern of ``L + L^T`` (the rows of
column ``j`` beyond ``k`` are a subset of the rows of column ``k``), so sweeping the columns from
last to first yields ``Z`` on the whole filled pattern of ``L`` without forming any other entry.
"""

from __future__ import annotations

import numba as nb
import numpy as np

__all__ = ["supernodes", "takahashi", "takahashi_supernodal"]


@nb.njit(cache=True, nogil=True)
def takahashi(Lp: np.ndarray, Li: np.ndarray, Lx: np.ndarray) -> np.ndarray:
    """Entries of ``(L L^T)^{-1}`` on the pattern of ``L``.

    Parameters
    ----------
    Lp, Li, Lx : (n+1,), (nnzL,), (nnzL,)
        Cholesky factor in CSC, diagonal first in each column, rows increasing.

    Returns
    -------
    (nnzL,) float64
        ``Zx`` aligned with ``Lx``: ``Zx[q]`` is ``Z[Li[q], j]`` for ``q`` in column ``j``.
    """
    n = Lp.size - 1
    Zx = np.zeros(Lx.size, dtype=np.float64)
    pos = np.full(n, -1, dtype=np.int64)
    maxc = 0
    for j in range(n):
        c = Lp[j + 1] - Lp[j]
        if c > maxc:
            maxc = c
    acc = np.zeros(maxc, dtype=np.float64)
    for j in range(n - 1, -1, -1):
        p0 = Lp[j]
        p1 = Lp[j + 1]
        m = p1 - p0 - 1
        inv = 1.0 / Lx[p0]
        if m == 0:
            Zx[p0] = inv * inv
            continue
        for b in range(m):
            pos[Li[p0 + 1 + b]] = b
            acc[b] = 0.0
        rmax = Li[p1 - 1]
        for a in range(m):
            k = Li[p0 + 1 + a]
            la = Lx[p0 + 1 + a]
            qk = Lp[k]
            acc[a] += Zx[qk] * la
            for q in range(qk + 1, Lp[k + 1]):
                i = Li[q]
                if i > rmax:
                    break
                b = pos[i]
                if b >= 0:
                    z = Zx[q]
                    acc[b] += z * la
                    acc[a] += z * Lx[p0 + 1 + b]
        s = 0.0
        for b in range(m):
            zb = -acc[b] * inv
            Zx[p0 + 1 + b] = zb
            s += zb * Lx[p0 + 1 + b]
            pos[Li[p0 + 1 + b]] = -1
        Zx[p0] = (inv - s) * inv
    return Zx


@nb.njit(cache=True, nogil=True)
def supernodes(Lp: np.ndarray, parent: np.ndarray) -> np.ndarray:
    """Fundamental supernode partition of a Cholesky factor's columns.

    Columns ``t`` and ``t+1`` share a supernode when ``parent[t] == t+1`` and column ``t`` has
    exactly one more entry than column ``t+1`` (its structure is ``{t+1}`` plus that of
    ``t+1``).

    Returns
    -------
    (ns+1,) int64
        Supernode ``s`` holds columns ``sn[s] .. sn[s+1]-1``.
    """
    n = Lp.size - 1
    out = np.empty(n + 1, dtype=np.int64)
    ns = 0
    out[0] = 0
    for t in range(n - 1):
        same = parent[t] == t + 1 and (Lp[t + 1] - Lp[t]) == (Lp[t + 2] - Lp[t + 1]) + 1
        if not same:
            ns += 1
            out[ns] = t + 1
    ns += 1
    out[ns] = n
    return out[: ns + 1].copy()


_FAST = {"reassoc", "contract"}  # vectorised reductions; no NaN/Inf assumptions


@nb.njit(cache=True, nogil=True, fastmath=_FAST)
def takahashi_supernodal(
    Lp: np.ndarray, Li: np.ndarray, Lx: np.ndarray, sn: np.ndarray
) -> np.ndarray:
    """Supernodal selected inversion; same result as :func:`takahashi`.

    For a supernode ``S`` (columns ``f..l``) with below-diagonal rows ``B``, dense blocks
    ``L_SS`` (lower triangular) and ``L_BS``, and ``W = L_BS L_SS^{-1}``:

        Z_BS = -Z_BB W,        Z_SS = L_SS^{-T} L_SS^{-1} - W^T Z_BS

    ``Z_BB`` is gathered from the already computed columns of the ancestors.  All dense
    products are contiguous dot products (no BLAS call, so no thread oversubscription).

    Parameters
    ----------
    Lp, Li, Lx : simplicial factor (see :func:`takahashi`).
    sn : (ns+1,) int64
        Supernode partition from :func:`supernodes`.

    Returns
    -------
    (nnzL,) float64
        ``Zx`` aligned with ``Lx``.
    """
    n = Lp.size - 1
    Zx = np.zeros(Lx.size, dtype=np.float64)
    pos = np.full(n, -1, dtype=np.int64)
    ns = sn.size - 1
    mw = 1
    mb = 1
    for s in range(ns):
        w = sn[s + 1] - sn[s]
        nb_ = Lp[sn[s + 1]] - Lp[sn[s + 1] - 1] - 1
        mw = max(mw, w)
        mb = max(mb, nb_)
    # workspaces reused by every supernode (views of the leading part)
    buf_ls = np.empty(mw * mw)
    buf_li = np.empty(mw * mw)
    buf_zs = np.empty(mw * mw)
    buf_lb = np.empty(mw * mb)
    buf_wt = np.empty(mw * mb)
    buf_zt = np.empty(mw * mb)
    buf_zb = np.empty(mb * mb)
    for s in range(ns - 1, -1, -1):
        f = sn[s]
        w = sn[s + 1] - f
        last = f + w - 1
        b0 = Lp[last] + 1
        nb_ = Lp[last + 1] - b0
        LS = buf_ls[: w * w].reshape(w, w)
        LS[:, :] = 0.0
        LBT = buf_lb[: w * nb_].reshape(w, nb_)
        for t in range(w):
            base = Lp[f + t]
            for u in range(t, w):
                LS[u, t] = Lx[base + u - t]
            off = base + w - t
            for b in range(nb_):
                LBT[t, b] = Lx[off + b]
        # Linv = L_SS^{-1} (lower triangular), row by row
        Linv = buf_li[: w * w].reshape(w, w)
        Linv[:, :] = 0.0
        for u in range(w):
            for v in range(u):
                c = LS[u, v]
                if c != 0.0:
                    for t in range(v + 1):
                        Linv[u, t] -= c * Linv[v, t]
            Linv[u, u] += 1.0
            d = 1.0 / LS[u, u]
            for t in range(u + 1):
                Linv[u, t] *= d
        # ZSS = Linv^T Linv (+ W^T Z_BB W below)
        ZSS = buf_zs[: w * w].reshape(w, w)
        ZSS[:, :] = 0.0
        for v in range(w):
            for u in range(v + 1):
                cu = Linv[v, u]
                if cu != 0.0:
                    for t in range(v + 1):
                        ZSS[u, t] += cu * Linv[v, t]
        if nb_ > 0:
            # WT = (L_BS Linv)^T: WT[t, :] = sum_{v >= t} Linv[v, t] * LBT[v, :]
            WT = buf_wt[: w * nb_].reshape(w, nb_)
            WT[:, :] = 0.0
            for t in range(w):
                for v in range(t, w):
                    c = Linv[v, t]
                    for b in range(nb_):
                        WT[t, b] += c * LBT[v, b]
            ZBB = buf_zb[: nb_ * nb_].reshape(nb_, nb_)
            for b in range(nb_):
                pos[Li[b0 + b]] = b
            rmax = Li[b0 + nb_ - 1]
            for a in range(nb_):
                k = Li[b0 + a]
                qk = Lp[k]
                ZBB[a, a] = Zx[qk]
                for q in range(qk + 1, Lp[k + 1]):
                    i = Li[q]
                    if i > rmax:
                        break
                    bb = pos[i]
                    if bb >= 0:
                        z = Zx[q]
                        ZBB[bb, a] = z
                        ZBB[a, bb] = z
            for b in range(nb_):
                pos[Li[b0 + b]] = -1
            # ZBST[t, b] = (Z_BB W)[b, t] = dot(ZBB[b, :], WT[t, :])
            ZBST = buf_zt[: w * nb_].reshape(w, nb_)
            for t in range(w):
                for b in range(nb_):
                    acc = 0.0
                    for a in range(nb_):
                        acc += ZBB[b, a] * WT[t, a]
                    ZBST[t, b] = acc
            for u in range(w):
                for t in range(u, w):
                    acc = 0.0
                    for b in range(nb_):
                        acc += WT[t, b] * ZBST[u, b]
                    ZSS[t, u] += acc
            for t in range(w):
                off = Lp[f + t] + w - t
                for b in range(nb_):
                    Zx[off + b] = -ZBST[t, b]
        for t in range(w):
            base = Lp[f + t]
            for u in range(t, w):
                Zx[base + u - t] = ZSS[u, t]
    return Zx
