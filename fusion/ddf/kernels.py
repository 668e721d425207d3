"""Numba kernels of the message receive path: one O(k) pass to check, one to apply.

:func:`check_entries` validates every entry of a message before anything changes;
:func:`apply_channel` and :func:`apply_ci` then update the node's arrays in place.
"""

from __future__ import annotations

import numba
import numpy as np

OK = 0
BAD_DATA_ORDER = 1
BAD_DATA_RANGE = 2
BAD_Y_ORDER = 3
BAD_Y_RANGE = 4
NON_FINITE_DATA = 5
NON_FINITE_Y = 6
NO_TRANSPOSE = 7
ASYMMETRIC = 8
NEGATIVE_DIAGONAL = 9


@numba.njit(cache=True, nogil=True)
def check_entries(didx, dval, yidx, yval, nnz, size, tpos, is_diag, rtol):  # pragma: no cover
    """Validate a message's entries; return ``(code, position)`` of the first problem.

    Parameters
    ----------
    didx : (kd,) int32
        Must be strictly increasing in ``[0, nnz)`` and closed under ``tpos``.
    dval : (kd,) float64
        Finite; ``|dval[i] - dval[transpose]| <= rtol * max|dval|``; diagonal entries
        ``>= -rtol * max|dval|``.
    yidx : (ky,) int32
        Strictly increasing in ``[0, size)``.
    yval : (ky,) float64
        Finite.
    nnz, size : int
    tpos : (nnz,) int64
        Position of the transposed entry.
    is_diag : (nnz,) bool
    rtol : float

    Returns
    -------
    code : int
        :data:`OK` or one of the ``BAD_*`` / ``NON_FINITE_*`` / ... codes.
    position : int
        Index into the message arrays of the offending entry (-1 when OK).
    """
    kd = didx.shape[0]
    scale = 0.0
    prev = -1
    for i in range(kd):
        p = didx[i]
        if p <= prev:
            return BAD_DATA_ORDER, i
        if p >= nnz:
            return BAD_DATA_RANGE, i
        prev = p
        v = dval[i]
        if not np.isfinite(v):
            return NON_FINITE_DATA, i
        a = abs(v)
        if a > scale:
            scale = a
    prev = -1
    for i in range(yidx.shape[0]):
        p = yidx[i]
        if p <= prev:
            return BAD_Y_ORDER, i
        if p >= size:
            return BAD_Y_RANGE, i
        prev = p
        if not np.isfinite(yval[i]):
            return NON_FINITE_Y, i
    tol = rtol * scale
    for i in range(kd):
        p = didx[i]
        t = tpos[p]
        if t == p:
            if is_diag[p] and dval[i] < -tol:
                return NEGATIVE_DIAGONAL, i
            continue
        lo = 0
        hi = kd
        while lo < hi:
            mid = (lo + hi) >> 1
            if didx[mid] < t:
                lo = mid + 1
            else:
                hi = mid
        if lo == kd or didx[lo] != t:
            return NO_TRANSPOSE, i
        if abs(dval[i] - dval[lo]) > tol:
            return ASYMMETRIC, i
    return OK, -1


@numba.njit(cache=True, nogil=True)
def apply_channel(didx, dval, yidx, yval, recv_d, recv_y, t_d, t_y, p_d, p_y):  # pragma: no cover
    """Overwrite the received stream on the entries and add the increments to ``T`` and the profile.

    Parameters
    ----------
    didx, dval, yidx, yval
        Checked message entries.
    recv_d : (nnz,) float64, recv_y : (size,) float64
        The stream's received values (updated).
    t_d, t_y, p_d, p_y
        The node's observation information and the profile's ``data`` / ``y`` (updated).
    """
    for i in range(didx.shape[0]):
        p = didx[i]
        d = dval[i] - recv_d[p]
        recv_d[p] = dval[i]
        t_d[p] += d
        p_d[p] += d
    for i in range(yidx.shape[0]):
        p = yidx[i]
        d = yval[i] - recv_y[p]
        recv_y[p] = yval[i]
        t_y[p] += d
        p_y[p] += d


@numba.njit(cache=True, nogil=True)
def apply_ci(didx, dval, yidx, yval, recv_d, recv_y):  # pragma: no cover
    """Overwrite the received (CI) stream on the entries."""
    for i in range(didx.shape[0]):
        recv_d[didx[i]] = dval[i]
    for i in range(yidx.shape[0]):
        recv_y[yidx[i]] = yval[i]
