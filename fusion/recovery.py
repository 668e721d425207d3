"""Sparse recovery of an information-form profile: mean, marginal variances, log-determinant.

:class:`SparseRecovery` performs the symbolic work once for a fixed symmetric sparsity pattern
(node-major, ``n x n`` blocks): a nested-dissection ordering of the node graph (geometric when
node coordinates are given), the elimination tree and the full structure of the Cholesky factor.
:meth:`SparseRecovery.factor` then runs only the numeric Cholesky factorisation and returns a
:class:`Factor`, from which the mean, the log-determinant, the marginal variances and the
covariance entries on the pattern (selected inversion, Takahashi recursion) are obtained without
any dense inverse.  Both numeric steps work on the fundamental supernodes of the factor (dense
blocks, numba kernels in :mod:`fusion.cholesky` and :mod:`fusion.selinv`); simplicial kernels
giving the same results are kept as ``supernodal=False``.

Singularity.  The information matrix before any genuine observation (consistency prior only) has
rank ``N - 1``.  A floating-point factorisation of such a matrix does not fail by itself: its
last pivot is rounding noise (1e-16 .. 1e-11 relative).  The factorisation is therefore checked
pivot by pivot.  A pivot ``d_j`` (the Schur complement of column ``j``) with
``|d_j| <= pivot_tol * A_jj`` raises :class:`~fusion.errors.NotObservableError`.  A clearly
negative pivot (``d_j < -pivot_tol * A_jj``) or a negative diagonal means the matrix is
indefinite and raises :class:`~fusion.errors.FusionValueError`.

The default ``pivot_tol = 1e-9`` separates rounding noise from genuine information.  Measured on
the consistency-only icosphere prior (unit or edge-length-scaled Rc): the last relative pivot is
-1.8e-12 at N = 40962 and -6.8e-12 at N = 163842 (rounding noise grows slowly with N).  An
observation of information ``w`` (relative to the unit consistency information) gives a smallest
relative pivot of about ``w / deg`` (``deg`` = node degree, 6 on the icosphere): ``w = 1e-8``
gives 1.7e-9, accepted; information weaker than about 6e-9 of the consistency information is
reported as "not observable".
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from fusion.cholesky import (
    etree,
    inverse_block,
    locate,
    numeric_cholesky,
    solve_lower,
    solve_lower_transpose,
    supernodal_cholesky,
    supernodal_symbolic,
    symbolic_cholesky,
)
from fusion.errors import FusionValueError, NotObservableError
from fusion.ordering import adjacency_from_pattern, nested_dissection
from fusion.selinv import supernodes, takahashi, takahashi_supernodal

__all__ = ["DEFAULT_PIVOT_TOL", "DEFAULT_SYMMETRY_TOL", "Factor", "SparseRecovery"]

DEFAULT_PIVOT_TOL = 1e-9
DEFAULT_SYMMETRY_TOL = 1e-12


def _readonly(a: np.ndarray) -> np.ndarray:
    a.setflags(write=False)
    return a


class SparseRecovery:
    """Symbolic analysis, done once, of a fixed symmetric block sparsity pattern.

    Parameters
    ----------
    indptr : (size+1,) int
        CSC column pointers of the pattern, ``size = N*n``.
    indices : (nnz,) int
        CSC row indices (sorted within each column).  The pattern must be structurally symmetric
        and contain the whole diagonal.
    n : int
        Block size (state dimension per node); state index = ``node*n + component``.
    node_xyz : (N, d) float, optional
        Node coordinates (e.g. unit viewing directions); enables the geometric nested
        dissection.  Without them a breadth-first nested dissection of the node graph is used.
    pivot_tol : float
        Relative pivot tolerance of the singularity check (see the module docstring).
    symmetry_tol : float
        Relative tolerance of the symmetry check of the values.
    supernodal : bool
        Use the supernodal kernels (dense blocks over fundamental supernodes) for the numeric
        factorisation and the selected inversion (default); ``False`` selects the simplicial
        column-by-column kernels (same results, slower on large meshes).

    Attributes
    ----------
    size : int
        ``N*n``.
    perm : (size,) int64
        Elimination order: ``perm[k]`` is the state index eliminated k-th.
    nnz_L : int
        Number of entries of the Cholesky factor (lower triangle with diagonal).
    """

    def __init__(
        self,
        indptr: np.ndarray,
        indices: np.ndarray,
        n: int,
        node_xyz: np.ndarray | None = None,
        *,
        pivot_tol: float = DEFAULT_PIVOT_TOL,
        symmetry_tol: float = DEFAULT_SYMMETRY_TOL,
        supernodal: bool = True,
    ) -> None:
        if not isinstance(n, int | np.integer) or n < 1:
            raise FusionValueError(f"n: expected a positive integer, got {n!r}")
        n = int(n)
        indptr = np.asarray(indptr)
        indices = np.asarray(indices)
        if indptr.ndim != 1 or indptr.size < 2 or not np.issubdtype(indptr.dtype, np.integer):
            raise FusionValueError(
                f"indptr: expected a 1-D integer array of length size+1 >= 2, "
                f"got shape {indptr.shape} dtype {indptr.dtype}"
            )
        if indices.ndim != 1 or not np.issubdtype(indices.dtype, np.integer):
            raise FusionValueError(
                f"indices: expected a 1-D integer array, got shape {indices.shape} "
                f"dtype {indices.dtype}"
            )
        size = indptr.size - 1
        if size % n:
            raise FusionValueError(f"indptr: size {size} is not a multiple of n={n}")
        if indptr[0] != 0 or np.any(np.diff(indptr) < 0) or indptr[-1] != indices.size:
            raise FusionValueError(
                f"indptr: expected non-decreasing pointers from 0 to len(indices)={indices.size}, "
                f"got first {indptr[0]} last {indptr[-1]}"
            )
        if indices.size and (indices.min() < 0 or indices.max() >= size):
            bad = int(np.flatnonzero((indices < 0) | (indices >= size))[0])
            raise FusionValueError(
                f"indices[{bad}]: row {int(indices[bad])} out of range [0, {size})"
            )
        if not (pivot_tol > 0 and np.isfinite(pivot_tol)):
            raise FusionValueError(f"pivot_tol: expected a finite value > 0, got {pivot_tol!r}")
        if not (symmetry_tol >= 0 and np.isfinite(symmetry_tol)):
            raise FusionValueError(
                f"symmetry_tol: expected a finite value >= 0, got {symmetry_tol!r}"
            )
        indptr = indptr.astype(np.int64)
        indices = indices.astype(np.int64)
        cols = np.repeat(np.arange(size, dtype=np.int64), np.diff(indptr))
        key = cols * size + indices
        if np.any(np.diff(key) <= 0):
            bad = int(np.flatnonzero(np.diff(key) <= 0)[0]) + 1
            raise FusionValueError(
                f"indices[{bad}]: row {int(indices[bad])} of column {int(cols[bad])} is not "
                "sorted or duplicated (expected strictly increasing rows per column)"
            )
        tkey = indices * size + cols
        tpos = np.searchsorted(key, tkey)
        tpos_c = np.minimum(tpos, key.size - 1)
        ok = key[tpos_c] == tkey
        if not ok.all():
            bad = int(np.flatnonzero(~ok)[0])
            raise FusionValueError(
                f"pattern entry {bad} (row {int(indices[bad])}, column {int(cols[bad])}) has no "
                "transposed entry: the pattern must be structurally symmetric"
            )
        diag = np.searchsorted(key, np.arange(size, dtype=np.int64) * (size + 1))
        diag_c = np.minimum(diag, key.size - 1)
        if not np.all(key[diag_c] == np.arange(size) * (size + 1)):
            bad = int(np.flatnonzero(key[diag_c] != np.arange(size) * (size + 1))[0])
            raise FusionValueError(
                f"pattern: diagonal entry ({bad}, {bad}) is missing (expected a full diagonal)"
            )
        self.n = n
        self.size = size
        self.N = size // n
        self.pivot_tol = float(pivot_tol)
        self.symmetry_tol = float(symmetry_tol)
        self.indptr = _readonly(indptr)
        self.indices = _readonly(indices)
        self._cols = cols
        self._tpos = tpos_c
        self._diag = diag_c

        # ordering of nodes, expanded to the components (node-major blocks stay contiguous)
        graph = adjacency_from_pattern(indptr, indices, size, n)
        node_order = nested_dissection(graph, node_xyz)
        perm = (node_order[:, None] * n + np.arange(n)[None, :]).ravel()
        pinv = np.empty(size, dtype=np.int64)
        pinv[perm] = np.arange(size, dtype=np.int64)
        self.perm = _readonly(perm)
        self.pinv = _readonly(pinv)

        # permuted pattern C = P A P^T in CSC with sorted rows, and where its values come from
        pr = pinv[indices]
        pc = pinv[cols]
        src = np.lexsort((pr, pc))
        self._src = src
        self._Ai = pr[src]
        self._Ap = np.zeros(size + 1, dtype=np.int64)
        np.cumsum(np.bincount(pc, minlength=size), out=self._Ap[1:])
        self._Adiag = np.flatnonzero(self._Ai == pc[src])

        parent = etree(self._Ap, self._Ai, size)
        Lp, Li, Rp, Rpos, Rcol = symbolic_cholesky(self._Ap, self._Ai, size, parent)
        self.parent = _readonly(parent)
        self._Lp, self._Li, self._Rp, self._Rpos, self._Rcol = Lp, Li, Rp, Rpos, Rcol
        self.nnz_L = int(Lp[-1])
        self.supernodal = bool(supernodal)
        self._sn = supernodes(Lp, parent)
        self.n_supernodes = int(self._sn.size - 1)
        if self.supernodal:
            _, self._xoff, self._up_ptr, self._up_d, self._up_p1, self._up_p2 = supernodal_symbolic(
                Lp, Li, self._sn
            )
        # where each pattern entry of the ORIGINAL matrix sits in L's storage (lower triangle)
        self._zmap = locate(Lp, Li, np.maximum(pr, pc), np.minimum(pr, pc))
        self._zdiag = Lp[:-1][pinv]  # position of the diagonal of original state i

    # ------------------------------------------------------------------ validation
    def _check_data(self, data: np.ndarray) -> np.ndarray:
        data = np.asarray(data)
        if data.shape != (self.indices.size,):
            raise FusionValueError(
                f"data: expected shape ({self.indices.size},) aligned with the pattern, "
                f"got {data.shape}"
            )
        if not np.issubdtype(data.dtype, np.floating) and not np.issubdtype(data.dtype, np.integer):
            raise FusionValueError(f"data: expected real numbers, got dtype {data.dtype}")
        data = data.astype(np.float64, copy=False)
        finite = np.isfinite(data)
        if not finite.all():
            bad = int(np.flatnonzero(~finite)[0])
            raise FusionValueError(
                f"data[{bad}] (row {int(self.indices[bad])}, column {int(self._cols[bad])}): "
                f"expected a finite value, got {data[bad]!r}"
            )
        dt = data[self._tpos]
        scale = np.maximum(np.abs(data), np.abs(dt))
        asym = np.abs(data - dt) > self.symmetry_tol * scale
        if asym.any():
            bad = int(np.flatnonzero(asym)[0])
            raise FusionValueError(
                f"data[{bad}] (row {int(self.indices[bad])}, column {int(self._cols[bad])}) = "
                f"{data[bad]!r} differs from its transpose {dt[bad]!r}: expected a symmetric "
                "matrix"
            )
        return data

    # ------------------------------------------------------------------ numeric
    def factor(self, data: np.ndarray, shift: float = 0.0) -> Factor:
        """Numeric Cholesky factorisation of the matrix with values ``data`` on the pattern.

        Parameters
        ----------
        data : (nnz,) float
            Values aligned with ``indices`` (symmetric).
        shift : float
            Added to every diagonal entry before factoring (``Y + shift*I``), e.g. a weak
            regulariser to rank first views of a not-yet-observable profile.  Default 0.

        Returns
        -------
        Factor

        Raises
        ------
        FusionValueError
            Non-finite or non-symmetric values (the index and value are named), a negative
            shift, or an indefinite matrix.
        NotObservableError
            The matrix is singular to within ``pivot_tol`` (e.g. consistency prior only).
        """
        data = self._check_data(data)
        if not (np.isfinite(shift) and shift >= 0):
            raise FusionValueError(f"shift: expected a finite value >= 0, got {shift!r}")
        Ax = data[self._src]
        if shift:
            Ax = Ax.copy()
            Ax[self._Adiag] += shift
        Lx = np.empty(self.nnz_L, dtype=np.float64)
        if self.supernodal:
            status, pivot, ajj = supernodal_cholesky(
                self._Ap,
                self._Ai,
                Ax,
                self._Lp,
                self._Li,
                self._sn,
                self._xoff,
                self._up_ptr,
                self._up_d,
                self._up_p1,
                self._up_p2,
                Lx,
                self.pivot_tol,
            )
        else:
            status, pivot, ajj = numeric_cholesky(
                self._Ap,
                self._Ai,
                Ax,
                self.size,
                self._Lp,
                self._Li,
                self._Rp,
                self._Rpos,
                self._Rcol,
                Lx,
                self.pivot_tol,
            )
        if status >= 0:
            state = int(self.perm[status])
            node, comp = divmod(state, self.n)
            if ajj < 0 or pivot < -self.pivot_tol * ajj:
                raise FusionValueError(
                    f"data: the matrix is not positive semi-definite (pivot {pivot:.3e} at state "
                    f"index {state}, node {node} component {comp}, diagonal {ajj:.3e}); expected "
                    "an information matrix"
                )
            raise NotObservableError(
                "the information matrix is singular: the profile is not observable yet "
                f"(pivot {pivot:.3e} <= {self.pivot_tol:g} * diagonal {ajj:.3e} at state index "
                f"{state}, node {node} component {comp}, elimination step {status} of "
                f"{self.size}); add at least one genuine observation of every component"
            )
        return Factor(self, Lx, float(pivot))


@dataclass(frozen=True, eq=False)
class Factor:
    """Numeric Cholesky factor ``P Y P^T = L L^T`` of one information matrix.

    Attributes
    ----------
    recovery : SparseRecovery
        The symbolic analysis it belongs to.
    Lx : (nnz_L,) float64
        Values of ``L`` (structure in ``recovery``).
    min_relative_pivot : float
        ``min_j d_j / A_jj`` over the factorisation (a conditioning indicator).
    """

    recovery: SparseRecovery
    Lx: np.ndarray
    min_relative_pivot: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "_Z", None)

    @property
    def n(self) -> int:
        """Block size."""
        return self.recovery.n

    @property
    def size(self) -> int:
        """Order of the matrix, ``N*n``."""
        return self.recovery.size

    def solve(self, b: np.ndarray) -> np.ndarray:
        """Solve ``Y x = b``.

        Parameters
        ----------
        b : (size,) or (size, m) float
            Right-hand side(s); not modified.

        Returns
        -------
        ndarray, same shape as ``b``
        """
        b = np.asarray(b, dtype=np.float64)
        if b.shape[:1] != (self.size,) or b.ndim > 2:
            raise FusionValueError(
                f"b: expected shape ({self.size},) or ({self.size}, m), got {b.shape}"
            )
        if not np.all(np.isfinite(b)):
            bad = int(np.flatnonzero(~np.isfinite(b.reshape(self.size, -1)).all(axis=1))[0])
            raise FusionValueError(f"b[{bad}]: expected finite values, got {b[bad]!r}")
        r = self.recovery
        x = np.ascontiguousarray(b.reshape(self.size, -1)[r.perm])
        solve_lower(r._Lp, r._Li, self.Lx, x)
        solve_lower_transpose(r._Lp, r._Li, self.Lx, x)
        out = np.empty_like(x)
        out[r.perm] = x
        return out.reshape(b.shape)

    def inverse_block(self, states: np.ndarray) -> np.ndarray:
        """``(Y^{-1})[states][:, states]``, a dense covariance block, without the inverse.

        Triangular solves of the unit vectors of ``states``, restricted to the elimination-tree
        ancestors of those states (:func:`fusion.cholesky.inverse_block`).

        Parameters
        ----------
        states : (m,) int
            Distinct state indices in ``[0, size)``.

        Returns
        -------
        (m, m) float64
        """
        s = np.asarray(states)
        if s.ndim != 1 or not (s.size == 0 or np.issubdtype(s.dtype, np.integer)):
            raise FusionValueError(f"states: expected a 1-D integer array, got shape {s.shape}")
        s = s.astype(np.int64)
        if s.size and (s.min() < 0 or s.max() >= self.size):
            i = int(np.flatnonzero((s < 0) | (s >= self.size))[0])
            raise FusionValueError(f"states[{i}]: {s[i]} outside [0, {self.size})")
        r = self.recovery
        pos = r.pinv[s]
        order = np.argsort(pos)
        if np.any(np.diff(pos[order]) == 0):
            raise FusionValueError("states: expected distinct state indices")
        block = inverse_block(r._Lp, r._Li, self.Lx, r.parent, np.ascontiguousarray(pos[order]))
        back = np.empty_like(order)
        back[order] = np.arange(order.size)
        return block[np.ix_(back, back)]

    def logdet(self) -> float:
        """``log det Y`` (natural logarithm)."""
        return 2.0 * float(np.sum(np.log(self.Lx[self.recovery._Lp[:-1]])))

    def _selinv(self) -> np.ndarray:
        Z = self._Z
        if Z is None:
            r = self.recovery
            if r.supernodal:
                Z = takahashi_supernodal(r._Lp, r._Li, self.Lx, r._sn)
            else:
                Z = takahashi(r._Lp, r._Li, self.Lx)
            Z.setflags(write=False)
            object.__setattr__(self, "_Z", Z)
        return Z

    def marginal_variances(self) -> np.ndarray:
        """Diagonal of ``Y^{-1}``, (size,) float64, by selected inversion."""
        return self._selinv()[self.recovery._zdiag]

    def selected_inverse(self) -> np.ndarray:
        """Entries of ``Y^{-1}`` on the pattern of ``Y``.

        Returns
        -------
        (nnz,) float64
            Aligned with the pattern's ``indices``: the node blocks and the edge blocks of the
            covariance.
        """
        return self._selinv()[self.recovery._zmap]

    def selected_inverse_matrix(self) -> sp.csc_matrix:
        """:meth:`selected_inverse` as a (size, size) ``scipy.sparse.csc_matrix``."""
        r = self.recovery
        return sp.csc_matrix(
            (self.selected_inverse(), r.indices.copy(), r.indptr.copy()), shape=(r.size, r.size)
        )

    def covariance(self, idx: np.ndarray) -> np.ndarray:
        """Dense block ``Y^{-1}[idx][:, idx]`` for a few state indices.

        Parameters
        ----------
        idx : (k,) int
            State indices (``node*n + component``).

        Returns
        -------
        (k, k) float64
        """
        idx = np.asarray(idx)
        if idx.ndim != 1:
            raise FusionValueError(f"idx: expected a 1-D integer array, got shape {idx.shape}")
        return self.covariance_blocks(idx[None, :])[0]

    def covariance_blocks(self, idx: np.ndarray, chunk: int = 256) -> np.ndarray:
        """Dense covariance blocks ``Y^{-1}[idx[c]][:, idx[c]]`` for a batch of index sets.

        Entries on the filled pattern of the factor (always the case for a node, a mesh edge or
        a mesh triangle) come from the selected inverse.  Blocks with a pair outside it are
        computed from columns of ``Y^{-1}`` obtained by solves (``chunk`` columns at a time).

        Parameters
        ----------
        idx : (m, k) int
            State indices of each set.
        chunk : int
            Number of right-hand sides per solve for the off-pattern fallback.

        Returns
        -------
        (m, k, k) float64
        """
        idx = np.asarray(idx)
        if idx.ndim != 2 or not np.issubdtype(idx.dtype, np.integer):
            raise FusionValueError(
                f"idx: expected an (m, k) integer array, got shape {idx.shape} dtype {idx.dtype}"
            )
        bad = np.flatnonzero(((idx < 0) | (idx >= self.size)).ravel())
        if bad.size:
            c, a = divmod(int(bad[0]), idx.shape[1])
            raise FusionValueError(
                f"idx[{c}, {a}]: state index {int(idx[c, a])} out of range [0, {self.size})"
            )
        m, k = idx.shape
        r = self.recovery
        p = r.pinv[idx]
        rows = np.maximum(p[:, :, None], p[:, None, :]).ravel()
        cols = np.minimum(p[:, :, None], p[:, None, :]).ravel()
        where = locate(r._Lp, r._Li, rows, cols).reshape(m, k, k)
        out = np.empty((m, k, k))
        found = (where >= 0).all(axis=(1, 2))
        if found.any():
            out[found] = self._selinv()[where[found]]
        if not found.all():
            miss = np.flatnonzero(~found)
            need = np.unique(idx[miss])
            col_of = np.full(self.size, -1, dtype=np.int64)
            col_of[need] = np.arange(need.size)
            sub = np.empty((need.size, need.size))
            for s in range(0, need.size, chunk):
                cols_s = need[s : s + chunk]
                e = np.zeros((self.size, cols_s.size))
                e[cols_s, np.arange(cols_s.size)] = 1.0
                sub[:, s : s + cols_s.size] = self.solve(e)[need]
            loc = col_of[idx[miss]]
            out[miss] = sub[loc[:, :, None], loc[:, None, :]]
        return out
