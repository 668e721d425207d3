"""Covariance intersection on the profile's fixed sparsity pattern.

``Y = w Ya + (1 - w) Yb``, ``y = w ya + (1 - w) yb`` with ``w`` in [0, 1] chosen to maximise
``log det Y`` (equivalently minimise the determinant of the fused covariance). ``log det`` is
concave in ``w`` on the PSD cone, so a golden-section search finds the global maximum; the end
points are compared too. Both operands share the prior ``P`` (common knowledge), so
``Y = P + w A + (1 - w) B`` (``A``, ``B`` observation information): the prior is counted once
and the result keeps the sparsity pattern. For any correlation between ``A`` and ``B`` the
result is conservative (Julier & Uhlmann 1997).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray
from scipy.sparse.linalg import splu

from fusion.errors import FusionValueError, NotObservableError

_GOLD = (math.sqrt(5.0) - 1.0) / 2.0


def sparse_logdet(Y: sp.spmatrix) -> float:
    """``log det Y`` of a sparse symmetric matrix; ``-inf`` unless positive definite.

    Uses a sparse LU in symmetric mode (minimum degree on ``A + A^T``, no pivoting off the
    diagonal), whose pivots are those of the Cholesky factorisation: all positive iff ``Y`` is
    positive definite. A pivot below ``s * eps * max pivot`` counts as zero (numerically
    singular).

    Parameters
    ----------
    Y : (s, s) sparse matrix
    """
    try:
        lu = splu(
            sp.csc_matrix(Y),
            permc_spec="MMD_AT_PLUS_A",
            diag_pivot_thresh=0.0,
            options={"SymmetricMode": True},
        )
    except RuntimeError:  # exactly singular
        return -math.inf
    d = lu.U.diagonal()
    if not np.all(d > d.max(initial=0.0) * d.size * np.finfo(np.float64).eps):
        return -math.inf
    return float(np.sum(np.log(d)))


@dataclass(frozen=True)
class CIResult:
    """Outcome of one covariance intersection.

    Attributes
    ----------
    w : float
        Weight of operand a.
    logdet : float
        ``log det`` of the fused information matrix.
    logdet_a, logdet_b : float
        ``log det`` of the operands (``-inf`` if singular).
    obs_data : (nnz,) float64
        Fused observation information on the pattern (prior excluded).
    obs_y : (size,) float64
        Fused observation information vector.
    """

    w: float
    logdet: float
    logdet_a: float
    logdet_b: float
    obs_data: NDArray[np.float64]
    obs_y: NDArray[np.float64]


def ci_weight(f, tol: float = 1e-4, max_iter: int = 100) -> tuple[float, float, float, float]:
    """Maximise a concave function ``f`` on [0, 1] by golden-section search.

    Returns
    -------
    w, f(w), f(1), f(0) : float
        The arg max (end points included) and the values at it and at the end points.
    """
    if not (0.0 < tol < 0.5):
        raise FusionValueError(f"tol={tol} must be in (0, 0.5)")
    f0, f1 = f(0.0), f(1.0)
    a, b = 0.0, 1.0
    c, d = b - _GOLD * (b - a), a + _GOLD * (b - a)
    fc, fd = f(c), f(d)
    for _ in range(max_iter):
        if b - a <= tol:
            break
        if fc >= fd:
            b, d, fd = d, c, fc
            c = b - _GOLD * (b - a)
            fc = f(c)
        else:
            a, c, fc = c, d, fd
            d = a + _GOLD * (b - a)
            fd = f(d)
    w, fw = (c, fc) if fc >= fd else (d, fd)
    if f0 > fw:
        w, fw = 0.0, f0
    if f1 > fw:
        w, fw = 1.0, f1
    return w, fw, f1, f0


def ci_fuse(
    template,
    prior_data: NDArray[np.float64],
    a_data: NDArray[np.float64],
    a_y: NDArray[np.float64],
    b_data: NDArray[np.float64],
    b_y: NDArray[np.float64],
    tol: float = 1e-4,
) -> CIResult:
    """Covariance intersection of two profiles sharing ``prior_data`` and the pattern.

    Parameters
    ----------
    template : AngularProfile
        Supplies the pattern (``indptr``, ``indices``, ``size``) and, where it has one, the
        pattern's sparse Cholesky (``template.pattern.recovery``) for ``log det``; otherwise
        :func:`sparse_logdet` is used.
    prior_data : (nnz,) float64
        Common consistency prior on the pattern.
    a_data, b_data : (nnz,) float64
        Observation information of the operands (prior excluded).
    a_y, b_y : (size,) float64
    tol : float
        Tolerance on ``w``.

    Raises
    ------
    NotObservableError
        Both operands are singular, so no weight gives a proper estimate.
    """
    size = int(template.size)
    indptr, indices = template.indptr, template.indices
    recovery = getattr(getattr(template, "pattern", None), "recovery", None)

    def logdet(w: float) -> float:
        data = prior_data + w * a_data + (1.0 - w) * b_data
        if recovery is None:
            return sparse_logdet(sp.csc_matrix((data, indices, indptr), shape=(size, size)))
        try:
            return float(recovery.factor(data).logdet())
        except NotObservableError:
            return -math.inf

    w, fw, fa, fb = ci_weight(logdet, tol=tol)
    if fw == -math.inf:
        raise NotObservableError(
            "covariance intersection: both information matrices are singular for every weight"
        )
    return CIResult(
        w=float(w),
        logdet=float(fw),
        logdet_a=float(fa),
        logdet_b=float(fb),
        obs_data=w * a_data + (1.0 - w) * b_data,
        obs_y=w * a_y + (1.0 - w) * b_y,
    )
