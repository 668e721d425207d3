r"""The consistency noise learnt from the data: restricted (REML) evidence and type-II ML of rc.

Model
-----
The state ``x`` (size ``N n``, node-major) is observed as ``z_k = H_k x + v_k``,
``v_k ~ N(0, R_k)``, ``M = sum_k dim(z_k)`` scalar observations; stacked ``z = H x + v``. The
consistency model (paper 5.1, 5.3; ``F = I``) says each edge difference ``x_i - x_j`` is
``N(0, Rc_e)``. With a fixed per-edge *shape* and one scale factor ``s``,

    Rc_e(s) = s * S_e,        Q(s) = Hc^T Rc(s)^-1 Hc = Q1 / s,

where ``Q1`` is the prior of the profile as built (``AngularProfile.prior``): ``S_e = rc I``
(scalar ``rc``), ``rc_e I`` (per edge), ``rc L_e I`` (``rc_scaling="edge_length"``, ``L_e`` the
edge's angle) or an ``n x n`` matrix per edge. For a scalar ``rc`` the new ``rc`` is ``s rc``.

Null space and rank. ``Q1 = sum_e (e_i - e_j)(e_i - e_j)^T (x) W_e`` (``W_e = S_e^-1``
positive definite) is a matrix-weighted graph Laplacian: ``Q1 x = 0`` iff ``x_i = x_j`` on every
edge, i.e. (the mesh is connected) ``x = 1_N (x) c``. The null space is ``span(U)``,
``U = 1_N (x) I_n``, of dimension ``n``, and the rank is ``r = n (N - 1)``.

Restricted likelihood. Split ``x = V g + u`` with ``V = U / sqrt(N)`` (orthonormal) and
``u`` orthogonal to ``span(U)``. The prior is flat (Lebesgue) in ``g`` and ``u ~ N(0, Q^+)`` on the
range of ``Q``: the intrinsic GMRF density (Rue and Held 2005, eq. 3.18)

    pi(x | s) = (2 pi)^(-r/2) pdet(Q(s))^(1/2) exp(-1/2 x^T Q(s) x).

With ``Y = Q + H^T R^-1 H`` (the profile's information matrix at scale ``s``), ``y = H^T R^-1 z``
(the profile's information vector: the prior adds none) and ``c = z^T R^-1 z``, the exponent of
``N(z; H x, R) pi(x | s)`` is ``-1/2 (x^T Y x - 2 y^T x + c)``; completing the square at
``xhat = Y^-1 y`` and integrating over ``R^(N n)`` gives ``(2 pi)^(N n / 2) |Y|^(-1/2)
exp(-1/2 (c - y^T xhat))``. As ``N n - r = n``:

    log p(z | s) = -1/2 (M - n) log 2 pi - 1/2 sum_k log|R_k| - 1/2 c            (data term)
                   + 1/2 y^T xhat + 1/2 log pdet Q(s) - 1/2 log|Y(s)|             (E)

This is the REML likelihood (Patterson and Thompson 1971; Harville 1974) of the ``M - n`` error
contrasts orthogonal to the fixed effect ``X = H V``: with ``V_z = H Q^+ H^T + R`` the same
number is ``-1/2 [(M - n) log 2 pi + log|V_z| + log|X^T V_z^-1 X| + z^T P z]``,
``P = V_z^-1 - V_z^-1 X (X^T V_z^-1 X)^-1 X^T V_z^-1`` (the tests check (E) against this dense
formula). It does not change when a constant profile is added to the data (``z -> z + H U c``),
it exists when ``Y`` is non-singular (every component observed at least once), and it carries
information on ``s`` when ``M > n``. Only the second line of (E) depends on ``s``
(:attr:`Evidence.relative`): choosing ``s`` needs ``(Y, y)`` alone; the absolute value also
needs the data term, from :class:`~fusion.observation_statistics.ObservationStatistics`, which
``AngularProfile`` keeps as ``obs_stats`` while its information comes from ``observe*``,
``fuse`` and ``subtract`` only (any other change of ``(Y, y)``, e.g. DDF messages, drops them:
they no longer describe the information).

Pseudo-determinant from the mesh graph. Let ``D`` (``n x n``) be positive definite and add it to
node ``k``'s diagonal block. Partition node ``k`` against the rest ``b``: ``Q_bb`` (``Q1``
without node ``k``) is positive definite (connected graph) and the Schur complement
``Q_kk - Q_kb Q_bb^-1 Q_bk`` is zero (apply ``Q1 (1 (x) c) = 0`` to both block rows), so
``det(Q1 + E_kk (x) D) = det(Q_bb) det(D)``. The generalised matrix-tree theorem for a positive
semi-definite matrix with null space ``span(U)`` gives ``pdet(Q1) = det(U^T U) det(Q_bb) /
det(U_k)^2 = N^n det(Q_bb)`` (``U_k = I_n``, the rows of node ``k``). Hence

    log pdet Q1 = n log N + log det(Q1 + delta E_kk (x) I_n) - n log delta,

one Cholesky factorisation on the profile's own pattern (node 0, ``delta`` its mean diagonal:
well scaled), never a dense determinant. For ``n = 1`` and a scalar ``rc`` this is the
matrix-tree theorem ``pdet(L / rc) = rc^-(N-1) N tau(G)`` (``tau`` the number of spanning trees;
a ring has ``N tau = N^2``). For the scale, ``log pdet Q(s) = -r log s + log pdet Q1`` exactly.

Derivative. With ``t = log s``, ``dQ/dt = dY/dt = -Q``:

    d log p / dt = 1/2 [ -r + tr(Y^-1 Q) + xhat^T Q xhat ].

``Q`` lies on ``Y``'s pattern, so ``tr(Y^-1 Q) = sum_p Z_p Q_p`` over the pattern entries, ``Z``
the selected inverse (Takahashi recursion) of the estimator's own factor. The stationary point
says ``r = E[x^T Q x | z]`` (the EM update is ``s <- (tr(Y^-1 Q1) + xhat^T Q1 xhat) / r``). The
curvature ``-d^2 log p / dt^2`` at the maximum (central difference of the analytic derivative) is
the observed information of ``log s``; ``1 / sqrt`` of it, :attr:`RcChoice.log_scale_sd`, is the
asymptotic standard deviation of ``log s_hat``.

Search (:func:`choose_rc`). As ``s -> 0``, ``log p`` tends to a finite limit (the constant-profile
model); as ``s -> oo`` it tends to ``-oo`` once the observation information has rank above
``n``. The log evidence is evaluated on a grid of ``log s`` (``points_per_decade``) over
``bounds``, then the derivative's root is bracketed next to the best grid point and found by
``scipy.optimize.brentq``. A best point at an end of the grid is reported as ``at_bound``.

With a trend (``AngularProfile(..., trend="elevation")``, :mod:`fusion.trend`)
-----------------------------------------------------------------------------
The prior is ``x = X beta + u``, ``beta`` flat (``k`` columns), ``u`` the intrinsic GMRF above.
The joint exponent over ``(x, beta)`` has the information ``[[A, -B], [-B^T, C]]`` with
``A = Q + H^T R^-1 H`` (the profile's ``Y``), ``B = Q X``, ``C = X^T Q X``, and the information
vector ``(y, 0)``; integrating ``x`` and ``beta`` over ``R^(N n + k)`` (the determinant of the
joint information is ``|A| |S|``, ``S = C - B^T A^-1 B``) gives

    log p(z | s) = -1/2 (M - n - k) log 2 pi - 1/2 sum_k log|R_k| - 1/2 c
                   + 1/2 y^T xhat + 1/2 log pdet Q(s) - 1/2 log|A(s)| - 1/2 log|S(s)|   (ET)

``xhat`` the posterior mean with ``beta`` integrated out. This is the REML likelihood with the
fixed effects ``H [V, X]`` (the tests check it against the dense formula); it is unchanged when a
profile ``1 c + X beta`` is added to the data. ``log|A|`` is the estimator's factor, ``S`` comes
from ``k`` extra solves (:class:`~fusion.trend.TrendPosterior`). With ``a = A^-1 y``,
``H_X = A^-1 H^T R^-1 H X`` and ``b = S^-1 (X - H_X)^T y`` (the mean of
``beta``), the derivative is

    d log p / dt = 1/2 [ -r + tr(A^-1 Q) + tr(S^-1 H_X^T Q H_X) + u^T Q u ],   u = a - H_X b,

``u`` the GMRF part of the posterior mean (``xhat = X b + u``). The noise ratio divides by
``M - n - k``.

Without the free level (``trend="projected"``, :mod:`fusion.trend`) the prior is the one above
times ``delta(g)``, ``g = V^T (x - X beta)`` the field's level, so the evidence is (ET) times the
"elevation" posterior's density of ``g`` at zero:

    log p(z | s) = (ET) + 1/2 n log 2 pi - 1/2 log|V_g| - 1/2 g_hat^T V_g^-1 g_hat,

the REML likelihood with the fixed effects ``H X`` alone (``M - k`` degrees of freedom; the tests
check it against the dense formula), computed in the field's coordinates of a scaled trend. With
``D = C_g - X Cov(beta, g)`` (the level's covariance with the GMRF part) the joint posterior
covariance changes as ``d Sigma / dt = Sigma K Sigma`` (``K`` the prior part of the joint
information), so ``dV_g/dt = D^T Q D`` and ``dg_hat/dt = D^T Q u``, and the derivative gains

    -1/2 tr(V_g^-1 dV_g) - g_hat^T V_g^-1 dg_hat + 1/2 g_hat^T V_g^-1 dV_g V_g^-1 g_hat.

Decentralised fusion (all nodes must agree on the prior)
--------------------------------------------------------
The consistency prior is common knowledge: every node adds it once, channel filters carry
observation information only, and profiles (and DDF messages, through the model fingerprint) with
different priors refuse to fuse. So ``rc`` is one network-wide value, not a per-node one:

* rc is re-estimated on the *fused* information: at the end of a run the network is quiet and
  every node of a channel tree holds the centralised ``(Y, y)``; :func:`choose_rc` is a
  deterministic function of it, so each node (and the central reference) finds the same ``rc``;
* the shared prior is then replaced consistently on every profile that holds it, by
  :func:`replace_prior`: ``Y_new = Y - Q_old + Q_new``, ``y`` unchanged (the prior adds no
  information vector); the observation information and the channel filters' common information
  are untouched;
* optionally every ``K`` seconds during a run: nodes' fused information differs while messages are
  in flight, so one node (say the lowest id) estimates ``rc`` on its fused profile and announces
  it with the clock time at which every node swaps (:func:`replace_prior` on its profiles and its
  template prior) before sending again; messages stamped with the old model fingerprint are
  refused after the swap.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import brentq

from fusion.errors import FusionValueError, NotObservableError
from fusion.observation_statistics import ObservationStatistics
from fusion.profile import AngularProfile
from fusion.trend import TrendPosterior

__all__ = [
    "Evidence",
    "RcChoice",
    "choose_rc",
    "log_evidence",
    "log_evidence_gradient",
    "log_pdet_prior",
    "replace_prior",
]

_LOG_2PI = math.log(2.0 * math.pi)
_CURVATURE_STEP = 0.01  # in log s, for the observed information


@dataclass(frozen=True)
class Evidence:
    """The restricted log evidence of a profile's observations at one scale ``s`` of its Rc.

    Attributes
    ----------
    scale : float
        ``s``: the evaluated prior is ``Q1 / s`` (``Rc -> s Rc``).
    relative : float
        The ``s``-dependent part ``1/2 (y^T xhat + log pdet Q(s) - log|Y(s)|)``; differences of
        it between scales are differences of the log evidence.
    log_pdet_prior : float
        ``log pdet Q(s)``.
    logdet_posterior : float
        ``log |Y(s)|``.
    quadratic : float
        ``y^T Y(s)^-1 y``.
    rank : int
        Rank of the prior, ``n (N - 1)``.
    null_dim : int
        Dimension of its null space, ``n``.
    stats : ObservationStatistics or None
        The data term's statistics; None when the profile does not know them.
    """

    scale: float
    relative: float
    log_pdet_prior: float
    logdet_posterior: float
    quadratic: float
    rank: int
    null_dim: int
    stats: ObservationStatistics | None

    @property
    def value(self) -> float:
        """The full restricted log evidence ``log p(z | s)`` (equation (E)).

        Raises
        ------
        FusionValueError
            The profile's observation statistics are unknown (information added with
            ``add_information`` / ``add_sparse`` or loaded from a file).
        """
        st = self.stats
        if st is None:
            raise FusionValueError(
                "the absolute log evidence needs z^T R^-1 z, log|R| and the observation count, "
                "which this profile does not hold (its information came through add_information, "
                "add_sparse or a file); use Evidence.relative, which is all choose_rc needs"
            )
        return (
            -0.5 * (st.dims - self.null_dim) * _LOG_2PI - 0.5 * st.logdet_r - 0.5 * st.zrz
            + self.relative
        )

    @property
    def noise_ratio(self) -> float | None:
        """``(z^T R^-1 z - y^T xhat) / (M - n)``: REML residual per degree of freedom.

        ``z^T R^-1 z - y^T xhat = min_x [(z - H x)^T R^-1 (z - H x) + x^T Q x]`` is the REML
        quadratic form ``z^T P z``, whose expectation is ``M - n`` when the model holds. About 1
        for honest ``R`` (spread ``sqrt(2 / (M - n))``); well below 1 says ``R`` overstates the
        noise (the data then look smoother than they are and rc comes out small), above 1 that it
        understates it. None when the statistics are unknown or ``M <= n``.
        """
        st = self.stats
        if st is None or st.dims <= self.null_dim:
            return None
        return (st.zrz - self.quadratic) / (st.dims - self.null_dim)


def _check_profile(profile: object) -> AngularProfile:
    if not isinstance(profile, AngularProfile):
        raise FusionValueError(f"expected an AngularProfile; got {type(profile).__name__}")
    F = profile.model.F
    if F is not None and not np.array_equal(np.asarray(F), np.eye(profile.n)):
        raise FusionValueError(
            "the restricted evidence needs the constant consistency model F = identity "
            f"(its null space is the constant profile); got F = {np.asarray(F).tolist()}"
        )
    return profile


def _check_number(value: float, name: str, positive: bool = True) -> float:
    """``value`` as a float; finite (and > 0 with ``positive``), else a named error."""
    what = "a positive finite number" if positive else "a finite number"
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise FusionValueError(f"{name} must be {what}; got {value!r}") from None
    if not math.isfinite(v) or (positive and v <= 0.0):
        raise FusionValueError(f"{name} must be {what}; got {value!r}")
    return v


def log_pdet_prior(profile: AngularProfile) -> float:
    """``log pdet`` of the profile's consistency prior ``Q1`` (product of nonzero eigenvalues).

    One sparse Cholesky factorisation of ``Q1`` with node 0's diagonal block pinned (see the
    module notes).

    Parameters
    ----------
    profile : AngularProfile
        Only its mesh, ``n`` and prior are used.

    Returns
    -------
    float
    """
    p = _check_profile(profile)
    n = p.n
    pos = np.diagonal(p.pattern.diag_pos[0])  # (n,) data positions of node 0's diagonal
    delta = float(np.mean(p.prior_data[pos]))
    data = np.array(p.prior_data, copy=True)
    data[pos] += delta
    f = p.pattern.recovery.factor(data)
    return n * math.log(p.mesh.N) + f.logdet() - n * math.log(delta)


def _rank(p: AngularProfile) -> int:
    return p.n * (p.mesh.N - 1)


def _null_dim(p: AngularProfile) -> int:
    """Fixed effects integrated out: the constant per component (unless the trend has no free
    level), plus the trend's ``k``."""
    t = p.trend_design
    if t is None:
        return p.n
    return (p.n if t.level else 0) + t.k


