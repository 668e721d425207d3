"""Observation variances with a systematic part shared by a window of observations.

An observation's error ``e_i = s_w + w_i`` is a systematic part ``s_w`` common to every
observation of its window ``w`` (the same camera, object and geometry) plus a white part
``w_i``; ``Var(s_w) = R_s``, ``Var(w_i) = R_w``. Fused as independent with ``R = R_s + R_w``
each, ``L`` observations of one window claim the variance ``(R_s + R_w) / L`` for their mean,
whose actual variance is ``R_s + R_w / L``: an information filter over thousands of
observations claims far too small a sigma. Fusing each with the inflated variance

    R' = R_w + L R_s

gives their (equal-weight) mean the information ``L / R' = 1 / (R_s + R_w / L)``, exactly the
inverse of its actual variance; the estimate itself is unchanged within a window (equal weights
stay equal). For unequal ``R_i`` within a window the same rule is applied per observation with
its own ``R_i`` split by ``sys_frac``.
"""

from __future__ import annotations

from collections.abc import Hashable, Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fusion.errors import FusionValueError

__all__ = ["window_inflated_variance"]


def window_inflated_variance(variance: ArrayLike, sys_frac: ArrayLike,
                             windows: Sequence[Hashable]) -> NDArray[np.float64]:
    """Inflate each observation's variance for the systematic part its window shares.

    Parameters
    ----------
    variance : (m,) array_like
        Each observation's total variance ``R = R_s + R_w`` (> 0, finite).
    sys_frac : float or (m,) array_like
        ``R_s / R``, the systematic fraction, ``0 <= sys_frac < 1`` (0: white, ``R`` back); one
        for all or one per observation (each window's observations should share it).
    windows : sequence of m hashables
        The window of each observation; observations with equal keys share ``s``.

    Returns
    -------
    (m,) float64
        ``R' = (1 - sys_frac) R + L sys_frac R``, ``L`` the number of observations in the
        observation's window.

    Raises
    ------
    FusionValueError
        A non-finite or non-positive variance (its index and value), ``sys_frac`` outside
        ``[0, 1)``, or ``windows`` of another length.
    """
    R = np.asarray(variance, dtype=np.float64)
    if R.ndim != 1:
        raise FusionValueError(f"variance: expected shape (m,), got {R.shape}")
    bad = np.flatnonzero(~(np.isfinite(R) & (R > 0)))
    if bad.size:
        raise FusionValueError(f"variance[{int(bad[0])}]={float(R[bad[0]])!r}, expected finite > 0")
    f = np.asarray(sys_frac, dtype=np.float64)
    if f.shape not in ((), R.shape):
        raise FusionValueError(f"sys_frac: expected a number or shape {R.shape}, got {f.shape}")
    bad = np.flatnonzero(~(np.isfinite(f) & (f >= 0.0) & (f < 1.0)).ravel())
    if bad.size:
        at = "" if f.ndim == 0 else f"[{int(bad[0])}]"
        raise FusionValueError(f"sys_frac{at}={float(f.ravel()[bad[0]])!r}, "
                               "expected 0 <= sys_frac < 1")
    if len(windows) != R.size:
        raise FusionValueError(f"windows: {len(windows)} keys for {R.size} variances")
    count: dict[Hashable, int] = {}
    for k in windows:
        count[k] = count.get(k, 0) + 1
    L = np.fromiter((count[k] for k in windows), dtype=np.float64, count=R.size)
    return (1.0 - f) * R + L * f * R
