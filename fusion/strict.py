"""Strict mode: check a profile's invariants after every update (after trimesh's ``tol.strict``).

:func:`check_profile` checks one profile whenever it is called. Strict mode calls it for you
after every change of a profile's information (:meth:`AngularProfile.observe
<fusion.profile.AngularProfile.observe>`, ``observe_nodes``, ``observe_cells``, ``fuse``,
``subtract``, ``add_information``, ``add_sparse``) and after every
:meth:`FusionNode.observe <fusion.ddf.FusionNode.observe>`, ``observe_nodes`` and
:meth:`FusionNode.receive <fusion.ddf.FusionNode.receive>`::

    from fusion.strict import strict_mode

    with strict_mode() as stats:
        profile.observe(d, z, R)        # raises StrictModeError if an invariant breaks
    assert stats.checks >= 1

Strict mode is off unless a caller enters :func:`strict_mode`; it is meant for tests (the
suite's ``fusion_strict`` fixture in ``tests/conftest.py``) and costs one context-variable
lookup per update when off. The switch is a :class:`contextvars.ContextVar`, local to the
thread / task that entered it: this is the package's one documented test hook, not a setting.

Invariants of a profile ``(Y, y)`` on its fixed pattern:

* pattern: ``indptr``/``indices`` are the mesh's pattern (read-only, the shared object) and
  ``data`` has ``nnz`` entries, ``y`` has ``N n``;
* finiteness of ``data``, ``y`` and the prior;
* symmetry of ``Y`` and of the prior (relative ``tol``);
* a non-negative diagonal, and ``Y`` positive semi-definite where cheap (dense eigenvalues up to
  :data:`PSD_MAX_SIZE` states; beyond that only the diagonal is checked).
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from contextvars import ContextVar
from dataclasses import dataclass

import numpy as np

from fusion.errors import StrictModeError

__all__ = ["PSD_MAX_SIZE", "StrictModeError", "StrictStats", "active", "after_update",
           "check_profile", "strict_mode"]

#: Largest state size ``N n`` whose positive semi-definiteness is checked with a dense
#: eigen-decomposition (a few milliseconds); larger profiles get the diagonal check only.
PSD_MAX_SIZE = 400


@dataclass
class StrictStats:
    """What strict mode checked while it was on.

    Attributes
    ----------
    tol : float
        Relative tolerance of the checks.
    checks : int
        Profile checks run.
    psd_checks : int
        Of which with the dense positive-semi-definite test.
    """

    tol: float = 1e-9
    checks: int = 0
    psd_checks: int = 0


_STRICT: ContextVar[StrictStats | None] = ContextVar("fusion_strict", default=None)


@contextlib.contextmanager
def strict_mode(tol: float = 1e-9) -> Iterator[StrictStats]:
    """Turn strict mode on for the enclosed block (this thread / task only).

    Parameters
    ----------
    tol : float
        Relative tolerance of the symmetry and semi-definiteness checks.

    Yields
    ------
    StrictStats
        Counters of the checks run inside the block.
    """
    stats = StrictStats(tol=float(tol))
    token = _STRICT.set(stats)
    try:
        yield stats
    finally:
        _STRICT.reset(token)


def active() -> StrictStats | None:
    """The counters of the strict mode in force, or None when it is off."""
    return _STRICT.get()


def check_profile(profile, tol: float = 1e-9, where: str = "profile") -> bool:
    """Check the invariants of a profile (module notes); True if the PSD test was run.

    Parameters
    ----------
    profile : AngularProfile
    tol : float
        Relative tolerance (scaled by the largest magnitude in ``Y``).
    where : str
        Prefix of the error message (the caller, e.g. ``"node 3, object 7"``).

    Raises
    ------
    StrictModeError
        An invariant does not hold (the message names it, with the entry and value).
    """
    pat = profile.pattern
    if profile.indptr is not pat.indptr or profile.indices is not pat.indices:
        raise StrictModeError(f"{where}: pattern arrays are not the mesh's shared pattern")
    if profile.data.shape != (pat.nnz,) or profile.y.shape != (profile.size,):
        raise StrictModeError(
            f"{where}: data/y have shapes {profile.data.shape}/{profile.y.shape}; expected "
            f"({pat.nnz},)/({profile.size},)"
        )
    for name, a in (("Y data", profile.data), ("y", profile.y), ("prior", profile.prior_data)):
        bad = ~np.isfinite(a)
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise StrictModeError(f"{where}: {name}[{i}] is not finite: {a[i]!r}")
    tpos, is_diag = pat.transpose_map
    scale = max(1.0, float(np.abs(profile.data).max(initial=0.0)))
    for name, a in (("Y", profile.data), ("prior", profile.prior_data)):
        asym = np.abs(a - a[tpos])
        if asym.size and asym.max() > tol * scale:
            k = int(np.argmax(asym))
            raise StrictModeError(
                f"{where}: {name} is not symmetric at pattern entry {k}: {a[k]!r} vs its "
                f"transpose {a[tpos[k]]!r}"
            )
    diag = profile.data[is_diag]
    if (diag < -tol * scale).any():
        k = int(np.flatnonzero(diag < -tol * scale)[0])
        raise StrictModeError(f"{where}: Y has a negative diagonal entry {diag[k]!r} (#{k})")
    if profile.size > PSD_MAX_SIZE:
        return False
    low = float(np.linalg.eigvalsh(profile.Y.toarray()).min())
    if low < -tol * scale * profile.size:
        raise StrictModeError(
            f"{where}: Y is not positive semi-definite: smallest eigenvalue {low:.3g}"
        )
    return True


def after_update(profile, where: str = "profile") -> None:
    """Hook called after every update of ``profile``: :func:`check_profile` in strict mode."""
    stats = _STRICT.get()
    if stats is None:
        return
    psd = check_profile(profile, stats.tol, where)
    stats.checks += 1
    stats.psd_checks += int(psd)