def _evaluate(p: AngularProfile, s: float, lpd1: float, grad: bool):
    # in the consistency field's coordinates (a scaled trend: x~ = D^-1 x; see fusion.trend)
    obs, y = p.field_information()
    f = p.pattern.recovery.factor(p.prior_data / s + obs)
    xhat = f.solve(y)
    r = _rank(p)
    lpd = -r * math.log(s) + lpd1
    ld = f.logdet()
    quad = float(np.dot(y, xhat))
    u = xhat  # the GMRF part of the posterior mean (all of it without a trend)
    post = gh = None
    if p.trend_design is not None:
        post = TrendPosterior(f, p.prior / s, p.pattern.csc(obs), p.trend_design)
        g = post.G.T @ y
        beta = post.s_solve(g)
        quad += float(g @ beta)
        ld += post.logdet_S()  # log|A| + log|S| = log|Y_post| + log|C|
        u = xhat - post.H @ beta
        gh = post.level_mean(p.y)
        if gh is not None:  # no free level: times N(0; g_hat, V_g), the level conditioned to 0
            quad -= float(gh @ (post.Vg_inv @ gh))
            ld += post.logdet_Vg()
    ev = Evidence(
        scale=s, relative=0.5 * (quad + lpd - ld), log_pdet_prior=lpd, logdet_posterior=ld,
        quadratic=quad, rank=r, null_dim=_null_dim(p), stats=p.obs_stats,
    )
    if not grad:
        return ev, math.nan
    q1 = p.prior_data
    trace = float(np.dot(f.selected_inverse(), q1)) / s
    qx = float(u @ (p.prior @ u)) / s
    if post is not None:
        qh = post.H.T @ np.asarray(p.prior @ post.H) / s
        trace += float(np.trace(post.s_solve(qh)))
    d = 0.5 * (-r + trace + qx)
    if gh is not None:
        # d/dt [-1/2 log|V_g| - 1/2 g^T V_g^-1 g] with dV_g/dt = D^T Q D, dg/dt = D^T Q u,
        # D = C_g - X Cov(beta, g) (the level's covariance with the GMRF part), Q = Q1 / s
        D = post.Cg - post.X @ post.Bg
        QD = np.asarray(p.prior @ D) / s
        dV = D.T @ QD
        dg = QD.T @ u
        Vi = post.Vg_inv
        a = Vi @ gh
        d += -0.5 * float(np.trace(Vi @ dV)) - float(a @ dg) + 0.5 * float(a @ (dV @ a))
    return ev, d


