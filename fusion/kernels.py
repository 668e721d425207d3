"""Numba kernels for ingesting observation batches into the fixed pattern (no temporaries).

Each kernel scatters ``H^T R^-1 H`` and ``H^T R^-1 z`` of a batch straight into a profile's CSC
``data`` and ``y`` arrays using the precomputed position tables of :mod:`fusion.pattern`.
"""

from __future__ import annotations

import numba
import numpy as np


@numba.njit(cache=True, nogil=True)
def add_cells(data, y, cell_pos, cells, cell, w, z, rinv):  # pragma: no cover - compiled
    """Barycentric batch.

    Parameters
    ----------
    data : (nnz,) float64, updated in place
    y : (N n,) float64, updated in place
    cell_pos : (C, k, k, n, n) int64
    cells : (C, k) int64
    cell : (m,) int64
    w : (m, k) float64
    z : (m, n) float64
    rinv : (m, n, n) float64
    """
    m = cell.shape[0]
    k = w.shape[1]
    n = z.shape[1]
    rz = np.empty(n)
    for q in range(m):
        c = cell[q]
        for r in range(n):
            acc = 0.0
            for s in range(n):
                acc += rinv[q, r, s] * z[q, s]
            rz[r] = acc
        for a in range(k):
            wa = w[q, a]
            base = cells[c, a] * n
            for r in range(n):
                y[base + r] += wa * rz[r]
            for b in range(k):
                wab = wa * w[q, b]
                for r in range(n):
                    for s in range(n):
                        data[cell_pos[c, a, b, r, s]] += wab * rinv[q, r, s]


@numba.njit(cache=True, nogil=True)
def add_nodes(data, y, diag_pos, nodes, z, rinv):  # pragma: no cover - compiled
    """Nearest-node batch (arguments as :func:`add_cells`, ``diag_pos`` (N, n, n))."""
    m = nodes.shape[0]
    n = z.shape[1]
    for q in range(m):
        i = nodes[q]
        for r in range(n):
            acc = 0.0
            for s in range(n):
                v = rinv[q, r, s]
                data[diag_pos[i, r, s]] += v
                acc += v * z[q, s]
            y[i * n + r] += acc
