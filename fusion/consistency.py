"""The consistency model: differential observations over the mesh's graph edges (paper 5.1, 5.3).

Each mesh edge is oriented: edge ``e = (i, j)`` (read "from ``i`` to ``j``") contributes one
differential observation row ``(-F at i, I at j)`` of the difference ``x_j - F x_i``, whose true
value ``w`` is zero-mean Gaussian noise of covariance ``Rc_e``: ``F`` carries the profile from
``i`` to ``j`` as a process model carries a state forward in time. On :func:`fusion.ring` every
edge points counter-clockwise, ``(k, k+1)`` and the closing edge ``(N-1, 0)``, which gives
exactly the rows of the paper's equation (4) (``x_{k+1} - F x_k``, last row ``x_1 - F x_N``).
The orientation of the other meshes is documented on :class:`fusion.mesh.Mesh`. Added to the
information matrix as ``Hc^T Rc^-1 Hc``, edge ``e`` with ``W = Rc_e^-1`` contributes the
blocks::

    (i, i) += F^T W F     (i, j) += -F^T W
    (j, j) += W           (j, i) += -W F

With ``F = I`` and ``Rc^-1 = I`` on a ring this is the paper's equation (6), whatever the
orientation.

``rc_scaling="edge_length"`` makes ``Rc_e = rc * L_e`` with ``L_e`` the edge's great-circle
length in radians: ``rc`` is then the variance of the difference per radian of separation (a
Brownian profile around the ring), so refining a ring does not change the prior's smoothness
(the variance between two fixed angles stays ``rc * angle``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fusion.errors import FusionValueError
from fusion.mesh import Mesh

RcScaling = Literal["none", "edge_length"]


@dataclass(frozen=True)
class ConsistencyModel:
    """Parameters of the consistency prior.

    Parameters
    ----------
    rc : float or (E,) or (n, n) or (E, n, n) array_like
        Covariance of the edge difference: a scalar (times I), one scalar per edge, one shared
        ``n x n`` matrix, or one matrix per edge. Must be positive (definite). Per-edge values
        follow the order of ``mesh.edges`` (see :class:`fusion.mesh.Mesh`).
    F : (n, n) array_like or None
        The consistency transition along each oriented edge ``(i, j)``: ``x_j ~ F x_i``;
        identity by default (constant model).
    rc_scaling : {"none", "edge_length"}
        Scale each edge's ``Rc`` with its angular length (see module notes).
    """

    rc: float | NDArray = 1.0
    F: NDArray | None = None
    rc_scaling: RcScaling = "none"

    def edge_blocks(
        self, mesh: Mesh, n: int
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """Information blocks contributed by each edge.

        Parameters
        ----------
        mesh : Mesh
            The mesh whose edges are linked.
        n : int
            State dimension per node.

        Returns
        -------
        w_ii, w_jj, w_ij : (E, n, n) float64
            Blocks added at ``(i, i)``, ``(j, j)`` and ``(i, j)``; ``(j, i)`` gets ``w_ij^T``.
        """
        e = mesh.E
        F = np.eye(n) if self.F is None else np.asarray(self.F, dtype=np.float64)
        if F.shape != (n, n) or not np.isfinite(F).all():
            raise FusionValueError(
                f"consistency F must be a finite ({n}, {n}) matrix; got shape {F.shape}"
            )
        rc = np.asarray(self.rc, dtype=np.float64)
        if not np.isfinite(rc).all():
            bad = np.flatnonzero(~np.isfinite(rc.ravel()))[0]
            raise FusionValueError(f"consistency rc has a non-finite entry: rc.flat[{bad}] = "
                                   f"{rc.ravel()[bad]}")
        if rc.ndim == 0:
            rc_e = np.broadcast_to(rc * np.eye(n), (e, n, n)).copy()
        elif rc.shape == (e,):
            rc_e = rc[:, None, None] * np.eye(n)
        elif rc.shape == (n, n):
            rc_e = np.broadcast_to(rc, (e, n, n)).copy()
        elif rc.shape == (e, n, n):
            rc_e = rc.copy()
        else:
            raise FusionValueError(
                f"consistency rc must be a scalar, ({e},), ({n}, {n}) or ({e}, {n}, {n}); "
                f"got shape {rc.shape}"
            )
        if self.rc_scaling == "edge_length":
            rc_e = rc_e * mesh.edge_lengths[:, None, None]
        elif self.rc_scaling != "none":
            raise FusionValueError(
                f"rc_scaling must be 'none' or 'edge_length'; got {self.rc_scaling!r}"
            )
        sym = np.abs(rc_e - np.swapaxes(rc_e, 1, 2)).max(axis=(1, 2)) if e else np.zeros(0)
        if (sym > 1e-12 * np.abs(rc_e).max(axis=(1, 2))).any():
            i = int(np.flatnonzero(sym > 0)[0])
            raise FusionValueError(
                f"consistency rc for edge {i} is not symmetric: {rc_e[i].tolist()}"
            )
        low = np.linalg.eigvalsh(rc_e).min(axis=1) if e else np.zeros(0)
        if (low <= 0).any():
            i = int(np.flatnonzero(low <= 0)[0])
            raise FusionValueError(
                f"consistency rc for edge {i} must be positive definite; got {rc_e[i].tolist()} "
                f"(smallest eigenvalue {low[i]:.3g})"
            )
        W = np.linalg.inv(rc_e)
        w_ij = -F.T @ W
        w_ii = F.T @ W @ F
        return w_ii, W, w_ij


def consistency_matrix(mesh: Mesh, n: int = 1, model: ConsistencyModel | None = None):
    """Dense-free reference construction ``Hc^T Rc^-1 Hc`` as a scipy sparse matrix.

    Built straight from the stacked ``Hc`` rows, independently of the fixed-pattern assembly in
    :class:`fusion.profile.AngularProfile` (tests compare the two).

    Parameters
    ----------
    mesh : Mesh
    n : int
    model : ConsistencyModel, optional

    Returns
    -------
    scipy.sparse.csc_matrix, shape (N n, N n)
    """
    from scipy.sparse import block_diag, csr_matrix

    model = model or ConsistencyModel()
    F = np.eye(n) if model.F is None else np.asarray(model.F, dtype=np.float64)
    _, W, _ = model.edge_blocks(mesh, n)
    rows, cols, vals = [], [], []
    for k, (i, j) in enumerate(mesh.edges):
        for r in range(n):
            rows += [k * n + r] * (1 + n)
            cols += [j * n + r] + [i * n + c for c in range(n)]
            vals += [1.0] + [-F[r, c] for c in range(n)]  # row of x_j - F x_i
    hc = csr_matrix((vals, (rows, cols)), shape=(mesh.E * n, mesh.N * n))
    rinv = block_diag(list(W), format="csr")
    return (hc.T @ rinv @ hc).tocsc()


def as_model(rc: ArrayLike | float, F: ArrayLike | None, rc_scaling: str) -> ConsistencyModel:
    """Bundle user arguments into a :class:`ConsistencyModel` (arrays copied, read-only)."""
    rc_a = np.array(rc, dtype=np.float64, copy=True)
    rc_a.setflags(write=False)
    F_a = None
    if F is not None:
        F_a = np.array(F, dtype=np.float64, copy=True)
        F_a.setflags(write=False)
    return ConsistencyModel(rc=rc_a, F=F_a, rc_scaling=rc_scaling)  # type: ignore[arg-type]