def _inputs(profile, scale, log_pdet) -> tuple[AngularProfile, float, float]:
    p = _check_profile(profile)
    s = _check_number(scale, "scale")
    if log_pdet is None:
        return p, s, log_pdet_prior(p)
    return p, s, _check_number(log_pdet, "log_pdet", positive=False)


def log_evidence(
    profile: AngularProfile, scale: float = 1.0, *, log_pdet: float | None = None
) -> Evidence:
    """Restricted log evidence of the profile's observations with its Rc scaled by ``scale``.

    Parameters
    ----------
    profile : AngularProfile
        Observed profile (``F = I``); its ``Rc`` is the shape, ``scale`` multiplies it.
    scale : float
        ``s > 0``; 1 evaluates the profile's own prior.
    log_pdet : float, optional
        :func:`log_pdet_prior` of the profile, if already known (saves one factorisation).

    Returns
    -------
    Evidence

    Raises
    ------
    NotObservableError
        ``Y(s)`` is singular (some component never observed, or ``s`` so small that the
        observations are below the pivot tolerance against the prior).
    FusionValueError
        Bad profile or scale.
    """
    return _evaluate(*_inputs(profile, scale, log_pdet), grad=False)[0]


def log_evidence_gradient(
    profile: AngularProfile, scale: float = 1.0, *, log_pdet: float | None = None
) -> tuple[Evidence, float]:
    """:func:`log_evidence` and its derivative with respect to ``log scale``.

    The derivative ``1/2 [-r + tr(Y^-1 Q) + xhat^T Q xhat]`` uses the selected inverse.

    Returns
    -------
    evidence : Evidence
    gradient : float
        ``d log p / d log s``.
    """
    return _evaluate(*_inputs(profile, scale, log_pdet), grad=True)


