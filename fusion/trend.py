r"""A trend in elevation as fixed effects of the consistency prior (integrated out, exactly).

Why
---
The first-order consistency prior is a random walk on the mesh: away from the data its mean
stays flat. A body with vertical sides and a horizontal top has the projected area
``A(a) cos e + B sin e`` from azimuth ``a`` and elevation ``e >= 0`` (a cylinder
``2 r h cos e + pi r^2 sin e``, a flat square ``A sin e``): a trend in elevation the flat
extrapolation gets wrong across the elevations nobody observed.

Model
-----
``x = X beta + u`` with, per mesh node, ``X_i = [sin e_i, cos e_i]`` (object-frame elevation of
the node; for ``n`` components ``X (x) I_n``, one pair of coefficients per component, ``k = 2 n``
columns), a flat prior on ``beta`` and ``u`` the intrinsic GMRF of precision ``Q`` (the profile's
consistency prior, null space the constant profiles).

Why ``sin e`` and not ``|sin e|`` or ``max(sin e, 0)``: the three agree on the upper hemisphere,
where objects are observed and scored; below the horizon an object standing on the ground shows no
top (``max``) and a free body its bottom (``|.|``), both with a kink at ``e = 0``. Ground vehicles
observe at ``e ~ 0``, and the barycentric observation of a node-wise trend interpolates linearly
across the horizon: with a kink there, precise horizon observations contradict the trend at the
neighbouring nodes (its chord error at level 3 is ~2 % of a cylinder's side area against
observation sigmas of ~0.1 %), and the evidence then drives the trend's coefficients away from the
physics. The smooth ``sin e`` has no kink (measured on kept runs, cylinder NEES with rc learnt:
paper_field seed 1 115 (``|sin e|``), 41 (``max``), 6.2 (``sin e``); strong_wind seed 1 317, 113,
17). The lower hemisphere's trend then decreases, which only matters for unobserved directions
below the horizon. Integrating ``beta`` out of
``exp(-1/2 (x - X beta)^T Q (x - X beta))`` leaves the improper Gaussian prior of precision

    Q_eff = Q - B C^-1 B^T,      B = Q X (N n x k),   C = X^T Q X (k x k),

whose null space is ``span(1 (x) I_n, X)`` (``C`` is positive definite exactly when no
combination of the columns of ``X`` is a constant profile, checked on the mesh). With the
observation information ``O = H^T R^-1 H`` and ``A = Q + O`` (the profile's sparse ``Y``, whose
factor the estimator already computes) the posterior information is

    Y_post = Q_eff + O = A - B C^-1 B^T.

Never formed: with ``W = O X``, ``H = A^-1 W`` (``k`` solves on the sparse factor),
``G = A^-1 B = X - H`` (because ``Q = A - O``) and

    S = C - B^T A^-1 B = X^T W - W^T H        (the posterior information of beta),

Woodbury and the determinant lemma give

    Y_post^-1 b = A^-1 b + G S^-1 G^T b,
    diag(Y_post^-1) = diag(A^-1) + rowsum((G S^-1) o G),
    log|Y_post| = log|A| + log|S| - log|C|,

and the posterior mean of ``beta`` is ``S^-1 G^T y``. ``S`` is computed from the observation
information only (no difference of two large prior terms), so it stays accurate when the prior
dominates. ``S`` must be positive definite: otherwise the data do not identify the trend (for
example every observation from one elevation) and :class:`~fusion.errors.NotObservableError`
says so.

Without a free level (``trend="projected"``)
--------------------------------------------
The projected area of a body with vertical sides and a flat top has no constant part: the
``"elevation"`` model keeps the consistency prior's free level, so its fixed effects are
``[1, sin e, cos e]``, and over the narrow elevation band one orbit observes these three are
nearly collinear: a bias of a fraction of a percent that changes across the band tilts the fit
and extrapolates into errors of 10-25 % at the horizon and the top (measured on kept runs,
rc learnt: a square's RMSE 12.6 % with the level against 2.1 % without). ``"projected"`` is
the same ``x = X beta + u`` with ``u`` the consistency field of zero mean level,
``V^T u = 0`` (``V = 1_N (x) I_n / sqrt(N)``): its fixed effects are ``X`` alone. Its prior
is the ``"elevation"`` prior (flat in the level ``g = V^T (x - X beta)``) times ``delta(g)``, so
its posterior is the ``"elevation"`` posterior of ``(x, beta)`` conditioned on ``g = 0``
(Gaussian conditioning, "conditioning by kriging", Rue and Held 2005, 2.3.3). With the joint
covariances of that posterior, ``Cov(x, beta) = G S^-1``, ``Cov(beta) = S^-1``,
``Cov(x) = A^-1 + G S^-1 G^T`` and ``W = -H^T V`` (``k x n``):

    C_g = Cov(x, g) = A^-1 V + G S^-1 W,     Cov(beta, g) = S^-1 W,
    V_g = Var(g)    = V^T A^-1 V + W^T S^-1 W,          g_hat = C_g^T y,

and the new posterior is ``Cov(x) - C_g V_g^-1 C_g^T`` with mean ``xhat - C_g V_g^-1 g_hat``
(``n`` more solves on the factor). The restricted evidence is the ``"elevation"`` one times the
density of ``g_hat`` at 0, ``N(0; g_hat, V_g)`` (:mod:`fusion.evidence`).

``"projected"`` also scales the field: ``x = X beta + D u``, ``D = diag(d)``,
``d = sqrt(cos^2 e + eps^2) / sqrt(1 + eps^2)`` (:func:`projected_scale`, ``eps`` =
:data:`PROJECTED_TOP_SCALE` = 0.1). What a projected area ``A(a) cos e + B sin e`` does not
share with its trend is mostly the azimuthal part ``(A(a) - mean A) cos e``, which shrinks to
nothing at the top (every azimuth sees the same roof); a field of one scale everywhere
extrapolates the side's azimuthal variation from the orbit's 30-50 deg unchanged to the horizon,
where it is ``1 / cos 45 deg`` larger (measured on the kept runs, rc learnt: the vehicle's RMSE
9.2 % unscaled, 4.4 % scaled in paper_field seed 1; the cylinders' and squares' fields are ~0
and do not change). ``eps`` keeps a tenth of the scale at the top for what is not a box (a
cab's sloping roof). In the field's coordinates ``x~ = D^-1 x`` the model is the unscaled one
with the design ``D^-1 X`` and the observation information ``D O D`` on the same pattern
(:meth:`fusion.AngularProfile.field_information`), so every formula above holds there unchanged
(the evidence is a density of ``z``, the same in either coordinates);
:class:`TrendPosterior` maps its results back (``mean = D mean~``, ``var = d^2 var~``,
``log|Y_post| = log|Y_post~| - 2 log|D|``).

Decentralised fusion: the trend is part of the prior, common knowledge like ``Rc``; DDF exchanges
observation information only, so fused ``(Y, y)`` and everything built on it are unchanged.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp
from numpy.typing import NDArray

from fusion.errors import FusionValueError, NotObservableError
from fusion.mesh import Mesh

__all__ = ["TREND_KINDS", "Trend", "TrendKind", "TrendPosterior", "check_trend", "make_trend",
           "projected_scale"]

TrendKind = Literal["none", "elevation", "projected"]
TREND_KINDS: tuple[str, ...] = ("none", "elevation", "projected")

#: Relative eigenvalue of the (diagonally scaled) trend information below which the data are
#: said not to identify the trend.
IDENTIFY_TOL = 1e-9


def check_trend(kind: object) -> str:
    """``kind`` if it is one of :data:`TREND_KINDS`, else a :class:`FusionValueError`."""
    if not isinstance(kind, str) or kind not in TREND_KINDS:
        raise FusionValueError(f"trend must be one of {list(TREND_KINDS)}; got {kind!r}")
    return kind


def elevation_design(mesh: Mesh) -> NDArray[np.float64]:
    """(N, 2) ``[sin e, cos e]`` of each mesh node (object-frame elevation ``e``)."""
    d = np.asarray(mesh.nodes, dtype=np.float64)
    return np.column_stack([d[:, 2], np.hypot(d[:, 0], d[:, 1])])


@dataclass(frozen=True, eq=False)
class Trend:
    """The fixed-effect design of a trend on a mesh.

    Attributes
    ----------
    kind : str
        ``"elevation"`` or ``"projected"``.
    X : (N n, k) float64
        Design in state order (``node * n + component``), ``k = 2 n``; read-only.
    level : bool
        Whether the consistency field keeps its free level (``"elevation"``: fixed effects
        ``[1, X]``) or has zero mean level (``"projected"``: ``X`` alone).
    scale : (N n,) float64 or None
        ``d``: the profile is ``X beta + diag(d) u`` (``"projected"``: :func:`projected_scale`);
        None: ``d = 1``. Read-only.
    """

    kind: str
    X: NDArray[np.float64]
    level: bool = True
    scale: NDArray[np.float64] | None = None

    def entry_scale(self, indptr: NDArray, indices: NDArray) -> NDArray[np.float64] | None:
        """(nnz,) ``d_row d_col`` of each entry of a CSC pattern (None without a scale): the
        observation information in the field's coordinates is ``D^-1``-free, ``D O D``."""
        if self.scale is None:
            return None
        cols = np.repeat(np.arange(len(indptr) - 1), np.diff(indptr))
        return self.scale[np.asarray(indices)] * self.scale[cols]

    @property
    def k(self) -> int:
        """Number of fixed effects."""
        return int(self.X.shape[1])


