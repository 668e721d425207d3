"""Profile files: a self-describing HDF5 (``.h5``) or NumPy (``.npz``) file per profile.

Both containers hold the same keys (HDF5 groups / ``npz`` names with ``/``), readable with
h5py or numpy alone:

==================== ============ ==========================================================
key                  shape        meaning
==================== ============ ==========================================================
``format``           str          ``"angprof-profile"``
``format_version``   int          ``1``
``mesh/kind``        str          ``ring`` / ``icosphere`` / ``custom``
``mesh/level``       int          icosphere level (``-1`` if none)
``mesh/nodes``       (N, 3) f8    unit viewing directions, object frame
``mesh/edges``       (E, 2) i8    consistency graph edges ``i < j``
``mesh/faces``       (F, 3) i8    triangles (``(0, 3)`` for a ring)
``n``                int          state dimension per direction
``Y/indptr``         (Nn+1,) i8   CSC column pointers of the information matrix
``Y/indices``        (nnz,) i4    CSC row indices (sorted)
``Y/data``           (nnz,) f8    information matrix values (prior + observations)
``prior/data``       (nnz,) f8    consistency prior ``Hc^T Rc^-1 Hc`` on the same pattern
``y``                (Nn,) f8     information vector
``consistency/rc``   any f8       ``Rc`` as given (scalar, per edge, n x n, per edge n x n)
``consistency/F``    (n, n) f8    consistency transition (identity if absent)
``consistency/rc_scaling`` str    ``none`` / ``edge_length``
``metadata``         str          JSON object (object id, observable, units, source ...)
``estimate/mean``    (N, n) f8    optional: recovered mean ``Y^-1 y``
``estimate/var``     (N, n) f8    optional: marginal variances ``diag(Y^-1)``
``estimate/logdet``  f8           optional: ``log |Y|``
==================== ============ ==========================================================

State index ``node * n + component``. Files are written atomically (temporary file, then rename).
"""

from __future__ import annotations

import contextlib
import json
import os
import tempfile
import zipfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from fusion.errors import FusionError, ProfileFileError
from fusion.mesh import Mesh
from fusion.profile import AngularProfile, Estimate

FORMAT = "angprof-profile"
FORMAT_VERSION = 1
SUPPORTED_VERSIONS = (1,)

_REQUIRED = (
    "format", "format_version", "mesh/kind", "mesh/level", "mesh/nodes", "mesh/edges",
    "mesh/faces", "n", "Y/indptr", "Y/indices", "Y/data", "prior/data", "y", "consistency/rc",
    "consistency/rc_scaling", "metadata",
)


def _arrays(profile: AngularProfile, estimate: Estimate | None) -> dict[str, Any]:
    m = profile.mesh
    out: dict[str, Any] = {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "mesh/kind": m.kind,
        "mesh/level": -1 if m.level is None else m.level,
        "mesh/nodes": m.nodes,
        "mesh/edges": m.edges,
        "mesh/faces": m.faces if m.faces is not None else np.zeros((0, 3), dtype=np.int64),
        "n": profile.n,
        "Y/indptr": profile.indptr,
        "Y/indices": profile.indices,
        "Y/data": profile.data,
        "prior/data": profile.prior_data,
        "y": profile.y,
        "consistency/rc": np.asarray(profile.model.rc, dtype=np.float64),
        "consistency/rc_scaling": profile.model.rc_scaling,
        "metadata": json.dumps(profile.metadata, sort_keys=True),
    }
    if profile.model.F is not None:
        out["consistency/F"] = np.asarray(profile.model.F)
    if estimate is not None:
        out["estimate/mean"] = estimate.mean
        out["estimate/var"] = estimate.var
        out["estimate/logdet"] = float(estimate.logdet)
    return out


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike) -> Iterator[Path]:
    """A temporary file beside ``path``, renamed onto ``path`` when the block ends without error
    (removed otherwise): readers never see a half-written file. The one atomic write of the
    project (profiles, run directories, schema files)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=path.name + ".", suffix=".tmp", dir=path.parent)
    os.close(fd)
    try:
        yield Path(tmp)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def write_atomic(path: str | os.PathLike, data: bytes | str) -> Path:
    """Write ``data`` (str as UTF-8) to ``path`` atomically (:func:`atomic_path`)."""
    with atomic_path(path) as tmp:
        tmp.write_bytes(data.encode() if isinstance(data, str) else data)
    return Path(path)


def save_profile(
    path: str | os.PathLike, profile: AngularProfile, estimate: Estimate | None = None
) -> Path:
    """Write a profile file (``.h5``/``.hdf5`` -> HDF5, ``.npz`` -> NumPy zip).

    Parameters
    ----------
    path : path-like
        Destination; the suffix chooses the container.
    profile : AngularProfile
    estimate : Estimate, optional
        The recovered mean and variance to store alongside.

    Returns
    -------
    Path
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in (".h5", ".hdf5", ".npz"):
        raise ProfileFileError(
            f"{path}: unknown profile file suffix {path.suffix!r}; use .h5 or .npz"
        )
    try:
        json.dumps(profile.metadata)
    except TypeError as exc:
        raise ProfileFileError(f"{path}: profile metadata is not JSON-serialisable: {exc}") from exc
    arrays = _arrays(profile, estimate)
    with atomic_path(path) as tmp:
        if suffix == ".npz":
            with open(tmp, "wb") as fh:
                np.savez_compressed(fh, **{k: np.asarray(v) for k, v in arrays.items()})
        else:
            import h5py

            with h5py.File(tmp, "w") as h:
                for k, v in arrays.items():
                    h.create_dataset(k, data=v)
    return path