@dataclass(frozen=True)
class RcChoice:
    """Result of :func:`choose_rc`.

    Attributes
    ----------
    scale : float
        ``s_hat``, the factor on the profile's Rc.
    rc : float or ndarray
        The new ``rc`` argument: ``s_hat`` times the profile's ``rc`` (same shape; the
        ``rc_scaling`` is unchanged).
    log_evidence : float or None
        Full restricted log evidence at ``s_hat``; None when the profile's observation
        statistics are unknown.
    relative_log_evidence : float
        Its ``s``-dependent part (always available).
    noise_ratio : float or None
        :attr:`Evidence.noise_ratio` at ``s_hat``: about 1 when ``R`` is honest.
    gradient : float
        ``d log p / d log s`` at ``s_hat`` (about 0 inside the bounds).
    log_scale_sd : float
        ``1 / sqrt(-d^2 log p / d log s^2)`` at ``s_hat``: the asymptotic standard deviation of
        ``log s_hat`` (nan at a bound or where the curvature is not negative).
    at_bound : {"lower", "upper"} or None
        The maximum lies at an end of the search range.
    evaluations : int
        Factorisations spent (the pseudo-determinant's included).
    grid_log_scale, grid_relative : (k,) float64
        The search grid and the relative log evidence on it (``-inf`` where not observable).
    """

    scale: float
    rc: float | NDArray[np.float64]
    log_evidence: float | None
    relative_log_evidence: float
    noise_ratio: float | None
    gradient: float
    log_scale_sd: float
    at_bound: Literal["lower", "upper"] | None
    evaluations: int
    grid_log_scale: NDArray[np.float64]
    grid_relative: NDArray[np.float64]

    def summary(self) -> dict:
        """JSON-serialisable figures (for ``summary.json``)."""
        rc = self.rc
        return {
            "rc": float(rc) if np.ndim(rc) == 0 else None,
            "rc_scale": self.scale,
            "log_evidence": self.log_evidence,
            "noise_ratio": self.noise_ratio,
            "log_rc_sd": None if math.isnan(self.log_scale_sd) else self.log_scale_sd,
            "at_bound": self.at_bound,
        }


