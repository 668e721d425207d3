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
from numpy.typing import ArrayLike

from fusion.errors import FusionValueError
from fusion.profile import AngularProfile, Estimate

__all__ = ["consider_bias"]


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
    if not ys:
        return estimate
    post = profile.posterior()
    solve = post.solve if post is not None else profile.factor().solve
    J = np.asarray(solve(np.column_stack(ys))).reshape(size, len(ys))
    add = (J**2) @ np.square(sds)
    return Estimate(mean=estimate.mean, var=estimate.var + add.reshape(estimate.var.shape),
                    logdet=estimate.logdet, trend_coef=estimate.trend_coef)
