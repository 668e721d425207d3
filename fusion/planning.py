"""Expected information gain of planned observations, for information-theoretic control.

The paper (sections 2, 5.5 and 6) proposes angular profiles as the state of an
information-theoretic control layer: a vehicle should choose where to fly next by how much
the fused profiles would learn.  This module gives that objective for *predicted*
observations -- the viewing directions (object frame) and variances a candidate path would
produce -- on the profile a vehicle holds now.

Objective
---------
For one object with information matrix ``Y`` and a candidate's predicted observations
``dY = sum_k H_k^T R_k^-1 H_k`` (barycentric or nearest-node ``H_k``, as fused), the expected
gain is the mutual information ``I = 1/2 log(|Y + dY| / |Y|)``.  ``dY`` touches only the few
nodes ``U`` of the cells the directions fall in, so by the matrix determinant lemma

    ``I = 1/2 log det(I + P_UU dY_UU)``,  ``P_UU = (Y^-1)[U][:, U]``.

:class:`GainEvaluator` factors ``Y`` once with the profile's fixed sparse ordering, reads the
covariance block of the union ``W`` of the nodes every candidate touches from columns of
``Y^-1`` obtained by sparse triangular solves (no inverse, no dense determinant of ``Y``), and
evaluates each candidate on its own ``|U| x |U|`` block.  The cost is one factorisation and
``|W|`` solves per object and decision, plus one small determinant per candidate.

The first observation
---------------------
Before any genuine observation ``Y`` is singular (``|Y| = 0``, section 5.5) and every gain is
infinite.  Planning therefore uses a weak Gaussian prior of variance ``prior_var`` on every
node state (``Y + I / prior_var``, a diagonal shift on the same factor), e.g. the square of
a few times the object's nominal area.  All gains, entropies and predicted sigmas of this
module are then finite and comparable across objects.

Pseudo-information
------------------
Another vehicle's announced intention (its chosen orbit) enters as the information its
predicted observations would add: :func:`with_views` returns a copy of the profile with that
information fused (zero measurement, so only ``Y`` matters), on which the vehicle then plans.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from numpy.typing import ArrayLike, NDArray
from threadpoolctl import threadpool_limits

from fusion.errors import FusionValueError
from fusion.mesh import check_directions
from fusion.observation import resolve_method
from fusion.profile import AngularProfile, Method
from fusion.recovery import Factor

__all__ = [
    "GainEvaluator",
    "PredictedViews",
    "best_rate",
    "entropy",
    "planning_factor",
    "predicted_sigma",
    "with_views",
]

_LOG_2PIE = float(np.log(2.0 * np.pi * np.e))
#: Columns of ``Y^-1`` per block of right-hand sides in the covariance solves.
SOLVE_CHUNK = 512


@dataclass(frozen=True)
class PredictedViews:
    """Predicted observations of one object.

    Attributes
    ----------
    directions : (m, 3) float64
        Unit viewing directions, object frame (object to camera).
    variance : (m,) float64
        Predicted observation variance of each (isotropic over the profile's components).
    """

    directions: NDArray[np.float64]
    variance: NDArray[np.float64]

    def __post_init__(self) -> None:
        d = np.asarray(self.directions, dtype=np.float64)
        if d.size == 0:
            d = d.reshape(0, 3)
        else:
            d = check_directions(d)
        v = np.atleast_1d(np.asarray(self.variance, dtype=np.float64))
        if v.shape == (1,) and len(d) != 1:
            v = np.full(len(d), float(v[0]))
        if v.shape != (len(d),):
            raise FusionValueError(
                f"variance: expected shape ({len(d)},) for {len(d)} directions, got {v.shape}"
            )
        bad = ~(np.isfinite(v) & (v > 0))
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise FusionValueError(f"variance[{i}]: expected a finite value > 0, got {v[i]!r}")
        d.setflags(write=False)
        v.setflags(write=False)
        object.__setattr__(self, "directions", d)
        object.__setattr__(self, "variance", v)

    def __len__(self) -> int:
        return len(self.variance)

    @classmethod
    def empty(cls) -> PredictedViews:
        """No observation."""
        return cls(np.zeros((0, 3)), np.zeros(0))

    @classmethod
    def concat(cls, views: Sequence[PredictedViews]) -> PredictedViews:
        """All observations of several predictions."""
        views = [v for v in views if len(v)]
        if not views:
            return cls.empty()
        return cls(
            np.concatenate([v.directions for v in views]),
            np.concatenate([v.variance for v in views]),
        )


def _check_prior(prior_var: float | None) -> float:
    if prior_var is None:
        return 0.0
    if not (isinstance(prior_var, int | float | np.floating) and np.isfinite(prior_var)
            and prior_var > 0):
        raise FusionValueError(f"prior_var: expected a finite variance > 0, got {prior_var!r}")
    return 1.0 / float(prior_var)


def planning_factor(profile: AngularProfile, prior_var: float | None = None) -> Factor:
    """Factor of ``Y + I / prior_var`` on the profile's fixed ordering.

    Parameters
    ----------
    profile : AngularProfile
    prior_var : float, optional
        Weak prior variance per node state; ``None`` factors ``Y`` itself (which raises
        :class:`~fusion.errors.NotObservableError` before the first observation).

    Returns
    -------
    Factor
    """
    return profile.pattern.recovery.factor(profile.data, shift=_check_prior(prior_var))


def entropy(profile: AngularProfile, prior_var: float | None = None) -> float:
    """Differential entropy ``1/2 log((2 pi e)^d / |Y|)`` of the profile (nats).

    Parameters
    ----------
    profile : AngularProfile
    prior_var : float, optional
        As in :func:`planning_factor`.

    Returns
    -------
    float
    """
    f = planning_factor(profile, prior_var)
    return 0.5 * (f.size * _LOG_2PIE - f.logdet())


def with_views(
    profile: AngularProfile, views: Sequence[PredictedViews], method: Method | None = None
) -> AngularProfile:
    """A copy of ``profile`` with the information of predicted observations fused.

    The measurement is zero (only ``Y`` matters for planning); the caller's profile is not
    changed.

    Parameters
    ----------
    profile : AngularProfile
    views : sequence of PredictedViews
    method : {"nearest", "barycentric"}, optional
        Observation model, as in :meth:`AngularProfile.observe`.

    Returns
    -------
    AngularProfile
    """
    out = profile.copy()
    v = PredictedViews.concat(list(views))
    if len(v):
        out.observe(v.directions, np.zeros((len(v), out.n)), v.variance, method=method)
    return out


def predicted_sigma(
    profile: AngularProfile,
    views: Sequence[PredictedViews],
    prior_var: float | None = None,
    method: Method | None = None,
) -> NDArray[np.float64]:
    """Posterior marginal sigma, (N, n), after the predicted observations.

    Parameters
    ----------
    profile : AngularProfile
        Current information.
    views : sequence of PredictedViews
    prior_var : float, optional
        As in :func:`planning_factor`.
    method : optional
        Observation model.

    Returns
    -------
    (N, n) float64
    """
    p = with_views(profile, views, method)
    var = planning_factor(p, prior_var).marginal_variances()
    return np.sqrt(var).reshape(p.mesh.N, p.n)


class GainEvaluator:
    """Expected information gains of many candidate observation sets on one profile.

    Parameters
    ----------
    profile : AngularProfile
        The information held now (own plus fused, plus any pseudo-information).
    prior_var : float, optional
        Weak prior variance per node state (see the module notes); needed before the first
        observation.
    method : {"nearest", "barycentric"}, optional
        Observation model of the predictions (default: as :meth:`AngularProfile.observe`).

    Attributes
    ----------
    factor : Factor
        Factor of the planning information matrix.
    last_union : int
        Nodes in the union ``W`` of the last :meth:`gains` call (covariance columns solved).
    """

    def __init__(
        self,
        profile: AngularProfile,
        prior_var: float | None = None,
        method: Method | None = None,
    ) -> None:
        if not isinstance(profile, AngularProfile):
            raise FusionValueError(f"profile: expected an AngularProfile, got {type(profile)}")
        self.profile = profile
        self.factor = planning_factor(profile, prior_var)
        self.method: Method = resolve_method(profile.mesh, method)  # the one default
        self.last_union = 0

    def _locate(self, directions: NDArray) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
        """Cell nodes (m, k) and weights (m, k) of directions (one batched mesh query)."""
        mesh = self.profile.mesh
        if self.method == "nearest":
            return mesh.nearest(directions)[:, None], np.ones((len(directions), 1))
        return mesh.barycentric(directions)

    @staticmethod
    def _local(nodes: NDArray, w: NDArray, variance: NDArray
               ) -> tuple[NDArray[np.int64], sp.csr_matrix]:
        """Touched nodes U (sorted) and the node-level information block dY_UU (sparse)."""
        U, inv = np.unique(nodes, return_inverse=True)
        inv = inv.reshape(nodes.shape)
        k = nodes.shape[1]
        wr = w / np.sqrt(variance)[:, None]
        rows = np.repeat(inv, k, axis=1).ravel()
        cols = np.tile(inv, (1, k)).ravel()
        vals = (wr[:, :, None] * wr[:, None, :]).ravel()
        D = np.bincount(rows * U.size + cols, weights=vals, minlength=U.size * U.size)
        # sparse: each observation couples only the k nodes of its cell
        return U, sp.csr_matrix(D.reshape(U.size, U.size))

    def _covariance(self, W: NDArray[np.int64]) -> NDArray[np.float64]:
        """``(Y^-1)[S][:, S]`` for the states S of nodes W, by chunked sparse solves."""
        n = self.factor.n
        S = (W[:, None] * n + np.arange(n)[None, :]).ravel()
        out = np.empty((S.size, S.size))
        for s in range(0, S.size, SOLVE_CHUNK):
            cols = S[s : s + SOLVE_CHUNK]
            e = np.zeros((self.factor.size, cols.size))
            e[cols, np.arange(cols.size)] = 1.0
            out[:, s : s + cols.size] = self.factor.solve(e)[S]
        return out

    def gains(self, candidates: Sequence[PredictedViews | None]) -> NDArray[np.float64]:
        """Expected gain ``1/2 log(|Y + dY_c| / |Y|)`` of each candidate (nats).

        Parameters
        ----------
        candidates : sequence of PredictedViews or None
            Predicted observations of this object by each candidate (None or empty: no view).

        Returns
        -------
        (m,) float64
            Gains in nats (0 for a candidate without a view).
        """
        n = self.factor.n
        used_i = []
        for i, c in enumerate(candidates):
            if c is None or len(c) == 0:
                continue
            if not isinstance(c, PredictedViews):
                raise FusionValueError(
                    f"candidates[{i}]: expected PredictedViews or None, got {type(c).__name__}"
                )
            used_i.append(i)
        local: list[tuple[NDArray, NDArray] | None] = [None] * len(candidates)
        if used_i:
            nodes, w = self._locate(np.concatenate([candidates[i].directions for i in used_i]))
            start = 0
            for i in used_i:
                c = candidates[i]
                sl = slice(start, start + len(c))
                local[i] = self._local(nodes[sl], w[sl], c.variance)
                start += len(c)
        out = np.zeros(len(local))
        used = [u for u in local if u is not None]
        if not used:
            self.last_union = 0
            return out
        W = np.unique(np.concatenate([u[0] for u in used]))
        self.last_union = int(W.size)
        P = self._covariance(W)
        eye_n = np.eye(n)
        # many small dense determinants: one BLAS thread each is much faster than a pool
        with threadpool_limits(limits=1, user_api="blas"):
            self._determinants(local, W, P, eye_n, out)
        return out

    @staticmethod
    def _determinants(local, W, P, eye_n, out) -> None:
        n = eye_n.shape[0]
        for i, u in enumerate(local):
            if u is None:
                continue
            U, D = u
            loc = np.searchsorted(W, U)
            st = (loc[:, None] * n + np.arange(n)[None, :]).ravel()
            Pu = P[np.ix_(st, st)]
            Du = sp.kron(D, sp.csr_matrix(eye_n), format="csr") if n > 1 else D
            # I + P D, with D P (sparse x dense) = (P D)^T as both are symmetric
            M = (Du @ Pu).T
            M[np.diag_indices_from(M)] += 1.0
            sign, ld = np.linalg.slogdet(M)
            if sign <= 0:  # pragma: no cover - I + P D has a positive spectrum (P, D PSD)
                raise FusionValueError(f"candidates[{i}]: non-positive determinant {sign}")
            out[i] = 0.5 * ld


def best_rate(gains: ArrayLike, costs: ArrayLike) -> tuple[int, NDArray[np.float64]]:
    """The candidate of largest gain per second.

    Parameters
    ----------
    gains : (m,) float
        Expected gains (nats), summed over objects.
    costs : (m,) float
        Costs in seconds (flight plus transit), > 0.

    Returns
    -------
    best : int
        Index of the largest ``gains / costs`` (the first among exact ties).
    rates : (m,) float64
        Gain per second of every candidate.
    """
    g = np.asarray(gains, dtype=np.float64)
    c = np.asarray(costs, dtype=np.float64)
    if g.ndim != 1 or g.shape != c.shape or g.size == 0:
        raise FusionValueError(
            f"gains, costs: expected two non-empty (m,) arrays, got {g.shape} and {c.shape}"
        )
    bad = ~(np.isfinite(c) & (c > 0))
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise FusionValueError(f"costs[{i}]: expected a finite cost > 0 s, got {c[i]!r}")
    bad = ~np.isfinite(g)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise FusionValueError(f"gains[{i}]: expected a finite gain, got {g[i]!r}")
    rates = g / c
    return int(np.argmax(rates)), rates
