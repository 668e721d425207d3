"""Information-theoretic measures of angular profiles (paper section 5.5).

All measures work in information form on a :class:`~fusion.recovery.Factor` (a sparse Cholesky
factor of ``Y``) or on a matrix (dense ``ndarray`` or ``scipy.sparse``), which is then factored
once with the same singularity check.

* :func:`log_determinant` -- ``log |Y|``.
* :func:`entropic_information` -- ``i = 1/2 log((2 pi e)^d |Y|)``, ``d`` the state dimension.
* :func:`mutual_information` -- ``I = 1/2 log(|Ya| / |Yb|)``.
* :func:`information_gain` -- expected gain of each of a batch of candidate observations
  ``z = H x + v``, ``v ~ N(0, R)``: by the matrix determinant lemma
  ``1/2 log(|Y + H^T R^-1 H| / |Y|) = 1/2 log det(I + R^-1 H P H^T)``, with ``P`` the covariance
  block of the few states the candidate touches, read from the selected inverse (node, edge and
  triangle blocks are on the pattern; anything else falls back to solves).
* :func:`observation_gains` / :func:`next_best_view` -- the same for mesh-located candidate
  directions given as node indices and interpolation weights (nearest node: ``k = 1``, weight 1;
  barycentric: ``k = 3`` on a sphere, ``k = 2`` on a ring), each observing all ``n`` components.
* :func:`next_best_direction` -- the same for raw candidate directions, located on a mesh.
* :func:`joint_information_gain` -- the gain of several observations taken together.

The first observation.  With the consistency prior only, ``Y`` is singular (rank ``N - 1``, zero
information along the constant profile): ``|Y| = 0``, there is no covariance ``P`` and the gain of
any first observation is infinite.  These functions do not invent a number for it: factoring such
a ``Y`` raises :class:`~fusion.errors.NotObservableError`.  To rank first views anyway, factor a
weakly regularised matrix, ``recovery.factor(data, shift=eps)`` (``Y + eps I``).  For small
``eps`` its covariance is ``11^T / (eps N) + Y^+`` (``Y^+`` the pseudo-inverse): every gain then
carries the same divergent term ``~ 1/2 log(1 / eps)`` and the ranking is that of ``Y^+`` -- on a
vertex-transitive mesh such as a ring all first views tie (to rounding).
After one genuine observation ``Y`` is regular and no regulariser is needed.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from fusion.errors import FusionValueError
from fusion.observation import as_noise, resolve_method
from fusion.recovery import Factor, SparseRecovery

__all__ = [
    "as_factor",
    "entropic_information",
    "information_gain",
    "joint_information_gain",
    "log_determinant",
    "mutual_information",
    "next_best_direction",
    "next_best_view",
    "observation_gains",
]

_LOG_2PIE = float(np.log(2.0 * np.pi * np.e))


def as_factor(Y: Factor | np.ndarray | sp.spmatrix | sp.sparray) -> Factor:
    """Return ``Y`` if it is a :class:`Factor`, else factor the (dense or sparse) matrix.

    Parameters
    ----------
    Y : Factor or (s, s) array_like or scipy sparse matrix
        Information matrix.

    Returns
    -------
    Factor

    Raises
    ------
    FusionValueError
        Not square, non-finite or non-symmetric.
    NotObservableError
        Singular to within the pivot tolerance.
    """
    if isinstance(Y, Factor):
        return Y
    A = sp.coo_matrix(Y) if sp.issparse(Y) else None
    if A is None:
        D = np.asarray(Y, dtype=np.float64)
        if D.ndim != 2 or D.shape[0] != D.shape[1]:
            raise FusionValueError(f"Y: expected a square matrix, got shape {D.shape}")
        A = sp.coo_matrix(D)
    if A.shape[0] != A.shape[1] or A.shape[0] == 0:
        raise FusionValueError(f"Y: expected a non-empty square matrix, got shape {A.shape}")
    s = A.shape[0]
    d = np.arange(s)
    # value entries plus explicit zeros on the transposed pattern and the diagonal
    rows = np.concatenate([A.row, A.col, d])
    cols = np.concatenate([A.col, A.row, d])
    vals = np.concatenate([A.data.astype(np.float64), np.zeros(A.nnz + s)])
    C = sp.csc_matrix((vals, (rows, cols)), shape=(s, s))
    C.sort_indices()
    return SparseRecovery(C.indptr, C.indices, 1).factor(C.data)


def log_determinant(Y: Factor | np.ndarray | sp.spmatrix) -> float:
    """Natural log-determinant ``log |Y|`` of an information matrix.

    Parameters
    ----------
    Y : Factor or (s, s) matrix

    Returns
    -------
    float
    """
    return as_factor(Y).logdet()


def entropic_information(Y: Factor | np.ndarray | sp.spmatrix, d: int | None = None) -> float:
    """Entropic information ``i = 1/2 log((2 pi e)^d |Y|)`` (nats).

    Parameters
    ----------
    Y : Factor or (s, s) matrix
        Information matrix.
    d : int, optional
        Dimension of the Gaussian; default the order ``s`` of ``Y``.

    Returns
    -------
    float
    """
    F = as_factor(Y)
    if d is None:
        d = F.size
    if not isinstance(d, int | np.integer) or d < 1:
        raise FusionValueError(f"d: expected a positive integer, got {d!r}")
    return 0.5 * (int(d) * _LOG_2PIE + F.logdet())


def mutual_information(
    Ya: Factor | np.ndarray | sp.spmatrix, Yb: Factor | np.ndarray | sp.spmatrix
) -> float:
    """Mutual information ``I = 1/2 log(|Ya| / |Yb|)`` between two information matrices (nats).

    Parameters
    ----------
    Ya, Yb : Factor or (s, s) matrix
        E.g. the posterior and the prior information of the same state.

    Returns
    -------
    float
    """
    Fa = as_factor(Ya)
    Fb = as_factor(Yb)
    if Fa.size != Fb.size:
        raise FusionValueError(f"Yb: expected the same order as Ya ({Fa.size}), got {Fb.size}")
    return 0.5 * (Fa.logdet() - Fb.logdet())


def information_gain(factor: Factor, idx: np.ndarray, H: np.ndarray, R: np.ndarray) -> np.ndarray:
    """Expected information gain of each candidate observation ``z = H x[idx] + v``.

    ``gain_c = 1/2 log det(I + R_c^-1 H_c P_c H_c^T)`` with ``P_c = Y^-1[idx_c][:, idx_c]``,
    equal to ``1/2 log(|Y + H_c^T R_c^-1 H_c| / |Y|)`` (matrix determinant lemma).

    Parameters
    ----------
    factor : Factor
        Factor of the current information matrix ``Y`` (size ``s``).
    idx : (m, k) int
        State indices touched by each candidate.
    H : (m, r, k) float
        Observation matrix of each candidate, restricted to its ``idx``.
    R : scalar, (m,), (m, r) or (m, r, r) float
        Observation noise (scalar times identity, diagonal, or full), positive definite; the
        shapes of :mod:`fusion.observation` (one candidate also ``(r,)`` / ``(r, r)``).

    Returns
    -------
    (m,) float64
        Gains in nats.
    """
    idx = np.asarray(idx)
    H = np.asarray(H, dtype=np.float64)
    if idx.ndim != 2 or not np.issubdtype(idx.dtype, np.integer):
        raise FusionValueError(f"idx: expected an (m, k) integer array, got shape {idx.shape}")
    m, k = idx.shape
    if H.ndim != 3 or H.shape[0] != m or H.shape[2] != k:
        raise FusionValueError(f"H: expected shape ({m}, r, {k}), got {H.shape}")
    if not np.all(np.isfinite(H)):
        bad = int(np.flatnonzero(~np.isfinite(H).all(axis=(1, 2)))[0])
        raise FusionValueError(f"H[{bad}]: expected finite values, got {H[bad].tolist()}")
    r = H.shape[1]
    Rf = as_noise(R, m, r)
    P = factor.covariance_blocks(idx)
    S = Rf + H @ P @ np.swapaxes(H, 1, 2)
    _, ld_s = np.linalg.slogdet(S)
    _, ld_r = np.linalg.slogdet(Rf)
    return 0.5 * (ld_s - ld_r)


def _node_candidates(
    factor: Factor, nodes: np.ndarray, weights: np.ndarray | None
) -> tuple[np.ndarray, np.ndarray]:
    """State indices (m, k*n) and observation matrices (m, n, k*n) of node candidates."""
    n = factor.n
    N = factor.size // n
    nodes = np.asarray(nodes)
    if nodes.ndim == 1:
        nodes = nodes[:, None]
    if nodes.ndim != 2 or not np.issubdtype(nodes.dtype, np.integer):
        raise FusionValueError(
            f"nodes: expected an (m,) or (m, k) integer array, got shape {nodes.shape}"
        )
    m, k = nodes.shape
    bad = np.flatnonzero(((nodes < 0) | (nodes >= N)).ravel())
    if bad.size:
        c, a = divmod(int(bad[0]), k)
        raise FusionValueError(f"nodes[{c}, {a}]: node {int(nodes[c, a])} out of range [0, {N})")
    if weights is None:
        w = np.ones((m, k))
    else:
        w = np.asarray(weights, dtype=np.float64)
        if w.ndim == 1 and k == 1:
            w = w[:, None]
        if w.shape != (m, k):
            raise FusionValueError(f"weights: expected shape ({m}, {k}), got {w.shape}")
        if not np.all(np.isfinite(w)):
            bad = int(np.flatnonzero(~np.isfinite(w).all(axis=1))[0])
            raise FusionValueError(f"weights[{bad}]: expected finite values, got {w[bad].tolist()}")
    comp = np.arange(n)
    idx = (nodes[:, :, None] * n + comp[None, None, :]).reshape(m, k * n)
    H = np.zeros((m, n, k, n))
    H[:, comp, :, comp] = w[None, :, :]  # H[c, i, a, i] = w[c, a]
    return idx, H.reshape(m, n, k * n)


def observation_gains(
    factor: Factor, nodes: np.ndarray, weights: np.ndarray | None, R: np.ndarray
) -> np.ndarray:
    """Information gain of each candidate direction, given as located mesh nodes.

    A candidate observes all ``n`` components of ``sum_a weights[c, a] * x[nodes[c, a]]``
    (e.g. from ``Mesh.nearest`` with ``k = 1`` or ``Mesh.barycentric``).

    Parameters
    ----------
    factor : Factor
        Factor of the current information matrix.
    nodes : (m,) or (m, k) int
        Node indices of each candidate.
    weights : (m, k) float or None
        Interpolation weights (None: all ones, i.e. nearest-node observations).
    R : scalar, (m,), (m, n) or (m, n, n) float
        Observation noise of each candidate (shapes of :mod:`fusion.observation`; one
        candidate also ``(n,)`` / ``(n, n)``).

    Returns
    -------
    (m,) float64
        Gains in nats.
    """
    idx, H = _node_candidates(factor, nodes, weights)
    return information_gain(factor, idx, H, R)


def next_best_view(
    factor: Factor, nodes: np.ndarray, weights: np.ndarray | None, R: np.ndarray
) -> tuple[int, np.ndarray]:
    """The most informative candidate direction.

    Parameters
    ----------
    factor, nodes, weights, R
        As in :func:`observation_gains`.

    Returns
    -------
    best : int
        Index of the candidate of largest gain (the first one among exact ties).
    gains : (m,) float64
        Gain of every candidate, nats.
    """
    gains = observation_gains(factor, nodes, weights, R)
    if gains.size == 0:
        raise FusionValueError("nodes: expected at least one candidate, got 0")
    return int(np.argmax(gains)), gains


def next_best_direction(
    factor: Factor,
    mesh,
    directions: np.ndarray,
    R: np.ndarray,
    method: str | None = None,
) -> tuple[int, np.ndarray]:
    """The most informative of a batch of candidate viewing directions.

    Parameters
    ----------
    factor : Factor
        Factor of the current information matrix of a profile on ``mesh``.
    mesh : fusion.mesh.Mesh
        Provides ``nearest(directions)`` and ``barycentric(directions)``.
    directions : (m, 3) or (3,) float
        Candidate viewing directions (object frame; norms within 1e-3 of 1 are normalised).
    R : scalar, (m,), (m, n) or (m, n, n) float
        Observation noise of each candidate (shapes of :mod:`fusion.observation`).
    method : {"nearest", "barycentric"}, optional
        Observation model, as in ``AngularProfile.observe``; default
        :func:`fusion.observation.default_method` (nearest without faces, barycentric with).

    Returns
    -------
    best : int
        Index of the best direction.
    gains : (m,) float64
        Gain of every direction, nats.
    """
    if mesh.N * factor.n != factor.size:
        raise FusionValueError(
            f"mesh: expected {factor.size // factor.n} nodes to match the factor, got {mesh.N}"
        )
    if resolve_method(mesh, method) == "nearest":
        return next_best_view(factor, mesh.nearest(directions), None, R)
    idx, w = mesh.barycentric(directions)
    return next_best_view(factor, idx, w, R)


def joint_information_gain(
    factor: Factor, nodes: np.ndarray, weights: np.ndarray | None, R: np.ndarray
) -> float:
    """Information gain of a batch of observations taken together.

    ``1/2 log(|Y + sum_c H_c^T R_c^-1 H_c| / |Y|) = 1/2 log det(I + R^-1 H P H^T)`` with the
    stacked ``H`` and block-diagonal ``R`` of all observations and ``P`` the covariance of the
    union of the states they touch.

    Parameters
    ----------
    factor, nodes, weights, R
        As in :func:`observation_gains`.

    Returns
    -------
    float
        Gain in nats.
    """
    idx, H = _node_candidates(factor, nodes, weights)
    m, n, kn = H.shape
    Rf = as_noise(R, m, n)
    union, inv = np.unique(idx, return_inverse=True)
    inv = inv.reshape(idx.shape)
    Hs = np.zeros((m, n, union.size))
    rows = np.broadcast_to(np.arange(n)[None, :, None], (m, n, kn))
    cand = np.broadcast_to(np.arange(m)[:, None, None], (m, n, kn))
    np.add.at(Hs, (cand, rows, np.broadcast_to(inv[:, None, :], (m, n, kn))), H)
    Hs = Hs.reshape(m * n, union.size)
    P = factor.covariance(union)
    Rb = sp.block_diag(list(Rf)).toarray() if m > 1 else Rf[0]
    S = Rb + Hs @ P @ Hs.T
    _, ld_s = np.linalg.slogdet(S)
    _, ld_r = np.linalg.slogdet(Rb)
    return 0.5 * (ld_s - ld_r)