#: ``epsilon`` of :func:`projected_scale`: the share of the field's scale kept at the top.
PROJECTED_TOP_SCALE = 0.1


def projected_scale(mesh: Mesh) -> NDArray[np.float64]:
    """(N,) ``d = sqrt(cos^2 e + eps^2) / sqrt(1 + eps^2)``, ``eps`` =
    :data:`PROJECTED_TOP_SCALE`: the azimuthal part of a projected area, ``(A(a) - mean A)
    cos e``, shrinks towards the top, where every azimuth sees the same roof."""
    c = elevation_design(mesh)[:, 1]
    eps = PROJECTED_TOP_SCALE
    return np.sqrt(c**2 + eps**2) / math.sqrt(1.0 + eps**2)


def make_trend(kind: str, mesh: Mesh, n: int) -> Trend | None:
    """The :class:`Trend` of ``kind`` on ``mesh`` (None for ``"none"``).

    Raises
    ------
    FusionValueError
        Unknown kind, or a mesh whose nodes do not span elevations (a ring: ``sin e`` and
        ``cos e`` are constant there, the trend is a constant and the prior already has it).
    """
    if check_trend(kind) == "none":
        return None
    x1 = elevation_design(mesh)
    full = np.column_stack([np.ones(mesh.N), x1])
    sv = np.linalg.svd(full / np.linalg.norm(full, axis=0).clip(1e-300), compute_uv=False)
    if sv[-1] <= 1e-8 * sv[0]:
        raise FusionValueError(
            "trend 'elevation' needs a mesh whose nodes span several elevations: on this mesh "
            f"(N = {mesh.N}) the constant, sin e and cos e are linearly dependent (smallest "
            f"relative singular value {sv[-1] / sv[0]:.2e}); use trend 'none'"
        )
    X = np.kron(x1, np.eye(n))
    X.setflags(write=False)
    if kind == "elevation":
        return Trend(kind=kind, X=X)
    d = np.repeat(projected_scale(mesh), n)
    d.setflags(write=False)
    return Trend(kind=kind, X=X, level=False, scale=d)