def _read(path: Path) -> dict[str, Any]:
    suffix = path.suffix.lower()
    if not path.exists():
        raise ProfileFileError(f"{path}: no such profile file")
    try:
        if suffix == ".npz":
            with np.load(path, allow_pickle=False) as z:
                return {k: z[k] for k in z.files}
        import h5py

        out: dict[str, Any] = {}
        with h5py.File(path, "r") as h:
            def visit(name, obj):
                if isinstance(obj, h5py.Dataset):
                    out[name] = obj[()]
            h.visititems(visit)
        return out
    except (OSError, ValueError, EOFError, zipfile.BadZipFile, KeyError) as exc:
        raise ProfileFileError(
            f"{path}: cannot read profile file (truncated or corrupt?): {exc}"
        ) from exc


def _text(v: Any) -> str:
    v = v.item() if isinstance(v, np.ndarray) else v
    return v.decode() if isinstance(v, bytes) else str(v)


def load_profile(path: str | os.PathLike) -> tuple[AngularProfile, Estimate | None]:
    """Read a profile file written by :func:`save_profile`.

    Parameters
    ----------
    path : path-like

    Returns
    -------
    profile : AngularProfile
    estimate : Estimate or None
        The stored estimate, if the file has one.

    Raises
    ------
    ProfileFileError
        Missing, truncated or corrupt file, wrong format or version, missing keys, inconsistent
        shapes, or non-finite values (the message names the file and the key).
    """
    path = Path(path)
    a = _read(path)
    missing = [k for k in _REQUIRED if k not in a]
    if "format" in a and _text(a["format"]) != FORMAT:
        raise ProfileFileError(f"{path}: key 'format' is {_text(a['format'])!r}, not {FORMAT!r}")
    if missing:
        raise ProfileFileError(f"{path}: missing key {missing[0]!r} (and {len(missing) - 1} more)")
    version = int(np.asarray(a["format_version"]))
    if version not in SUPPORTED_VERSIONS:
        raise ProfileFileError(
            f"{path}: format_version {version} is not supported (this build reads "
            f"{list(SUPPORTED_VERSIONS)})"
        )
    for k, v in a.items():
        if isinstance(v, np.ndarray) and v.dtype.kind == "f" and not np.isfinite(v).all():
            i = int(np.flatnonzero(~np.isfinite(v.ravel()))[0])
            raise ProfileFileError(f"{path}: key {k!r} holds a non-finite value at flat index {i}")
    try:
        faces = np.asarray(a["mesh/faces"])
        level = int(np.asarray(a["mesh/level"]))
        mesh = Mesh.from_arrays(
            a["mesh/nodes"],
            faces=faces if len(faces) else None,
            edges=a["mesh/edges"],
            kind=_text(a["mesh/kind"]),  # type: ignore[arg-type]
            level=None if level < 0 else level,
        )
        metadata = json.loads(_text(a["metadata"]))
        profile = AngularProfile(
            mesh,
            n=int(np.asarray(a["n"])),
            rc=np.asarray(a["consistency/rc"]),
            F=a.get("consistency/F"),
            rc_scaling=_text(a["consistency/rc_scaling"]),  # type: ignore[arg-type]
            metadata=metadata,
        )
    except (FusionError, ValueError, TypeError) as exc:
        raise ProfileFileError(f"{path}: invalid mesh or model: {exc}") from exc
    for key, ref in (("Y/indptr", profile.indptr), ("Y/indices", profile.indices)):
        if not np.array_equal(np.asarray(a[key]), ref):
            raise ProfileFileError(f"{path}: key {key!r} does not match the mesh's pattern")
    for key, shape in (("Y/data", (profile.nnz,)), ("prior/data", (profile.nnz,)),
                       ("y", (profile.size,))):
        if np.shape(a[key]) != shape:
            raise ProfileFileError(
                f"{path}: key {key!r} has shape {np.shape(a[key])}, expected {shape}"
            )
    if not np.allclose(a["prior/data"], profile.prior_data, rtol=1e-12, atol=1e-12):
        raise ProfileFileError(f"{path}: key 'prior/data' disagrees with consistency/rc and F")
    profile.data[:] = a["Y/data"]
    profile.y[:] = a["y"]
    estimate = None
    if "estimate/mean" in a:
        shape = (mesh.N, profile.n)
        for key in ("estimate/mean", "estimate/var"):
            if np.shape(a.get(key)) != shape:
                raise ProfileFileError(
                    f"{path}: key {key!r} has shape {np.shape(a.get(key))}, expected {shape}"
                )
        estimate = Estimate(
            mean=np.asarray(a["estimate/mean"]),
            var=np.asarray(a["estimate/var"]),
            logdet=float(np.asarray(a.get("estimate/logdet", np.nan))),
        )
    return profile, estimate
