r"""Relative biases shared by a source's observations, considered (not estimated) in the sigma.

Model
-----
A source ``c`` (one vehicle's camera observing one object during its passes) sees the object at
nearly one operating point (range, elevation, roll, light, surroundings) while the azimuth sweeps
round. The area model's residual at that operating point does not average out over the pass: the
observations carry a common relative bias, ``z_i = a_i (1 + b_c) + w_i`` with ``b_c ~ N(0,
s_c^2)`` independent between sources and ``w_i`` the white noise of variance ``R_i`` the filter
fuses. The filter's estimate is linear in the information vector, ``xhat = P y`` (``P`` the
posterior covariance: ``Y^-1``, or with a trend the trend-integrated one), and ``y = sum_c y_c``
with ``y_c = sum_{i in c} H_i^T R_i^-1 z_i``. A bias ``b_c`` scales the source's data, so it
moves the estimate by exactly ``b_c P y_c`` (to first order in ``z_i ~ a_i``: the bias is
relative to the area, not to the noisy observation). The estimate's error covariance is then

    P + sum_c s_c^2 (P y_c)(P y_c)^T,

the "consider" covariance of a Schmidt filter (Schmidt 1966; Tapley, Schutz and Born 2004,
6.8): the bias is not estimated (a single source's bias is confounded with the profile's own
scale, so the data cannot estimate it), its uncertainty is carried into the sigma. The mean is
unchanged. :func:`consider_bias` adds the marginal part, ``s_c^2 (P y_c)_k^2`` per state ``k``.

Decentralised fusion: the nodes exchange ``(Y, y)`` summed over sources; the term needs each
source's own ``y_c`` (``N n`` numbers per object and source), which the channel does not carry.
It is applied where every source's own information is known: at the end of a run, from the
sources' own profiles (:mod:`sim.evaluate`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fusion.errors import FusionValueError
from fusion.profile import AngularProfile, Estimate

__all__ = ["consider_bias", "considered_covariance"]


def _checked_sources(profile: AngularProfile, sources: Sequence[tuple[ArrayLike, float]]
                     ) -> tuple[list[NDArray[np.float64]], list[float]]:
    """The sources' ``y_c`` and ``s_c`` (those with ``s_c > 0``), checked (see
    :func:`consider_bias`)."""
    size = profile.size
    ys, sds = [], []
    for i, src in enumerate(sources):
        try:
            y_c, s_c = src
        except (TypeError, ValueError):
            raise FusionValueError(f"sources[{i}]: expected (y_c, s_c); got {src!r}") from None
        y = np.asarray(y_c, dtype=np.float64)
        if y.shape != (size,):
            raise FusionValueError(f"sources[{i}]: y_c has shape {y.shape}, expected ({size},)")
        if not np.isfinite(y).all():
            k = int(np.flatnonzero(~np.isfinite(y))[0])
            raise FusionValueError(f"sources[{i}]: y_c[{k}] = {float(y[k])!r}, expected finite")
        s = float(s_c)
        if not (math.isfinite(s) and s >= 0.0):
            raise FusionValueError(f"sources[{i}]: s_c = {s_c!r}, expected a finite number >= 0")
        if s > 0.0:
            ys.append(y)
            sds.append(s)
    return ys, sds


def _solve(profile: AngularProfile):
    """``b -> P b``: the posterior covariance (trend-integrated with a trend) applied to ``b``."""
    post = profile.posterior()
    return post.solve if post is not None else profile.factor().solve


def consider_bias(profile: AngularProfile, estimate: Estimate,
                  sources: Sequence[tuple[ArrayLike, float]]) -> Estimate:
    """The estimate with each source's relative bias carried into its marginal variances.

    Parameters
    ----------
    profile : AngularProfile
        The profile ``estimate`` was recovered from (its posterior operator is applied to each
        source's information vector).
    estimate : Estimate
        ``profile.estimate()``.
    sources : sequence of (y_c, s_c)
        Each source's own information vector ``y_c`` (``(N n,)``: the ``y`` of a profile that
        holds that source's observations only) and the relative sd ``s_c >= 0`` of its bias.

    Returns
    -------
    Estimate
        Same mean, ``logdet`` and trend coefficients; ``var + sum_c s_c^2 (P y_c)^2``
        (``(N, n)``).

    Raises
    ------
    FusionValueError
        A ``y_c`` of the wrong shape or not finite, or an ``s_c`` not finite and >= 0 (the
        message names the source's index and the value).
    """
    ys, sds = _checked_sources(profile, sources)
    if not ys:
        return estimate
    J = np.asarray(_solve(profile)(np.column_stack(ys))).reshape(profile.size, len(ys))
    add = (J**2) @ np.square(sds)
    return Estimate(mean=estimate.mean, var=estimate.var + add.reshape(estimate.var.shape),
                    logdet=estimate.logdet, trend_coef=estimate.trend_coef)


def considered_covariance(profile: AngularProfile, states: ArrayLike,
                          sources: Sequence[tuple[ArrayLike, float]] = ()
                          ) -> NDArray[np.float64]:
    """The error covariance of the estimate at some states, biases considered.

    ``P[s, s] + sum_c s_c^2 (P y_c)[s] (P y_c)[s]^T``: the block of the consider covariance
    (module notes) whose diagonal is what :func:`consider_bias` gives. Node errors of a profile
    are strongly correlated (the consistency prior spreads each observation over its
    neighbours; a source's bias moves every node it informs the same way), and this block is
    what says how much.

    Parameters
    ----------
    profile : AngularProfile
        A profile with observations (its posterior, trend-integrated with a trend).
    states : (m,) array_like of int
        State indices ``node * n + component``, each in ``[0, N n)``.
    sources : sequence of (y_c, s_c)
        As for :func:`consider_bias`; none: the filter's own covariance.

    Returns
    -------
    (m, m) float64
        Symmetric positive semi-definite covariance.

    Raises
    ------
    FusionValueError
        A state index out of range or not an integer, or a bad source (as
        :func:`consider_bias`).
    NotObservableError
        The profile has no posterior (no genuine observation yet).
    """
    idx = np.asarray(states)
    if idx.ndim != 1 or (idx.size and not np.issubdtype(idx.dtype, np.integer)):
        raise FusionValueError(f"states: expected a 1-D array of integers; got {idx.dtype} "
                               f"with shape {idx.shape}")
    bad = (idx < 0) | (idx >= profile.size)
    if bad.any():
        k = int(np.flatnonzero(bad)[0])
        raise FusionValueError(f"states[{k}] = {int(idx[k])}, expected 0 <= index < "
                               f"{profile.size}")
    ys, sds = _checked_sources(profile, sources)
    solve = _solve(profile)
    unit = np.zeros((profile.size, idx.size))
    unit[idx, np.arange(idx.size)] = 1.0
    cov = np.asarray(solve(unit)).reshape(profile.size, idx.size)[idx]
    if ys:
        J = np.asarray(solve(np.column_stack(ys))).reshape(profile.size, len(ys))[idx]
        cov = cov + (J * np.square(sds)) @ J.T
    return 0.5 * (cov + cov.T)