def choose_rc(
    profile: AngularProfile,
    *,
    bounds: tuple[float, float] = (1e-6, 1e6),
    points_per_decade: int = 2,
    xtol: float = 1e-6,
) -> RcChoice:
    """Type-II maximum likelihood of the consistency scale: maximise the restricted evidence.

    Parameters
    ----------
    profile : AngularProfile
        Observed profile (``F = I``). Its ``Rc`` (scalar, per edge, edge-length scaled, matrix)
        fixes the shape; one factor ``s`` on it is chosen.
    bounds : (float, float)
        Search range of ``s`` (``0 < low < high``), relative to the profile's own Rc.
    points_per_decade : int
        Grid density of the global search in ``log s`` (>= 1).
    xtol : float
        Absolute tolerance on ``log s`` of the final root finding.

    Returns
    -------
    RcChoice

    Raises
    ------
    NotObservableError
        The profile is not observable at any scale of the range (no genuine observation).
    FusionValueError
        Bad arguments, ``F`` not the identity, or too few observations (``M <= n``).
    """
    p = _check_profile(profile)
    try:
        lo, hi = (float(b) for b in bounds)
    except (TypeError, ValueError):
        raise FusionValueError(f"bounds must be two numbers (low, high); got {bounds!r}") from None
    _check_number(lo, "bounds[0]")
    _check_number(hi, "bounds[1]")
    if not lo < hi:
        raise FusionValueError(f"bounds must satisfy low < high; got {bounds!r}")
    if isinstance(points_per_decade, bool) or not isinstance(points_per_decade, int | np.integer) \
            or points_per_decade < 1:
        raise FusionValueError(
            f"points_per_decade must be an integer >= 1; got {points_per_decade!r}"
        )
    xtol = _check_number(xtol, "xtol")
    st = p.obs_stats
    nd = _null_dim(p)
    if st is not None and st.dims <= nd:
        extra = "" if nd == p.n else f" plus {nd - p.n} trend coefficients"
        raise FusionValueError(
            f"choosing rc needs more than n = {p.n}{extra} scalar observations (one per "
            f"component fixes only the constant profile); the profile holds {st.dims}"
        )
    lpd1 = log_pdet_prior(p)
    evals = 1
    t_lo, t_hi = math.log(lo), math.log(hi)
    k = max(2, math.ceil((t_hi - t_lo) / math.log(10.0) * points_per_decade) + 1)
    grid = np.linspace(t_lo, t_hi, k)
    vals = np.full(k, -np.inf)
    why = ""
    for i, t in enumerate(grid):
        evals += 1
        try:
            vals[i] = _evaluate(p, math.exp(t), lpd1, grad=False)[0].relative
        except NotObservableError as exc:
            why = str(exc)
            continue
    if not np.isfinite(vals).any():
        raise NotObservableError(
            f"the profile is not observable at any rc scale in [{lo:g}, {hi:g}]: add genuine "
            f"observations of every component before choosing rc ({why})"
        )
    ibest = int(np.argmax(vals))

    def grad(t: float) -> float:
        nonlocal evals
        evals += 1
        return _evaluate(p, math.exp(t), lpd1, grad=True)[1]

    at_bound: Literal["lower", "upper"] | None = None
    t_best = float(grid[ibest])
    g_best = grad(t_best)
    j = ibest + 1 if g_best > 0 else ibest - 1
    if not (0 <= j < k and np.isfinite(vals[j])):
        # uphill lies past an end of the range (or of the scales at which Y is observable)
        at_bound = "upper" if g_best > 0 else "lower"
    else:
        a, b = sorted((t_best, float(grid[j])))
        ga, gb = (g_best, grad(b)) if a == t_best else (grad(a), g_best)
        if ga > 0 > gb:
            t_best = float(brentq(grad, a, b, xtol=xtol))
    ev, g = _evaluate(p, math.exp(t_best), lpd1, grad=True)
    evals += 1
    sd = math.nan
    if at_bound is None:
        h = _CURVATURE_STEP
        curv = (grad(t_best + h) - grad(t_best - h)) / (2.0 * h)
        if curv < 0:
            sd = 1.0 / math.sqrt(-curv)
    s = math.exp(t_best)
    rc0 = np.asarray(p.model.rc, dtype=np.float64)
    rc = float(rc0) * s if rc0.ndim == 0 else rc0 * s
    return RcChoice(
        scale=s,
        rc=rc,
        log_evidence=None if ev.stats is None else ev.value,
        relative_log_evidence=ev.relative,
        noise_ratio=ev.noise_ratio,
        gradient=g,
        log_scale_sd=sd,
        at_bound=at_bound,
        evaluations=evals,
        grid_log_scale=grid,
        grid_relative=vals,
    )


