"""The angular profile in information form (paper section 5).

An :class:`AngularProfile` holds the information matrix ``Y`` (scipy.sparse CSC on a fixed pattern,
see :mod:`fusion.pattern`) and the information vector ``y`` of a profile discretised on a
:class:`~fusion.mesh.Mesh`, with ``n`` state components per viewing direction (area, colour
channels, ...). ``Y`` starts at zero (infinite uncertainty); the consistency model adds
``Hc^T Rc^-1 Hc``; observations add ``H^T R^-1 H`` and ``H^T R^-1 z``.

Observation models
------------------
``"nearest"``
    ``H`` selects the nearest node (the paper): ``z = x_i + v``. The default on a mesh without
    faces (a ring, a bare graph).
``"barycentric"``
    ``H`` interpolates over the containing triangle (two nodes on a ring) with barycentric
    weights ``w``: ``z = sum_k w_k x_{i_k} + v``. The default where the mesh has faces.

The default and the accepted shapes of directions, ``z`` and ``R`` are those of
:mod:`fusion.observation`, shared by every entry point (``R`` a scalar, ``(m,)``, ``(m, n)`` or
``(m, n, n)``; one observation also as ``(n,)`` / ``(n, n)``).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.sparse import csc_matrix

from fusion import kernels
from fusion.consistency import ConsistencyModel, RcScaling, as_model
from fusion.errors import FusionValueError
from fusion.mesh import Mesh, check_directions
from fusion.observation import Method, as_values, noise_information, resolve_method
from fusion.observation_statistics import ObservationStatistics
from fusion.pattern import ProfilePattern, pattern_for
from fusion.strict import after_update, check_profile
from fusion.trend import Trend, TrendKind, TrendPosterior, check_trend, make_trend


@dataclass(frozen=True)
class Estimate:
    """A recovered profile.

    Attributes
    ----------
    mean : (N, n) float64
        ``x = Y^-1 y`` per node and component.
    var : (N, n) float64
        Marginal variances ``diag(Y^-1)``.
    logdet : float
        ``log |Y|`` (with a trend: of the posterior information with the trend integrated out).
    trend_coef : (k,) float64 or None
        With a trend (:mod:`fusion.trend`): the posterior mean of its coefficients ``beta``
        (``[sin e, cos e]`` per component, ``beta[2 j + c]`` for column ``j``, component
        ``c``); None without.
    """

    mean: NDArray[np.float64]
    var: NDArray[np.float64]
    logdet: float
    trend_coef: NDArray[np.float64] | None = None

    @property
    def sigma(self) -> NDArray[np.float64]:
        """(N, n) marginal standard deviations."""
        return np.sqrt(self.var)


class AngularProfile:
    """Information-form angular profile over a mesh of viewing directions.

    Parameters
    ----------
    mesh : Mesh
        Viewing directions (:func:`fusion.ring`, :func:`fusion.icosphere`, or a user mesh).
    n : int
        State dimension per direction.
    rc : float or array_like
        Consistency covariance (see :class:`fusion.consistency.ConsistencyModel`).
    F : (n, n) array_like, optional
        Consistency transition; identity by default.
    rc_scaling : {"none", "edge_length"}
        Scale ``Rc`` with each edge's angular length.
    metadata : mapping, optional
        JSON-serialisable facts about the profile (object id, observable, units ...).
    trend : {"none", "elevation", "projected"}
        Fixed effects of the prior, integrated out with a flat prior (:mod:`fusion.trend`):
        ``"elevation"`` adds ``[sin e, cos e]`` per component; ``"projected"`` also takes the
        consistency field's free level away (zero mean: no constant part). It changes what the
        information means (:meth:`estimate`, the evidence), not ``(Y, y)`` themselves.

    Examples
    --------
    >>> import numpy as np
    >>> from fusion import AngularProfile, ring
    >>> p = AngularProfile(ring(36))
    >>> p.observe([[1.0, 0.0, 0.0]], z=[2.0], R=[0.1])
    >>> est = p.estimate()
    """

    def __init__(
        self,
        mesh: Mesh,
        n: int = 1,
        rc: ArrayLike | float = 1.0,
        F: ArrayLike | None = None,
        rc_scaling: RcScaling = "none",
        metadata: Mapping[str, Any] | None = None,
        trend: TrendKind = "none",
    ) -> None:
        if not isinstance(mesh, Mesh):
            raise FusionValueError(f"mesh must be a fusion.Mesh; got {type(mesh).__name__}")
        if isinstance(n, bool) or not isinstance(n, int | np.integer) or n < 1:
            raise FusionValueError(f"state dimension n must be an integer >= 1; got {n!r}")
        self.mesh = mesh
        self.n = int(n)
        self.model: ConsistencyModel = as_model(rc, F, rc_scaling)
        self.metadata: dict[str, Any] = dict(metadata or {})
        self.trend: str = check_trend(trend)
        self._trend: Trend | None = make_trend(self.trend, mesh, self.n)
        self._pattern: ProfilePattern = pattern_for(mesh, self.n)
        self.prior_data = self._prior()
        self.prior_data.setflags(write=False)
        self._version = 0
        self._data = self.prior_data.copy()
        self._y = np.zeros(self.size)
        self.obs_stats = ObservationStatistics()

    # ---------------------------------------------------------------- the information
    @property
    def data(self) -> NDArray[np.float64]:
        """(nnz,) values of ``Y`` on the fixed pattern (aligned with :attr:`indices`).

        Writing it in place (``p.data[k] = ...``, a kernel's output) must be followed by
        :meth:`mark_modified`; assigning it (``p.data = ...``, ``p.data += ...``) counts as a
        change by itself.
        """
        return self._data

    @data.setter
    def data(self, value: NDArray[np.float64]) -> None:
        self._data = value
        self._version += 1

    @property
    def y(self) -> NDArray[np.float64]:
        """(N n,) information vector (in-place writes: see :attr:`data`)."""
        return self._y

    @y.setter
    def y(self, value: NDArray[np.float64]) -> None:
        self._y = value
        self._version += 1

    @property
    def version(self) -> int:
        """Change counter of ``(data, y)``: every change through this class, an assignment of
        :attr:`data` / :attr:`y` or a :meth:`mark_modified` increments it."""
        return self._version

    def mark_modified(self) -> None:
        """Declare that ``data`` or ``y`` were written in place by other means than this class's
        methods (a DDF kernel, a file): :attr:`obs_stats` no longer describes them."""
        self._version += 1

    # ---------------------------------------------------------------- structure
    @property
    def size(self) -> int:
        """State size ``N n``."""
        return self.mesh.N * self.n

    @property
    def indptr(self) -> NDArray[np.int64]:
        """(N n + 1,) CSC column pointers of the fixed pattern."""
        return self._pattern.indptr

    @property
    def indices(self) -> NDArray[np.int32]:
        """(nnz,) CSC row indices of the fixed pattern."""
        return self._pattern.indices

    @property
    def pattern(self) -> ProfilePattern:
        """The shared :class:`~fusion.pattern.ProfilePattern`."""
        return self._pattern

    @property
    def nnz(self) -> int:
        """Stored entries of ``Y``: ``n^2 (N + 2E)``."""
        return self._pattern.nnz

    @property
    def Y(self) -> csc_matrix:
        """The information matrix (a CSC view on :attr:`data`)."""
        return self._pattern.csc(self.data)

    @property
    def prior(self) -> csc_matrix:
        """The consistency-only information ``Hc^T Rc^-1 Hc``."""
        return self._pattern.csc(self.prior_data)

    @property
    def obs_data(self) -> NDArray[np.float64]:
        """(nnz,) observation information only (``data - prior_data``)."""
        return self.data - self.prior_data

    def _prior(self) -> NDArray[np.float64]:
        w_ii, w_jj, w_ij = self.model.edge_blocks(self.mesh, self.n)
        pii, pjj, pij, pji = self._pattern.edge_pos
        vals = np.concatenate([w_ii, w_jj, w_ij, np.swapaxes(w_ij, 1, 2)]).ravel()
        pos = np.concatenate([pii, pjj, pij, pji]).ravel()
        return np.bincount(pos, weights=vals, minlength=self.nnz)

    def copy(self) -> AngularProfile:
        """An independent copy sharing the (read-only) mesh and pattern."""
        other = object.__new__(AngularProfile)
        other.mesh, other.n, other.model = self.mesh, self.n, self.model
        other.metadata = dict(self.metadata)
        other.trend, other._trend = self.trend, self._trend
        other._pattern, other.prior_data = self._pattern, self.prior_data
        other._data, other._y = self._data.copy(), self._y.copy()
        other._version, other._stats = self._version, self._stats
        return other

    # ---------------------------------------------------------------- observations
    def observe(
        self,
        directions: ArrayLike,
        z: ArrayLike,
        R: ArrayLike,
        method: Method | None = None,
    ) -> None:
        """Fuse a batch of observations taken from the given viewing directions.

        Parameters
        ----------
        directions : (m, 3) or (3,) array_like
            Unit vectors from the object to the sensor, in the object frame. Norms within
            :data:`fusion.mesh.DIRECTION_TOL` (1e-3) of 1 are normalised; others are refused.
        z : (m,) or (m, n) array_like
            Observed values (one observation also as ``(n,)``).
        R : scalar, (m,), (m, n) or (m, n, n) array_like
            Noise: isotropic variance, per-observation variance, per-component variances, or
            full covariance (one observation also as ``(n,)`` or ``(n, n)``).
        method : {"nearest", "barycentric"}, optional
            Observation model; default :func:`fusion.observation.default_method` (nearest on
            a mesh without faces such as a ring, barycentric where the mesh has faces).

        Raises
        ------
        FusionValueError
            Any bad value (the message names the index and value). Nothing is applied then.
        """
        d = check_directions(directions)
        method = resolve_method(self.mesh, method)
        zz, rinv = self._check_zr(z, R, len(d))
        if method == "nearest":
            self._add_nodes(self.mesh.nearest(d), zz, rinv)
        else:
            cell, w = self.mesh.locate(d)
            self._add_cells(cell, w, zz, rinv)
        after_update(self)

    def observe_nodes(self, nodes: ArrayLike, z: ArrayLike, R: ArrayLike) -> None:
        """Fuse observations of given node states (``H`` selects node ``nodes[k]``).

        Parameters
        ----------
        nodes : (m,) array_like of int
        z : (m,) or (m, n) array_like
        R : scalar, (m,), (m, n) or (m, n, n) array_like
        """
        idx = np.atleast_1d(np.asarray(nodes))
        if idx.ndim != 1 or (idx.size and not np.issubdtype(idx.dtype, np.integer)):
            raise FusionValueError(f"nodes must be a 1D integer array; got {idx.dtype} {idx.shape}")
        bad = (idx < 0) | (idx >= self.mesh.N)
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise FusionValueError(
                f"nodes[{i}] = {int(idx[i])} is not a node index in [0, {self.mesh.N - 1}]"
            )
        zz, rinv = self._check_zr(z, R, len(idx))
        self._add_nodes(idx.astype(np.int64), zz, rinv)
        after_update(self)

    def observe_cells(
        self, cells: ArrayLike, weights: ArrayLike, z: ArrayLike, R: ArrayLike
    ) -> None:
        """Fuse barycentric observations on already-located cells (see :meth:`Mesh.locate`).

        Parameters
        ----------
        cells : (m,) array_like of int
            Rows of ``mesh.cells``.
        weights : (m, k) array_like
            Barycentric weights (finite, non-negative, summing to 1).
        z, R
            As in :meth:`observe`.
        """
        c = np.atleast_1d(np.asarray(cells))
        ncell = len(self.mesh.cells)
        if c.ndim != 1 or (c.size and not np.issubdtype(c.dtype, np.integer)):
            raise FusionValueError(f"cells must be a 1D integer array; got {c.dtype} {c.shape}")
        bad = (c < 0) | (c >= ncell)
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise FusionValueError(f"cells[{i}] = {int(c[i])} is not in [0, {ncell - 1}]")
        w = np.asarray(weights, dtype=np.float64)
        k = self.mesh.cells.shape[1]
        if w.shape != (len(c), k):
            raise FusionValueError(f"weights must have shape ({len(c)}, {k}); got {w.shape}")
        badw = ~np.isfinite(w).all(axis=1) | (w < -1e-12).any(axis=1)
        badw |= np.abs(w.sum(axis=1) - 1.0) > 1e-9
        if badw.any():
            i = int(np.flatnonzero(badw)[0])
            raise FusionValueError(
                f"weights[{i}] = {w[i].tolist()} are not barycentric (finite, >= 0, sum 1)"
            )
        zz, rinv = self._check_zr(z, R, len(c))
        self._add_cells(c.astype(np.int64), w, zz, rinv)
        after_update(self)

    def _check_zr(
        self, z: ArrayLike, R: ArrayLike, m: int
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Validate ``z`` and ``R`` (:mod:`fusion.observation`); return ``z`` (m, n), ``R^-1``."""
        return as_values(z, m, self.n), noise_information(R, m, self.n)

    def _add_nodes(self, nodes: NDArray, z: NDArray, rinv: NDArray) -> None:
        before = self.obs_stats
        kernels.add_nodes(self._data, self._y, self._pattern.diag_pos, nodes, z, rinv)
        self._version += 1
        self._extend_stats(before, z, rinv)

    def _add_cells(self, cell: NDArray, w: NDArray, z: NDArray, rinv: NDArray) -> None:
        before = self.obs_stats
        kernels.add_cells(
            self._data, self._y, self._pattern.cell_pos, self.mesh.cells, cell,
            np.ascontiguousarray(w), z, rinv,
        )
        self._version += 1
        self._extend_stats(before, z, rinv)

    # ---------------------------------------------------------------- evidence statistics
    @property
    def obs_stats(self) -> ObservationStatistics | None:
        """``z^T R^-1 z``, ``log |R|`` and counts of the observations behind ``(Y, y)``.

        Needed only for the absolute evidence (:mod:`fusion.evidence`). Kept through
        ``observe*``, :meth:`fuse`, :meth:`subtract` and :meth:`copy`; None as soon as ``data``
        or ``y`` changed by any other means (DDF messages, :meth:`add_information`,
        :meth:`add_sparse`, a file, an assignment, any write followed by
        :meth:`mark_modified`), since the statistics no longer describe them. They are tied
        to :attr:`version`, so checking them costs nothing. Assigning declares that the given
        statistics describe the current ``(data, y)``.
        """
        rec = self._stats
        if rec is None:
            return None
        stats, version = rec
        if version == self._version:
            return stats
        self._stats = None
        return None

    @obs_stats.setter
    def obs_stats(self, stats: ObservationStatistics | None) -> None:
        self._stats = None if stats is None else (stats, self._version)

    def _extend_stats(
        self, before: ObservationStatistics | None, z: NDArray, rinv: NDArray
    ) -> None:
        if before is not None:
            self.obs_stats = before + ObservationStatistics.of(z, rinv)


    # ---------------------------------------------------------------- information algebra
    def _check_compatible(self, other: AngularProfile) -> None:
        if not isinstance(other, AngularProfile):
            raise FusionValueError(f"expected an AngularProfile; got {type(other).__name__}")
        if other.mesh.fingerprint != self.mesh.fingerprint:
            raise FusionValueError(
                "profiles are on different meshes: fingerprint "
                f"{other.mesh.fingerprint[:12]} != {self.mesh.fingerprint[:12]}"
            )
        if other.n != self.n:
            raise FusionValueError(f"state dimensions differ: n = {other.n} vs {self.n}")
        if not np.array_equal(other.prior_data, self.prior_data):
            raise FusionValueError("profiles have different consistency models (Rc, F)")
        if other.trend != self.trend:
            raise FusionValueError(
                f"profiles have different prior trends: {other.trend!r} vs {self.trend!r}"
            )

    def fuse(self, other: AngularProfile) -> None:
        """Add another independent profile's observation information (its prior is not added)."""
        self._check_compatible(other)
        a, b = self.obs_stats, other.obs_stats
        self._data += other.obs_data
        self._y += other._y
        self._version += 1
        self.obs_stats = None if a is None or b is None else a + b
        after_update(self)

    def subtract(self, other: AngularProfile) -> None:
        """Remove information held in common with ``other`` (its observation information)."""
        self._check_compatible(other)
        a, b = self.obs_stats, other.obs_stats
        self._data -= other.obs_data
        self._y -= other._y
        self._version += 1
        self.obs_stats = None if a is None or b is None else a - b
        after_update(self)

    def add_information(self, d_data: ArrayLike, d_y: ArrayLike, sign: float = 1.0) -> None:
        """Add ``sign * (d_data, d_y)`` on the fixed pattern (validated, all or nothing).

        Parameters
        ----------
        d_data : (nnz,) array_like
            Information-matrix increment aligned with :attr:`indices`.
        d_y : (N n,) array_like
            Information-vector increment.
        sign : float
            +1 to add, -1 to subtract.
        """
        dd = np.asarray(d_data, dtype=np.float64)
        dy = np.asarray(d_y, dtype=np.float64)
        if dd.shape != (self.nnz,) or dy.shape != (self.size,):
            raise FusionValueError(
                f"information increments must have shapes ({self.nnz},) and ({self.size},); "
                f"got {dd.shape} and {dy.shape}"
            )
        for name, a in (("d_data", dd), ("d_y", dy)):
            bad = ~np.isfinite(a)
            if bad.any():
                i = int(np.flatnonzero(bad)[0])
                raise FusionValueError(f"{name}[{i}] is not finite: {a[i]}")
        self._data += sign * dd
        self._y += sign * dy
        self._version += 1
        after_update(self)

    def subtract_information(self, d_data: ArrayLike, d_y: ArrayLike) -> None:
        """Subtract an information increment (see :meth:`add_information`)."""
        self.add_information(d_data, d_y, sign=-1.0)

    def add_sparse(
        self,
        data_idx: ArrayLike,
        data_val: ArrayLike,
        y_idx: ArrayLike,
        y_val: ArrayLike,
    ) -> None:
        """Add sparse increments in place, ``O(k + j)`` (validated, all or nothing).

        Parameters
        ----------
        data_idx : (k,) int
            Positions in :attr:`data` (repeats accumulate).
        data_val : (k,) float
        y_idx : (j,) int
            Positions in :attr:`y`.
        y_val : (j,) float
        """
        di, dv = np.asarray(data_idx), np.asarray(data_val, dtype=np.float64)
        yi, yv = np.asarray(y_idx), np.asarray(y_val, dtype=np.float64)
        for name, idx, val, top in (("data", di, dv, self.nnz), ("y", yi, yv, self.size)):
            if idx.ndim != 1 or idx.shape != val.shape:
                raise FusionValueError(
                    f"{name} indices and values must be 1D of equal length; got {idx.shape} "
                    f"and {val.shape}"
                )
            if idx.size and not np.issubdtype(idx.dtype, np.integer):
                raise FusionValueError(f"{name} indices must be integers; got {idx.dtype}")
            bad = (idx < 0) | (idx >= top)
            if bad.any():
                i = int(np.flatnonzero(bad)[0])
                raise FusionValueError(
                    f"{name} index [{i}] = {int(idx[i])} outside [0, {top - 1}]"
                )
            bad = ~np.isfinite(val)
            if bad.any():
                i = int(np.flatnonzero(bad)[0])
                raise FusionValueError(f"{name} value [{i}] is not finite: {val[i]}")
        # an empty index list (e.g. ``[]``) is float: nothing to add there
        np.add.at(self._data, di.astype(np.int64, copy=False), dv)
        np.add.at(self._y, yi.astype(np.int64, copy=False), yv)
        self._version += 1
        after_update(self)

    # ---------------------------------------------------------------- recovery
    def factor(self):
        """Numeric factorisation of ``Y`` (see :mod:`fusion.recovery`).

        Raises
        ------
        NotObservableError
            ``Y`` is singular: no genuine observation yet (rank ``N - 1`` under the prior).
        """
        return self._pattern.recovery.factor(self.data)

    @property
    def trend_design(self) -> Trend | None:
        """The trend's design (:class:`fusion.trend.Trend`), None without a trend."""
        return self._trend

    def posterior(self) -> TrendPosterior | None:
        """With a trend: its :class:`~fusion.trend.TrendPosterior` (Woodbury on the factor of
        ``Y``); None without one.

        Raises
        ------
        NotObservableError
            ``Y`` is singular, or the observations do not identify the trend.
        """
        if self._trend is None:
            return None
        if self._trend.scale is None:
            return TrendPosterior(self.factor(), self.prior, self._pattern.csc(self.obs_data),
                                  self._trend)
        obs, _ = self.field_information()
        return TrendPosterior(self._pattern.recovery.factor(self.prior_data + obs), self.prior,
                              self._pattern.csc(obs), self._trend)

    def field_information(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """The observation information ``(O, y)`` in the consistency field's coordinates.

        With a scaled trend (``"projected"``: the profile is ``X beta + D u``,
        :mod:`fusion.trend`) ``x~ = D^-1 x`` observes ``D O D`` (on the pattern, ``(nnz,)``)
        and ``D y``; otherwise :attr:`obs_data` and :attr:`y` themselves.
        """
        t = self._trend
        if t is None or t.scale is None:
            return self.obs_data, self.y
        es = t.entry_scale(self.indptr, self.indices)
        return self.obs_data * es, self.y * t.scale

    def estimate(self) -> Estimate:
        """Recover the mean ``Y^-1 y`` and the marginal variances ``diag(Y^-1)``.

        With a trend, of the posterior with the trend's coefficients integrated out
        (:mod:`fusion.trend`): ``Y_post = Y - B C^-1 B^T``, by Woodbury on ``Y``'s factor.

        Returns
        -------
        Estimate

        Raises
        ------
        NotObservableError
            The profile is not yet observable (or its data do not identify the trend).
        """
        shape = (self.mesh.N, self.n)
        post = self.posterior()
        if post is not None:
            return Estimate(mean=post.solve(self.y).reshape(shape),
                            var=post.marginal_variances().reshape(shape),
                            logdet=post.logdet(), trend_coef=post.coefficients(self.y))
        f = self.factor()
        mean = f.solve(self.y).reshape(shape)
        var = f.marginal_variances().reshape(shape)
        return Estimate(mean=mean, var=var, logdet=float(f.logdet()))

    def check_invariants(self, tol: float = 1e-9) -> None:
        """Check the strict-mode invariants now (:func:`fusion.strict.check_profile`).

        Pattern, finiteness, symmetry, non-negative diagonal, and positive semi-definiteness
        for small profiles.

        Raises
        ------
        fusion.strict.StrictModeError
            An invariant does not hold (names the entry); a :class:`FusionValueError`.
        """
        check_profile(self, tol)
