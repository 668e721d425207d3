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
from functools import cache

import numba
import numpy as np
from numpy.typing import ArrayLike, NDArray
from threadpoolctl import ThreadpoolController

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


@cache
def _blas() -> ThreadpoolController:
    """The loaded BLAS / LAPACK libraries, searched once per process.

    The search (every loaded shared object) costs milliseconds, more than some gain
    evaluations; the LAPACK that the numba kernels call (SciPy's) is loaded first so that
    the search finds it.
    """
    import scipy.linalg.cython_lapack  # noqa: F401

    return ThreadpoolController()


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
    capacitance : {"cholesky", "lu"}
        How each candidate's ``det(I + P_UU dY_UU)`` is evaluated (both exact, see the notes of
        :meth:`gains_packed`): ``"cholesky"`` (default) in the symmetric form
        ``det(I + L^T P_UU L)``, ``dY_UU = L L^T``; ``"lu"`` the LU factorisation of
        ``I + P_UU dY_UU`` itself (the reference, and the fallback of the first).

    Attributes
    ----------
    factor : Factor
        Factor of the planning information matrix.
    last_union : int
        Nodes in the union ``W`` of the last :meth:`gains` call (covariance columns solved).
    last_fallbacks : int
        Candidates of the last call evaluated by LU because their ``dY_UU`` is singular to
        working precision (``"cholesky"`` only).
    """

    def __init__(
        self,
        profile: AngularProfile,
        prior_var: float | None = None,
        method: Method | None = None,
        capacitance: str = "cholesky",
    ) -> None:
        if not isinstance(profile, AngularProfile):
            raise FusionValueError(f"profile: expected an AngularProfile, got {type(profile)}")
        if capacitance not in ("cholesky", "lu"):
            raise FusionValueError(
                f"capacitance: expected 'cholesky' or 'lu', got {capacitance!r}"
            )
        self.capacitance = capacitance
        self.profile = profile
        self.factor = planning_factor(profile, prior_var)
        self.method: Method = resolve_method(profile.mesh, method)  # the one default
        self.last_union = 0
        self.last_fallbacks = 0

    def _locate(self, directions: NDArray) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
        """Cell nodes (m, k) and weights (m, k) of directions (one batched mesh query).

        Predicted views run along laps, so the barycentric cells are found by walking from
        one view's cell to the next (:meth:`fusion.mesh.Mesh.locate_path`).
        """
        mesh = self.profile.mesh
        if self.method == "nearest":
            return mesh.nearest(directions)[:, None], np.ones((len(directions), 1))
        cell, w = mesh.locate_path(directions)
        return mesh.cells[cell], w

    def _covariance(self, W: NDArray[np.int64]) -> NDArray[np.float64]:
        """``(Y^-1)[S][:, S]`` for the states S of nodes W, by restricted sparse solves."""
        n = self.factor.n
        return self.factor.inverse_block((W[:, None] * n + np.arange(n)[None, :]).ravel())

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
        for i, c in enumerate(candidates):
            if c is not None and not isinstance(c, PredictedViews):
                raise FusionValueError(
                    f"candidates[{i}]: expected PredictedViews or None, got {type(c).__name__}"
                )
        views = [c for c in candidates if c is not None and len(c)]
        counts = np.array([0 if c is None else len(c) for c in candidates], dtype=np.int64)
        if not views:
            self.last_union = self.last_fallbacks = 0
            return np.zeros(len(candidates))
        return self.gains_packed(np.concatenate([c.directions for c in views]),
                                 np.concatenate([c.variance for c in views]), counts)

    def gains_packed(self, directions: ArrayLike, variance: ArrayLike, counts: ArrayLike
                     ) -> NDArray[np.float64]:
        """Expected gains of many candidates whose predicted views are packed end to end.

        The same gains as :meth:`gains`, without one object per candidate: candidate ``c``
        owns rows ``offsets[c] : offsets[c] + counts[c]`` of ``directions`` and ``variance``
        (``offsets`` the running sum of ``counts``).

        Parameters
        ----------
        directions : (M, 3) float
            Unit viewing directions (object frame) of every candidate, end to end.
        variance : (M,) float
            Predicted observation variance of each, finite and > 0.
        counts : (m,) int
            Views of each candidate (0: no view, gain 0); ``sum(counts) == M``.

        Returns
        -------
        (m,) float64
            Gains in nats.

        Notes
        -----
        All directions are located in one mesh query; each candidate's touched nodes ``U`` get
        local indices in one pass (numba); the covariance block of the union ``W`` is solved
        once; then one compiled loop over the candidates (numba) evaluates each
        ``log det(I + P_UU dY_UU)``.  With ``capacitance="cholesky"`` the sparse block
        ``dY_UU`` (``|U|`` nodes, a handful of couplings each, a narrow envelope in the
        first-seen node order since views run along a path) is factored ``L L^T`` on its
        envelope, and ``det(I + L^T P_UU L)`` (Sylvester; symmetric positive definite) by LAPACK
        Cholesky; a candidate whose ``dY_UU`` is singular to working precision (a pivot <= 0,
        e.g. a node touched only with weight 0) is evaluated by LU instead
        (:attr:`last_fallbacks`).  With ``"lu"`` the capacitance matrix is formed from the
        sparse coupling block and factored by LAPACK LU.
        """
        counts = np.asarray(counts)
        if counts.ndim != 1 or not (counts.size == 0 or np.issubdtype(counts.dtype, np.integer)):
            raise FusionValueError(
                f"counts: expected a 1-D integer array, got shape {counts.shape} "
                f"dtype {counts.dtype}"
            )
        counts = counts.astype(np.int64)
        if (counts < 0).any():
            i = int(np.flatnonzero(counts < 0)[0])
            raise FusionValueError(f"counts[{i}]: expected >= 0 views, got {counts[i]}")
        total = int(counts.sum())
        d = np.asarray(directions, dtype=np.float64)  # checked by the mesh query below
        if d.size == 0:
            d = d.reshape(0, 3)
        v = np.asarray(variance, dtype=np.float64).ravel()
        if d.ndim != 2 or len(d) != total or v.shape != (total,):
            raise FusionValueError(
                f"directions, variance: expected {total} rows (the sum of counts), got "
                f"{len(d)} directions and {v.size} variances"
            )
        bad = ~(np.isfinite(v) & (v > 0))
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise FusionValueError(f"variance[{i}]: expected a finite value > 0, got {v[i]!r}")
        out = np.zeros(counts.size)
        self.last_fallbacks = 0
        if total == 0:
            self.last_union = 0
            return out
        nodes, w = self._locate(d)
        wr = np.ascontiguousarray(w / np.sqrt(v)[:, None])
        obs_ptr = np.zeros(counts.size + 1, dtype=np.int64)
        np.cumsum(counts, out=obs_ptr[1:])
        lnode, unode, loc_ptr = _local_nodes(np.ascontiguousarray(nodes, dtype=np.int64),
                                             obs_ptr, self.profile.mesh.N)
        touched = np.zeros(self.profile.mesh.N, dtype=bool)  # the union W, sorted, no sort
        touched[unode] = True
        W = np.flatnonzero(touched)
        self.last_union = int(W.size)
        P = self._covariance(W)
        loc = (np.cumsum(touched) - 1)[unode]  # position of each touched node in W
        ld = np.empty(counts.size)
        # many small factorisations: one BLAS thread each is much faster than a pool
        with _blas().limit(limits=1, user_api="blas"):
            self.last_fallbacks = int(_lemma_logdets(P, self.factor.n, obs_ptr, lnode, wr,
                                                     loc_ptr, loc, ld,
                                                     self.capacitance == "lu"))
        if not np.isfinite(ld).all():  # pragma: no cover - I + P dY has a positive spectrum
            i = int(np.flatnonzero(~np.isfinite(ld))[0])
            raise FusionValueError(f"candidates[{i}]: non-positive determinant of I + P dY")
        out = 0.5 * ld
        return out


@numba.njit(cache=True, nogil=True)
def _local_nodes(nodes, obs_ptr, n_nodes):  # pragma: no cover - numba
    """Local indices of each candidate's touched nodes (first-seen order).

    Returns ``lnode`` (M, k) local index of each observation's cell nodes within its
    candidate, ``unode`` the touched nodes of every candidate end to end, and ``loc_ptr``
    (m+1,) their offsets.
    """
    m = obs_ptr.size - 1
    k = nodes.shape[1]
    stamp = np.full(n_nodes, -1, dtype=np.int64)
    lid = np.empty(n_nodes, dtype=np.int64)
    lnode = np.empty_like(nodes)
    unode = np.empty(nodes.size, dtype=np.int64)
    loc_ptr = np.zeros(m + 1, dtype=np.int64)
    t = 0
    for c in range(m):
        base = t
        for q in range(obs_ptr[c], obs_ptr[c + 1]):
            for a in range(k):
                x = nodes[q, a]
                if stamp[x] != c:
                    stamp[x] = c
                    lid[x] = t - base
                    unode[t] = x
                    t += 1
                lnode[q, a] = lid[x]
        loc_ptr[c + 1] = t
    return lnode, unode[:t], loc_ptr


@numba.njit(cache=True, nogil=True)
def _lemma_logdets(P, n, obs_ptr, lnode, wr, loc_ptr, loc, out, use_lu):  # pragma: no cover
    """``out[c] = log det(I + P_UU (dY_UU kron I_n))`` of every candidate (numba).

    ``dY_UU = D = sum_q wr_q wr_q^T`` over the candidate's observations (cell-local, a handful
    of non-zero couplings per node, and in the first-seen node order a narrow envelope: views
    run along a path).  Two exact forms (``use_lu`` picks the second for every candidate):

    * symmetric (default): ``D = L L^T`` (envelope Cholesky, cheap), then by Sylvester
      ``det(I + P D) = det(I + L^T P L)``, a symmetric positive definite matrix factored by
      LAPACK Cholesky (half the flops of LU);
    * LU: ``I + P D`` formed directly and factored by LAPACK LU; also the fallback of a
      candidate whose ``D`` is singular to working precision (a pivot <= 0).

    Returns the number of candidates that fell back to LU (``use_lu`` false).
    """
    kc = lnode.shape[1]
    kmax = 0
    for c in range(obs_ptr.size - 1):
        kmax = max(kmax, loc_ptr[c + 1] - loc_ptr[c])
    Kmax = kmax * n
    # flat buffers, viewed C-contiguous at each candidate's size: the inner loops below run
    # over contiguous rows from index 0, which LLVM vectorises
    Dbuf = np.zeros(kmax * kmax)  # kept zero between candidates
    first = np.empty(kmax, dtype=np.int64)
    Pbuf = np.empty(Kmax * Kmax)
    Vbuf = np.empty(Kmax * Kmax)  # V in its upper triangle, then S in its lower one
    st = np.empty(Kmax, dtype=np.int64)
    fallbacks = 0
    for c in range(obs_ptr.size - 1):
        l0 = loc_ptr[c]
        k = loc_ptr[c + 1] - l0
        if k == 0:
            out[c] = 0.0
            continue
        K = k * n
        for a in range(k):
            for s in range(n):
                st[a * n + s] = loc[l0 + a] * n + s
        Pu = Pbuf[: K * K].reshape(K, K)
        D = Dbuf[: k * k].reshape(k, k)
        if use_lu:
            first[:k] = 0
            _gather(P, st, Pu, n, first)
            out[c] = _lu_logdet(D, Pu, n, lnode, wr, obs_ptr[c], obs_ptr[c + 1])
            continue
        # lower triangle of D and the first column of each row's envelope
        for i in range(k):
            first[i] = i
        for q in range(obs_ptr[c], obs_ptr[c + 1]):
            for a in range(kc):
                ia = lnode[q, a]
                for b in range(kc):
                    ib = lnode[q, b]
                    if ia >= ib:
                        D[ia, ib] += wr[q, a] * wr[q, b]
                        if ib < first[ia]:
                            first[ia] = ib
        # envelope Cholesky D = L L^T in place (the fill stays inside the envelope)
        ok = True
        for i in range(k):
            fi = first[i]
            for j in range(fi, i):
                v = D[i, j]
                for p in range(max(fi, first[j]), j):
                    v -= D[i, p] * D[j, p]
                D[i, j] = v / D[j, j]
            v = D[i, i]
            for p in range(fi, i):
                v -= D[i, p] * D[i, p]
            if not v > 0.0:
                ok = False
                break
            D[i, i] = np.sqrt(v)
        if not ok:  # D singular to working precision: the LU form, on D rebuilt
            for i in range(k):
                for j in range(first[i], i + 1):
                    D[i, j] = 0.0
            fallbacks += 1
            first[:k] = 0
            _gather(P, st, Pu, n, first)
            out[c] = _lu_logdet(D, Pu, n, lnode, wr, obs_ptr[c], obs_ptr[c + 1])
            continue
        _gather(P, st, Pu, n, first)  # the part of P_UU that V below reads
        # S = I + Lk^T P_UU Lk (Lk = L kron I_n, lower triangular in the state order), lower
        # half, as S[r, :r+1] = sum_(a >= r) Lk[a, r] X[a, :r+1] with X = P_UU Lk = V^T,
        # V = Lk^T P_UU: only the upper triangle of V is needed, V[r, r:] = sum Lk[a, r] P[a, r:]
        V = Vbuf[: K * K].reshape(K, K)
        for r in range(K):
            V[r, r:] = 0.0
        for i in range(k):
            for j in range(first[i], i + 1):
                lij = D[i, j]
                for s in range(n):
                    r = j * n + s
                    Vr = V[r, r:]
                    Pr = Pu[i * n + s, r:]
                    for b in range(K - r):
                        Vr[b] += lij * Pr[b]
        X = Pu  # P_UU is no longer needed: its lower triangle takes X = V^T
        for a in range(K):
            Xr = X[a]
            for b in range(a + 1):
                Xr[b] = V[b, a]
        S = V  # V is no longer needed
        for r in range(K):
            S[r, : r + 1] = 0.0
            S[r, r] = 1.0
        for i in range(k):
            for j in range(first[i], i + 1):
                lij = D[i, j]
                D[i, j] = 0.0
                for s in range(n):
                    r = j * n + s
                    Sr = S[r, : r + 1]
                    Xr = X[i * n + s, : r + 1]
                    for b in range(r + 1):
                        Sr[b] += lij * Xr[b]
        # LAPACK reads the lower triangle only (numba passes the C array as Fortran 'U')
        C = np.linalg.cholesky(S)
        ld = 0.0
        for a in range(K):
            ld += np.log(C[a, a])
        out[c] = 2.0 * ld
    return fallbacks


@numba.njit(cache=True, nogil=True)
def _gather(P, st, Pu, n, first):  # pragma: no cover - numba
    """``Pu[a, b] = P[st[a], st[b]]`` for the columns ``b >= first[a // n] * n`` of each row."""
    K = Pu.shape[0]
    for a in range(K):
        Pr = P[st[a]]
        b0 = first[a // n] * n
        Pa = Pu[a, b0:]
        sb = st[b0:K]
        for b in range(K - b0):
            Pa[b] = Pr[sb[b]]


@numba.njit(cache=True, nogil=True)
def _lu_logdet(D, Pu, n, lnode, wr, q0, q1):  # pragma: no cover - numba
    """``log det(I + P_UU (D kron I_n))`` by LU, ``D`` accumulated into the zero buffer ``D``
    (left zero again).

    The transpose of the capacitance matrix is formed row by row,
    ``e_(j,s) + sum_i D[i, j] P[(i, s), U]`` (P symmetric), visiting only the non-zero
    couplings; NaN where the determinant is not positive.
    """
    kc = lnode.shape[1]
    k = D.shape[0]
    K = Pu.shape[0]
    for q in range(q0, q1):
        for a in range(kc):
            for b in range(kc):
                D[lnode[q, a], lnode[q, b]] += wr[q, a] * wr[q, b]
    M = np.zeros((K, K))
    for i in range(K):
        M[i, i] = 1.0
    for i in range(k):
        Di = D[i]
        for j in range(k):
            v = Di[j]  # symmetric: row i holds the couplings of column i
            if v == 0.0:
                continue
            Di[j] = 0.0
            for s in range(n):
                Mr = M[j * n + s]
                Pr = Pu[i * n + s]
                for a in range(K):
                    Mr[a] += v * Pr[a]
    sign, ld = np.linalg.slogdet(M)
    return ld if sign > 0 else np.nan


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
