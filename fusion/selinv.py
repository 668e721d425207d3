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

__all__ = ["takahashi"]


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
