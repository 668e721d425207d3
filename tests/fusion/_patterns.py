"""Small mesh patterns and random information matrices for the recovery tests (test helpers)."""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
import trimesh


def ring_mesh(N: int) -> tuple[np.ndarray, np.ndarray]:
    """Unit-circle nodes (N, 3) and sorted edges (N, 2) of a periodic ring."""
    th = 2.0 * np.pi * np.arange(N) / N
    xyz = np.c_[np.cos(th), np.sin(th), np.zeros(N)]
    i = np.arange(N)
    edges = np.unique(np.sort(np.c_[i, (i + 1) % N], axis=1), axis=0)
    return xyz, edges


def ico_mesh(level: int) -> tuple[np.ndarray, np.ndarray]:
    """Icosphere nodes (N, 3) and unique edges (E, 2) from trimesh."""
    m = trimesh.creation.icosphere(subdivisions=level)
    xyz = np.asarray(m.vertices, dtype=np.float64)
    xyz /= np.linalg.norm(xyz, axis=1, keepdims=True)
    edges = np.unique(np.sort(np.asarray(m.edges_unique), axis=1), axis=0)
    return xyz, edges


def edge_blocks(E: int, n: int, rng: np.random.Generator | None = None) -> np.ndarray:
    """(E, n, n) consistency information blocks: identity, or random SPD with ``rng``."""
    if rng is None:
        return np.broadcast_to(np.eye(n), (E, n, n)).copy()
    G = rng.standard_normal((E, n, n))
    return G @ np.swapaxes(G, 1, 2) + 0.5 * np.eye(n)


def node_blocks(N: int, n: int, nodes: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """(N, n, n) observation information: a random SPD block added at each listed node."""
    W = np.zeros((N, n, n))
    for node in nodes:
        G = rng.standard_normal((n, n))
        W[node] += G @ G.T + 0.3 * np.eye(n)
    return W


def information_matrix(
    N: int, n: int, edges: np.ndarray, edge_W: np.ndarray, node_W: np.ndarray
) -> sp.csc_matrix:
    """Y = sum_e He^T W_e He + blockdiag(node_W), He = (I, -I) on edge e, on the FULL block
    pattern (every node block and both edge blocks stored, zeros kept), CSC with sorted rows."""
    c = np.arange(n)
    rows, cols, vals = [], [], []

    def put(bi: np.ndarray, bj: np.ndarray, W: np.ndarray) -> None:
        r = bi[:, None, None] * n + c[None, :, None]
        q = bj[:, None, None] * n + c[None, None, :]
        rows.append(np.broadcast_to(r, W.shape).ravel())
        cols.append(np.broadcast_to(q, W.shape).ravel())
        vals.append(W.ravel())

    a, b = edges[:, 0], edges[:, 1]
    put(a, a, edge_W)
    put(b, b, edge_W)
    put(a, b, -edge_W)
    put(b, a, -np.swapaxes(edge_W, 1, 2))
    put(np.arange(N), np.arange(N), node_W)
    A = sp.csc_matrix(
        (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(N * n,) * 2
    )
    A.sort_indices()
    assert A.nnz == (N + 2 * edges.shape[0]) * n * n
    return A