def replace_prior(
    profile: AngularProfile, rc: ArrayLike | float, rc_scaling: str | None = None,
    trend: str | None = None,
) -> AngularProfile:
    """The profile with its consistency prior replaced: ``Y - Q_old + Q_new``, same ``y``.

    This is how a fused (or any) profile takes a re-estimated shared ``rc``: the observation
    information is kept exactly, only the common prior changes (see the module notes on DDF).

    Parameters
    ----------
    profile : AngularProfile
    rc : float or array_like
        The new consistency covariance (as :class:`~fusion.profile.AngularProfile` takes it,
        e.g. :attr:`RcChoice.rc`).
    rc_scaling : {"none", "edge_length"}, optional
        Default: the profile's own.
    trend : {"none", "elevation", "projected"}, optional
        The prior's trend (:mod:`fusion.trend`); default: the profile's own. The trend does not
        enter ``(Y, y)``, so swapping it is exact too.

    Returns
    -------
    AngularProfile
        A new profile (same mesh, ``n``, ``F``, metadata and observation statistics).
    """
    if not isinstance(profile, AngularProfile):
        raise FusionValueError(f"expected an AngularProfile; got {type(profile).__name__}")
    m = profile.model
    new = AngularProfile(
        profile.mesh, n=profile.n, rc=rc, F=m.F,
        rc_scaling=m.rc_scaling if rc_scaling is None else rc_scaling,  # type: ignore[arg-type]
        metadata=profile.metadata,
        trend=profile.trend if trend is None else trend,  # type: ignore[arg-type]
    )
    new.add_information(profile.data - profile.prior_data, profile.y)
    new.obs_stats = profile.obs_stats
    return new
