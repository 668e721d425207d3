"""Observation shapes and the default observation model: one set of rules for every entry point.

Every function of :mod:`fusion` that takes observations or candidate observations
(:meth:`AngularProfile.observe <fusion.profile.AngularProfile.observe>`, ``observe_nodes``,
``observe_cells``, :func:`fusion.observation_gains`, :func:`fusion.next_best_view`,
:func:`fusion.next_best_direction`, :func:`fusion.joint_information_gain`,
:func:`fusion.information_gain`, :meth:`FusionNode.observe <fusion.ddf.FusionNode.observe>` ...)
reads its arguments through this module, so they all accept the same shapes.

For ``m`` observations of an ``n``-dimensional state:

============ =================================================================================
argument     accepted shapes
============ =================================================================================
directions   ``(m, 3)``; one direction also as ``(3,)``. Norms within
             :data:`fusion.mesh.DIRECTION_TOL` of 1 are normalised, others refused.
z            ``(m, n)``; ``(m,)`` when ``n = 1``; one observation also as ``(n,)``; a scalar
             when ``m = n = 1``.
R            a scalar (the same variance times ``I_n`` for all), ``(m,)`` (one variance per
             observation, times ``I_n``), ``(m, n)`` (per-component variances), ``(m, n, n)``
             (full covariances); one observation also as ``(n,)`` or ``(n, n)``. Symmetric
             positive definite.
============ =================================================================================

The default observation model (:func:`default_method`) is ``"nearest"`` on a mesh without faces
(a ring, as in the paper, or a bare graph) and ``"barycentric"`` where the mesh has faces
(icosphere, triangulated user meshes).
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fusion.errors import FusionValueError

Method = Literal["nearest", "barycentric"]
METHODS: tuple[str, ...] = ("nearest", "barycentric")


def default_method(mesh) -> Method:
    """The observation model used when none is given.

    Parameters
    ----------
    mesh : fusion.mesh.Mesh

    Returns
    -------
    {"nearest", "barycentric"}
        ``"barycentric"`` if the mesh has faces, else ``"nearest"`` (rings observe at the
        nearest node, as in the paper).
    """
    return "barycentric" if mesh.faces is not None else "nearest"


def resolve_method(mesh, method: str | None) -> Method:
    """``method``, or :func:`default_method` when None; refuses unknown names."""
    if method is None:
        return default_method(mesh)
    if method not in METHODS:
        raise FusionValueError(f"method must be 'nearest' or 'barycentric'; got {method!r}")
    return method  # type: ignore[return-value]


def as_values(z: ArrayLike, m: int, n: int, name: str = "z") -> NDArray[np.float64]:
    """Observed values as a finite ``(m, n)`` float64 copy (shapes: module table).

    Raises
    ------
    FusionValueError
        Another shape, or a non-finite entry (names the index and value).
    """
    zz = np.array(z, dtype=np.float64, copy=True)
    if zz.ndim == 0 and m == 1 and n == 1:
        zz = zz.reshape(1, 1)
    elif zz.ndim == 1 and n == 1 and zz.shape[0] == m:
        zz = zz[:, None]
    elif zz.ndim == 1 and m == 1 and zz.shape[0] == n:
        zz = zz[None, :]
    if zz.shape != (m, n):
        alt = ([f"({m},)"] if n == 1 else []) + [f"({m}, {n})"] + ([f"({n},)"] if m == 1 else [])
        raise FusionValueError(
            f"{name} must have shape {' or '.join(dict.fromkeys(alt))} for {m} observation(s) of "
            f"dimension {n}; got shape {np.shape(z)}"
        )
    bad = ~np.isfinite(zz).all(axis=1)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise FusionValueError(f"{name}[{i}] is not finite: {zz[i].tolist()}")
    return zz


def as_noise(R: ArrayLike, m: int, n: int, name: str = "R") -> NDArray[np.float64]:
    """Observation noise as ``(m, n, n)`` symmetric positive definite float64 (module table).

    Raises
    ------
    FusionValueError
        Another shape, a non-finite entry, an asymmetric or non-positive-definite matrix (names
        the index and value).
    """
    given = np.shape(R)
    rr = np.array(R, dtype=np.float64, copy=True)
    if rr.ndim == 0:
        rr = np.full(m, float(rr))
    elif m == 1 and rr.shape == (n,) and n > 1:
        rr = rr[None, :]
    elif m == 1 and rr.shape == (n, n) and n > 1:
        rr = rr[None, :, :]
    if rr.shape == (m,):
        full = rr[:, None, None] * np.eye(n)
    elif rr.shape == (m, n):
        full = rr[:, :, None] * np.eye(n)
    elif rr.shape == (m, n, n):
        full = rr
    else:
        one = f", or ({n},) / ({n}, {n}) for one observation" if m == 1 and n > 1 else ""
        raise FusionValueError(
            f"{name} must be a scalar or have shape ({m},), ({m}, {n}) or ({m}, {n}, {n}){one}; "
            f"got shape {given}"
        )
    bad = ~np.isfinite(full).all(axis=(1, 2))
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise FusionValueError(f"{name}[{i}] is not finite: {full[i].tolist()}")
    if n == 1:
        low = full[:, 0, 0]
    else:
        scale = np.abs(full).max(axis=(1, 2)) if m else np.zeros(0)
        asym = np.abs(full - np.swapaxes(full, 1, 2)).max(axis=(1, 2)) if m else np.zeros(0)
        if (asym > 1e-12 * scale).any():
            i = int(np.flatnonzero(asym > 1e-12 * scale)[0])
            raise FusionValueError(f"{name}[{i}] is not symmetric: {full[i].tolist()}")
        low = np.linalg.eigvalsh(full).min(axis=1) if m else np.zeros(0)
    bad = low <= 0
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise FusionValueError(
            f"{name}[{i}] must be positive definite (variances > 0); got {full[i].tolist()}"
        )
    return np.ascontiguousarray(full)


def noise_information(R: ArrayLike, m: int, n: int, name: str = "R") -> NDArray[np.float64]:
    """``R^-1`` as ``(m, n, n)`` of a validated noise (see :func:`as_noise`)."""
    full = as_noise(R, m, n, name)
    return np.ascontiguousarray(1.0 / full if n == 1 else np.linalg.inv(full))