class TrendPosterior:
    """The posterior with the trend integrated out, from the sparse factor of ``A = Q + O``.

    Parameters
    ----------
    factor : fusion.recovery.Factor
        Factor of the profile's ``Y = A`` (prior plus observation information).
    prior : scipy.sparse matrix, (N n, N n)
        ``Q``.
    obs : scipy.sparse matrix, (N n, N n)
        ``O = A - Q``.
    trend : Trend

    With a scale ``d`` (``trend.scale``, the profile ``X beta + D u``) the algebra runs in the
    field's coordinates ``x~ = D^-1 x``, where the model is the unscaled one with the design
    ``X~ = D^-1 X`` and the observation information ``D O D``: ``obs`` must be ``D O D`` and
    ``factor`` factor ``Q + D O D`` (:meth:`fusion.AngularProfile.posterior` builds both).
    :meth:`solve`, :meth:`coefficients`, :meth:`marginal_variances`, :meth:`logdet` and
    :meth:`level_mean` take and give the profile's own coordinates; the attributes (``X``,
    ``H``, ``G``, ``Cg`` ...) are the field's.

    Raises
    ------
    NotObservableError
        The data do not identify the trend (``S`` not positive definite).
    """

    def __init__(self, factor, prior: sp.spmatrix, obs: sp.spmatrix, trend: Trend) -> None:
        self.d = trend.scale
        X = trend.X if self.d is None else trend.X / self.d[:, None]
        self.factor = factor
        self.X = X
        W = np.asarray(obs @ X)
        H = factor.solve(W)
        S = X.T @ W - W.T @ H
        S = 0.5 * (S + S.T)
        d = np.diag(S).copy()
        if not (d > 0).all():
            raise NotObservableError(self._unidentified(d, None))
        scale = 1.0 / np.sqrt(d)
        ev = np.linalg.eigvalsh(S * np.outer(scale, scale))
        if ev[0] <= IDENTIFY_TOL * ev[-1]:
            raise NotObservableError(self._unidentified(d, ev[0] / ev[-1]))
        self.H = H
        self.G = X - H
        self.S = S
        self._S_cho = sla.cho_factor(S, lower=True)
        # k is small (2 n): one explicit inverse, then products (LAPACK on k x k per call costs
        # more in overhead than the product)
        S_inv = sla.cho_solve(self._S_cho, np.eye(len(S)))
        self.S_inv = 0.5 * (S_inv + S_inv.T)
        self._prior = prior
        #: without a free level: ``C_g`` (N n, n), ``Cov(beta, g)`` (k, n), ``V_g^-1`` (n, n)
        self.Cg: NDArray | None = None
        self.Bg: NDArray | None = None
        self.Vg_inv: NDArray | None = None
        if not trend.level:
            self._condition_on_level()

    def _condition_on_level(self) -> None:
        """The Gaussian conditioning on a zero mean level ``g = V^T (x - X beta) = 0``."""
        size, k = self.X.shape
        n = k // 2  # two columns (sin e, cos e) per component
        V = np.kron(np.ones((size // n, 1)), np.eye(n)) / math.sqrt(size // n)
        W = -self.H.T @ V
        SW = self.S_inv @ W
        AV = self.factor.solve(V).reshape(size, n)
        Vg = V.T @ AV + W.T @ SW
        Vg = 0.5 * (Vg + Vg.T)
        try:
            cho = sla.cho_factor(Vg, lower=True)
        except np.linalg.LinAlgError:
            raise NotObservableError(
                "the observations do not identify the mean level of the projected trend "
                f"(its variance {np.diag(Vg).tolist()} is not positive definite)") from None
        self.Cg = AV + self.G @ SW
        self.Bg = SW
        self._V = V
        Vi = sla.cho_solve(cho, np.eye(n))
        self.Vg_inv = 0.5 * (Vi + Vi.T)
        self._Vg_cho = cho

    @staticmethod
    def _unidentified(d: NDArray, rel: float | None) -> str:
        what = (f"its information has a zero or negative diagonal {d.tolist()}" if rel is None
                else f"smallest relative eigenvalue of its information {rel:.2e}")
        return ("the observations do not identify the elevation trend (" + what + "): they "
                "must come from more than one elevation; use trend 'none'")

    def s_solve(self, v: NDArray) -> NDArray:
        """``S^-1 v`` for (k,) or (k, m) ``v``."""
        return self.S_inv @ v

    def _to_field(self, b: NDArray) -> NDArray:
        """An information vector (or columns of them) in the field's coordinates: ``D b``."""
        if self.d is None:
            return b
        return b * (self.d if b.ndim == 1 else self.d[:, None])

    def level_mean(self, y: NDArray) -> NDArray | None:
        """(n,) ``g_hat = C_g^T y``: the posterior mean of the level before it is conditioned
        away (None with a free level)."""
        return None if self.Cg is None else self.Cg.T @ self._to_field(y)

    def solve(self, b: NDArray) -> NDArray:
        """``Y_post^-1 b`` (the posterior covariance applied) for (N n,) or (N n, m) ``b``."""
        b = self._to_field(b)
        a = self.factor.solve(b)
        out = a + self.G @ self.s_solve(self.G.T @ b)
        if self.Cg is not None:
            out = out - self.Cg @ (self.Vg_inv @ (self.Cg.T @ b))
        return self._to_field(out)

    def coefficients(self, y: NDArray) -> NDArray:
        """(k,) posterior mean of ``beta`` for the information vector ``y``."""
        y = self._to_field(y)
        b = self.s_solve(self.G.T @ y)
        if self.Cg is not None:
            b = b - self.Bg @ (self.Vg_inv @ (self.Cg.T @ y))
        return b

    def marginal_variances(self) -> NDArray:
        """(N n,) ``diag(Y_post^-1)``."""
        GS = self.G @ self.S_inv
        var = self.factor.marginal_variances() + np.einsum("ik,ik->i", GS, self.G)
        if self.Cg is not None:
            var = var - np.einsum("ik,ik->i", self.Cg @ self.Vg_inv, self.Cg)
        return var if self.d is None else var * self.d**2

    def logdet_Vg(self) -> float:
        """``log|V_g|`` (0 with a free level)."""
        if self.Cg is None:
            return 0.0
        return 2.0 * float(np.sum(np.log(np.diag(self._Vg_cho[0]))))

    def logdet_S(self) -> float:
        """``log|S|``."""
        return 2.0 * float(np.sum(np.log(np.diag(self._S_cho[0]))))

    def logdet(self) -> float:
        """``log|Y_post|``: ``log|A| + log|S| - log|C|`` with a free level; without one, plus
        ``log|V_g| - log|V^T X C^-1 X^T V|``. (Conditioning on ``g = 0`` divides the covariance's
        determinant by ``|V_g| / |Var(g | x)|``, and given ``x`` only ``beta`` is uncertain, with
        the covariance ``C^-1``: ``Var(g | x) = V^T X C^-1 X^T V``, free of the cancellation the
        determinant lemma has when ``x`` nearly fixes ``g``.)"""
        QX = np.asarray(self._prior @ self.X)
        C = self.X.T @ QX
        C = 0.5 * (C + C.T)
        sign, ldc = np.linalg.slogdet(C)
        if sign <= 0 or not math.isfinite(ldc):
            raise FusionValueError("X^T Q X of the trend is not positive definite")
        ld = float(self.factor.logdet()) + self.logdet_S() - float(ldc)
        if self.d is not None:  # x = D x~: log|Y_post(x)| = log|Y_post(x~)| - 2 log|D|
            ld -= 2.0 * float(np.sum(np.log(self.d)))
        if self.Cg is None:
            return ld
        VX = self._V.T @ self.X
        K = VX @ np.linalg.solve(C, VX.T)
        sign, ldk = np.linalg.slogdet(0.5 * (K + K.T))
        if sign <= 0 or not math.isfinite(ldk):
            raise FusionValueError("the trend's design has no component along the level")
        return ld + self.logdet_Vg() - float(ldk)
