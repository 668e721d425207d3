r"""What NEES an honest estimator gives when its node errors are correlated.

A profile's ``nees`` is the mean of ``e_i^2 / sigma_i^2`` over its ``m`` scored nodes. If the
errors ``e`` are Gaussian with the covariance ``C`` the estimator claims (its posterior, the
considered biases included: :func:`fusion.considered_covariance`) and ``sigma_i^2 = C_ii``, then

    nees = (1/m) sum_j lambda_j chi2_1,j

with ``lambda_j`` the eigenvalues of the correlation matrix ``rho = D^-1/2 C D^-1/2`` (they sum
to ``m``): its mean is 1, its variance ``2 sum_ij rho_ij^2 / m^2``. Independent nodes give the
variance ``2 / m``; a profile whose error is one shared bias (every node moved together) gives
2, the variance of a single chi-square. The correlation is what the *effective degrees of
freedom* say:

    dof = m^2 / sum_ij rho_ij^2        (1 <= dof <= m)

and the NEES is approximated by ``chi2_dof / dof`` (Satterthwaite 1946; Box 1954: the
two-moment match of a weighted sum of chi-squares). ``interval`` is its central 95 % range,
``p`` the two-sided probability of a NEES at least as far out as the one scored. Pooling
objects (weights = scored nodes, objects independent under the model) adds the variances:
``dof_pooled = M^2 / sum_o (m_o^2 / dof_o)``, ``M = sum_o m_o``.

A per-object NEES outside fixed bounds (0.25 .. 3, say) is then a gross miscalibration only
where ``interval`` lies inside them; with ``dof`` near 1 an honest estimator falls below 0.25
with probability 0.38.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike
from scipy import stats

__all__ = ["NeesReference", "dof_reference", "nees_reference", "pooled_reference", "ratio_within"]

#: Central probability of :attr:`NeesReference.interval`.
LEVEL = 0.95


@dataclass(frozen=True)
class NeesReference:
    """The NEES distribution of an honest estimator, ``chi2_dof / dof``.

    Attributes
    ----------
    dof : float
        Effective degrees of freedom (module notes), ``>= 1``.
    interval : (float, float)
        Central :data:`LEVEL` range of the NEES.
    """

    dof: float
    interval: tuple[float, float]

    def p_value(self, nees: float) -> float:
        """Two-sided probability of a NEES at least as far from the bulk as ``nees``."""
        if not math.isfinite(nees):
            return float("nan")
        cdf = float(stats.chi2.cdf(nees * self.dof, self.dof))
        return float(min(1.0, 2.0 * min(cdf, 1.0 - cdf)))

    def p_within(self, low: float, high: float) -> float:
        """Probability that an honest estimator's NEES lies within ``[low, high]`` (a target's
        bounds: how often an honest estimator meets it). The two-moment match is coarse for a
        few dominant eigenvalues (within about 0.06 of Monte Carlo draws in the tests).

        Raises
        ------
        ValueError
            Bounds not finite, or ``0 <= low <= high`` not holding.
        """
        if not (math.isfinite(low) and math.isfinite(high) and 0.0 <= low <= high):
            raise ValueError(f"bounds ({low!r}, {high!r}): expected finite 0 <= low <= high")
        lo, hi = stats.chi2.cdf([low * self.dof, high * self.dof], self.dof)
        return float(hi - lo)


def dof_reference(dof: float) -> NeesReference:
    """The reference of ``dof`` effective degrees of freedom (a finite number ``>= 1``).

    Raises
    ------
    ValueError
        ``dof`` not finite or below 1.
    """
    if not (math.isfinite(dof) and dof >= 1.0):
        raise ValueError(f"dof = {dof!r}, expected a finite number >= 1")
    a = (1.0 - LEVEL) / 2.0
    lo, hi = stats.chi2.ppf([a, 1.0 - a], dof) / dof
    return NeesReference(dof=float(dof), interval=(float(lo), float(hi)))


def nees_reference(cov: ArrayLike) -> NeesReference:
    """The reference distribution of the NEES over nodes whose errors have covariance ``cov``.

    Parameters
    ----------
    cov : (m, m) array_like
        The claimed error covariance of the scored nodes (symmetric, positive diagonal).

    Returns
    -------
    NeesReference

    Raises
    ------
    ValueError
        ``cov`` not square, empty, not finite, or with a diagonal entry ``<= 0`` (named by
        index).
    """
    c = np.asarray(cov, dtype=np.float64)
    if c.ndim != 2 or c.shape[0] != c.shape[1] or c.shape[0] == 0:
        raise ValueError(f"cov: expected a non-empty (m, m) matrix; got shape {c.shape}")
    if not np.isfinite(c).all():
        i, j = np.argwhere(~np.isfinite(c))[0]
        raise ValueError(f"cov[{i}, {j}] = {float(c[i, j])!r}, expected finite")
    d = np.diag(c)
    if (d <= 0).any():
        k = int(np.flatnonzero(d <= 0)[0])
        raise ValueError(f"cov[{k}, {k}] = {float(d[k])!r}, expected a variance > 0")
    s = 1.0 / np.sqrt(d)
    rho2 = float(np.sum(np.square(c * s[:, None] * s[None, :])))
    m = c.shape[0]
    return dof_reference(min(max(m * m / rho2, 1.0), float(m)))


def pooled_reference(nodes: Sequence[int], dofs: Sequence[float]) -> NeesReference:
    """The reference of a node-weighted mean of independent objects' NEES.

    Parameters
    ----------
    nodes : sequence of int
        Each object's scored nodes ``m_o`` (> 0).
    dofs : sequence of float
        Each object's :attr:`NeesReference.dof`.

    Raises
    ------
    ValueError
        Lengths differ, nothing to pool, or a value out of range (named by index).
    """
    m = np.asarray(nodes, dtype=np.float64)
    v = np.asarray(dofs, dtype=np.float64)
    if m.shape != v.shape or m.ndim != 1 or m.size == 0:
        raise ValueError(f"nodes and dofs: expected two equal non-empty lists; got {m.shape} "
                         f"and {v.shape}")
    for name, arr in (("nodes", m), ("dofs", v)):
        bad = ~(np.isfinite(arr) & (arr > 0))
        if bad.any():
            k = int(np.flatnonzero(bad)[0])
            raise ValueError(f"{name}[{k}] = {float(arr[k])!r}, expected a finite number > 0")
    return dof_reference(max(float(m.sum() ** 2 / np.sum(m * m / v)), 1.0))


def ratio_within(dof_a: float, dof_b: float, factor: float = 1.5) -> float:
    """Probability that two independent honest NEES agree within ``factor``.

    With ``nees_a ~ chi2_a / a`` and ``nees_b ~ chi2_b / b`` independent (the references of
    two runs of one object, :attr:`NeesReference.dof`), their ratio is ``F(a, b)``; this is
    ``P(1 / factor <= nees_a / nees_b <= factor)``.

    Raises
    ------
    ValueError
        A dof not finite and > 0, or ``factor`` not finite and >= 1.
    """
    for name, v in (("dof_a", dof_a), ("dof_b", dof_b)):
        if not (math.isfinite(v) and v > 0):
            raise ValueError(f"{name} = {v!r}, expected a finite number > 0")
    if not (math.isfinite(factor) and factor >= 1.0):
        raise ValueError(f"factor = {factor!r}, expected a finite number >= 1")
    f = stats.f(dof_a, dof_b)
    return float(f.cdf(factor) - f.cdf(1.0 / factor))
