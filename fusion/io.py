"""Profile files: a self-describing HDF5 (``.h5``) or NumPy (``.npz``) file per profile.

Both containers hold the same keys (HDF5 datasets in groups / ``npz`` members named with
``/``), readable with h5py or numpy alone (format version 2):

========================== ============ ===================================================
key                        shape, type  meaning
========================== ============ ===================================================
``format``                 bytes        ``b"angprof-profile"``
``format_version``         int          ``2``
``digest``                 bytes        hex SHA-256 of every other key (:func:`content_digest`)
``mesh/kind``              bytes        ``ring`` / ``icosphere`` / ``custom``
``mesh/level``             int          icosphere level (``-1`` if none)
``mesh/nodes``             (N, 3) f8    unit viewing directions, object frame
``mesh/edges``             (E, 2) int   oriented consistency edges ``(i, j)``: ``x_j - F x_i``
``mesh/faces``             (F, 3) int   triangles (``(0, 3)`` for a ring)
``n``                      int          state dimension per direction
``Y/indptr``               (Nn+1,) int  CSC column pointers of the information matrix
``Y/indices``              (nnz,) int   CSC row indices (sorted)
``Y/data``                 (nnz,) f8    information matrix values (prior + observations)
``prior/data``             (nnz,) f8    consistency prior ``Hc^T Rc^-1 Hc`` on the same pattern
``y``                      (Nn,) f8     information vector
``consistency/rc``         f8           ``Rc``: scalar, (E,), (n, n) or (E, n, n)
``consistency/F``          (n, n) f8    optional: consistency transition (identity if absent)
``consistency/rc_scaling`` bytes        ``none`` / ``edge_length``
``consistency/trend``      bytes        optional: ``elevation`` or ``projected`` (absent: ``none``)
``metadata``               bytes        UTF-8 JSON object (object id, observable, units ...)
``estimate/mean``          (N, n) f8    optional: recovered mean ``Y^-1 y``
``estimate/var``           (N, n) f8    optional: marginal variances ``diag(Y^-1)``, >= 0
``estimate/logdet``        f8           optional: ``log |Y|``
========================== ============ ===================================================

State index ``node * n + component``; ``nnz = n^2 (N + 2E)``. Text is stored as fixed-length
UTF-8 bytes (``|S``), integers as any integer dtype, floats as float64. In HDF5 every
non-empty array dataset also carries the fletcher32 checksum filter. Files are built in memory,
then written atomically (a temporary ``NAME.*.tmp`` beside it, then rename), with the mode the
umask gives; a write that fails (full disk) raises :class:`ProfileFileError` and leaves nothing.

Reading (:func:`load_profile`) refuses, with one :class:`~fusion.errors.ProfileFileError`
line naming the file and the key: anything that is not a regular file; a corrupt container;
HDF5 soft or external links, external storage and virtual datasets; missing or unknown keys;
a dtype of the wrong kind (complex, object, float where an int is due ...), a shape that does
not fit the mesh (checked on the declared shape, before anything is read); non-finite values
(scalars included); an unknown ``format_version``, mesh kind or scaling; negative variances;
and a digest that does not match the content. Format version 1 files (no digest) are refused
with a message saying so: re-save them with the version that wrote them.
"""

from __future__ import annotations

import contextlib
import hashlib
import io
import json
import os
import re
import secrets
import struct
import zipfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from fusion.errors import FusionError, ProfileFileError
from fusion.files import stat_regular_file
from fusion.mesh import Mesh
from fusion.profile import AngularProfile, Estimate
from fusion.trend import TREND_KINDS

FORMAT = "angprof-profile"
FORMAT_VERSION = 2
SUPPORTED_VERSIONS = (2,)
MESH_KINDS = ("ring", "icosphere", "custom")
RC_SCALINGS = ("none", "edge_length")

#: Bounds checked on declared sizes before anything is allocated.
MAX_NODES = 1 << 21
MAX_EDGES = 1 << 23
MAX_STATE_DIM = 1024
MAX_ENTRIES = 1 << 27
MAX_TEXT_BYTES = 1 << 20

_TEXT = ("format", "digest", "mesh/kind", "consistency/rc_scaling", "consistency/trend",
         "metadata")
_INT_SCALARS = ("format_version", "mesh/level", "n")
_REQUIRED = (
    "format", "format_version", "digest", "mesh/kind", "mesh/level", "mesh/nodes", "mesh/edges",
    "mesh/faces", "n", "Y/indptr", "Y/indices", "Y/data", "prior/data", "y", "consistency/rc",
    "consistency/rc_scaling", "metadata",
)
_ESTIMATE = ("estimate/mean", "estimate/var", "estimate/logdet")
_OPTIONAL = ("consistency/F", "consistency/trend", *_ESTIMATE)
_KNOWN = frozenset(_REQUIRED + _OPTIONAL)
_INT_ARRAYS = ("mesh/edges", "mesh/faces", "Y/indptr", "Y/indices")


# ---------------------------------------------------------------------------------- digest
def _canonical(v: Any) -> tuple[bytes, bytes]:
    """(type tag, bytes) of a value: text UTF-8, integers little-endian int64, floats float64."""
    if isinstance(v, str):
        return b"s", v.encode("utf-8")
    a = np.asarray(v)
    if a.dtype.kind in "iu":
        a, tag = a.astype("<i8"), b"i"
    elif a.dtype.kind == "f":
        a, tag = a.astype("<f8"), b"f"
    else:
        raise ProfileFileError(f"cannot digest a value of dtype {a.dtype}")
    return tag + repr(a.shape).encode(), np.ascontiguousarray(a).tobytes()


def content_digest(values: Mapping[str, Any]) -> str:
    """Hex SHA-256 of a profile file's content, every key but ``digest``.

    For each key in sorted order: the key (UTF-8), a NUL, a type tag (``s`` for text; ``i`` or
    ``f`` then the shape's ``repr``), the payload length (uint64 little-endian) and the payload
    (text as UTF-8; integers as little-endian int64; floats as little-endian float64, C order).

    Parameters
    ----------
    values : mapping of str to str or array_like
    """
    h = hashlib.sha256(b"angprof-profile-digest\0")
    for k in sorted(values):
        if k == "digest":
            continue
        tag, payload = _canonical(values[k])
        h.update(k.encode("utf-8") + b"\0" + tag + b"\0")
        h.update(struct.pack("<Q", len(payload)))
        h.update(payload)
    return h.hexdigest()


# ---------------------------------------------------------------------------------- writing
def _values(profile: AngularProfile, estimate: Estimate | None) -> dict[str, Any]:
    m = profile.mesh
    out: dict[str, Any] = {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "mesh/kind": m.kind,
        "mesh/level": -1 if m.level is None else int(m.level),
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
        out["consistency/F"] = np.asarray(profile.model.F, dtype=np.float64)
    if profile.trend != "none":  # absent means none: files without a trend read as before
        out["consistency/trend"] = profile.trend
    if estimate is not None:
        out["estimate/mean"] = np.asarray(estimate.mean, dtype=np.float64)
        out["estimate/var"] = np.asarray(estimate.var, dtype=np.float64)
        out["estimate/logdet"] = float(estimate.logdet)
    out["digest"] = content_digest(out)
    return out


def write_atomic(
    path: str | os.PathLike, data: bytes | bytearray | memoryview | str, what: str = "file"
) -> Path:
    """Write ``data`` (str as UTF-8) to ``path`` atomically: the one atomic write of the project.

    The bytes go to a private new name beside ``path`` (``O_EXCL``, mode ``0o666`` so the umask
    decides the file's mode, as for any other tool's output), which is then renamed onto
    ``path``: readers never see a half-written file, and no temporary is left behind on error.

    Raises
    ------
    ProfileFileError
        The file cannot be written (full disk, file size limit, permissions), or ``path``
        exists and is not a regular file (a device, FIFO, directory or symbolic link, which the
        rename would replace), naming the file.
    """
    path = Path(path)
    payload = data.encode("utf-8") if isinstance(data, str) else data
    tmp = None
    try:
        if path.is_symlink() or (path.exists() and not path.is_file()):
            # the rename would replace a device, a FIFO, a directory or a link itself
            raise ProfileFileError(f"{path}: cannot write {what}: it exists and is not a "
                                   "regular file")
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = str(path.parent / f"{path.name}.{secrets.token_hex(6)}.tmp")
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
        with os.fdopen(fd, "wb") as fh:
            fh.write(payload)
        os.replace(tmp, path)
    except OSError as exc:
        raise ProfileFileError(
            f"{path}: cannot write {what}: {exc.strerror or _one_line(exc)}"
        ) from exc
    finally:
        if tmp is not None and os.path.exists(tmp):
            os.unlink(tmp)
    return path


#: Names of :func:`write_atomic`'s temporaries: ``NAME.<12 hex digits>.tmp`` beside ``NAME``.
TEMPORARY_NAME = re.compile(r"^.+\.[0-9a-f]{12}\.tmp$")


def remove_stale_temporaries(folder: str | os.PathLike) -> list[Path]:
    """Remove the temporaries :func:`write_atomic` left in ``folder`` and below it (a process
    killed between writing and renaming leaves one); other files are never touched.

    Returns
    -------
    list of Path
        The files removed (none when ``folder`` does not exist).
    """
    removed = []
    for root, _dirs, files in os.walk(folder):
        for name in files:
            if TEMPORARY_NAME.match(name):
                path = Path(root) / name
                with contextlib.suppress(FileNotFoundError):
                    path.unlink()
                    removed.append(path)
    return removed


def _stored(v: Any) -> np.ndarray:
    """The array written for a value (text as fixed-length UTF-8 bytes)."""
    return np.bytes_(v.encode("utf-8")) if isinstance(v, str) else np.asarray(v)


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
    arrays = {k: _stored(v) for k, v in _values(profile, estimate).items()}
    buf = io.BytesIO()  # built in memory: a full disk is then an OSError of a plain write
    if suffix == ".npz":
        np.savez_compressed(buf, **arrays)
    else:
        import h5py

        with h5py.File(buf, "w") as h:
            for k, v in arrays.items():
                checked = v.ndim > 0 and v.size > 0
                h.create_dataset(
                    k, data=v, fletcher32=checked, chunks=True if checked else None
                )
    write_atomic(path, buf.getbuffer(), what="profile file")
    return path


# ---------------------------------------------------------------------------------- reading
def _one_line(exc: BaseException) -> str:
    text = re.sub(r"\s+", " ", str(exc)).strip()
    return f"{type(exc).__name__}: {text[:300]}" if text else type(exc).__name__


class _Npz:
    """Members of an ``.npz`` read one by one: header (dtype, shape) first, data on demand."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.zf = zipfile.ZipFile(path)
        self.members: dict[str, zipfile.ZipInfo] = {}
        try:
            self._index()
        except BaseException:
            self.zf.close()
            raise

    def _index(self) -> None:
        path = self.path
        for info in self.zf.infolist():
            if not info.filename.endswith(".npy"):
                raise ProfileFileError(f"{path}: member {info.filename!r} is not a .npy array")
            key = info.filename[:-4]
            if key in self.members:
                raise ProfileFileError(f"{path}: key {key!r} appears twice")
            self.members[key] = info

    def keys(self) -> set[str]:
        return set(self.members)

    def _header(self, f) -> tuple[tuple[int, ...], np.dtype]:
        version = np.lib.format.read_magic(f)
        if version == (1, 0):
            shape, _, dtype = np.lib.format.read_array_header_1_0(f)
        elif version == (2, 0):
            shape, _, dtype = np.lib.format.read_array_header_2_0(f)
        else:
            raise ProfileFileError(f"unsupported .npy version {version}")
        return tuple(int(s) for s in shape), np.dtype(dtype)

    def info(self, key: str) -> tuple[tuple[int, ...], np.dtype]:
        with self.zf.open(self.members[key]) as f:
            return self._header(f)

    def read(self, key: str) -> np.ndarray:
        with self.zf.open(self.members[key]) as f:
            return np.lib.format.read_array(f, allow_pickle=False)

    def close(self) -> None:
        self.zf.close()


class _H5:
    """Datasets of an HDF5 file reached by hard links only; no external or virtual storage."""

    MAX_OBJECTS = 64

    def __init__(self, path: Path) -> None:
        import h5py

        self.path = path
        self.h = h5py.File(path, "r")
        self.ds: dict[str, Any] = {}
        self._seen = 0
        try:
            self._walk(self.h, "", 0)
        except BaseException:
            self.h.close()
            raise

    def _walk(self, group, prefix: str, depth: int) -> None:
        import h5py

        for name in group:
            key = prefix + name
            self._seen += 1
            if self._seen > self.MAX_OBJECTS or depth > 2:
                raise ProfileFileError(f"{self.path}: unexpected HDF5 object {key!r}")
            link = group.get(name, getlink=True)
            if not isinstance(link, h5py.HardLink):
                raise ProfileFileError(
                    f"{self.path}: key {key!r} is an HDF5 {type(link).__name__}; only plain "
                    "datasets are allowed (no soft or external links)"
                )
            obj = group[name]
            if isinstance(obj, h5py.Group):
                self._walk(obj, key + "/", depth + 1)
            elif isinstance(obj, h5py.Dataset):
                if obj.is_virtual:
                    raise ProfileFileError(f"{self.path}: key {key!r} is a virtual dataset")
                if obj.external:
                    raise ProfileFileError(
                        f"{self.path}: key {key!r} uses HDF5 external storage (data in another "
                        "file); refused"
                    )
                self.ds[key] = obj
            else:
                raise ProfileFileError(f"{self.path}: key {key!r} is not a dataset or group")

    def keys(self) -> set[str]:
        return set(self.ds)

    def info(self, key: str) -> tuple[tuple[int, ...], np.dtype]:
        d = self.ds[key]
        return tuple(int(s) for s in d.shape), d.dtype

    def read(self, key: str) -> np.ndarray:
        return np.asarray(self.ds[key][()])

    def close(self) -> None:
        self.h.close()


def _open(path: Path):
    stat_regular_file(path, lambda why: ProfileFileError(f"{path}: {why}"),
                      what="the profile file")
    suffix = path.suffix.lower()
    if suffix not in (".h5", ".hdf5", ".npz"):
        raise ProfileFileError(f"{path}: unknown profile file suffix {path.suffix!r}")
    return _Npz(path) if suffix == ".npz" else _H5(path)


def _expected_shapes(path: Path, c) -> dict[str, tuple[tuple[int, ...], ...]]:
    """Allowed shapes of every key, from the declared mesh sizes and ``n`` (nothing big read)."""
    (nn, three), _ = _declared(path, c, "mesh/nodes", 2)
    (e, two), _ = _declared(path, c, "mesh/edges", 2)
    (nf, three_f), _ = _declared(path, c, "mesh/faces", 2)
    if three != 3 or two != 2 or three_f != 3:
        raise ProfileFileError(
            f"{path}: mesh/nodes, mesh/edges, mesh/faces must be (N, 3), (E, 2), (F, 3); got "
            f"{c.info('mesh/nodes')[0]}, {c.info('mesh/edges')[0]}, {c.info('mesh/faces')[0]}"
        )
    n = _int_scalar(path, c, "n")
    for key, v, top in (("mesh/nodes", nn, MAX_NODES), ("mesh/edges", e, MAX_EDGES),
                        ("mesh/faces", nf, 2 * MAX_NODES), ("n", n, MAX_STATE_DIM)):
        if not (0 <= v <= top):
            raise ProfileFileError(f"{path}: key {key!r} declares size {v}; expected 0..{top}")
    if n < 1:
        raise ProfileFileError(f"{path}: key 'n' is {n}; expected an integer >= 1")
    nnz = n * n * (nn + 2 * e)
    if nnz > MAX_ENTRIES:
        raise ProfileFileError(
            f"{path}: declared sizes N={nn}, E={e}, n={n} need {nnz} matrix entries; "
            f"at most {MAX_ENTRIES} are read"
        )
    s = nn * n
    return {
        "mesh/nodes": ((nn, 3),), "mesh/edges": ((e, 2),), "mesh/faces": ((nf, 3),),
        "Y/indptr": ((s + 1,),), "Y/indices": ((nnz,),), "Y/data": ((nnz,),),
        "prior/data": ((nnz,),), "y": ((s,),),
        "consistency/rc": ((), (e,), (n, n), (e, n, n)), "consistency/F": ((n, n),),
        "estimate/mean": ((nn, n),), "estimate/var": ((nn, n),), "estimate/logdet": ((),),
        "format_version": ((),), "mesh/level": ((),), "n": ((),),
        **{k: ((),) for k in _TEXT},
    }


def _declared(path: Path, c, key: str, ndim: int):
    shape, dtype = c.info(key)
    if len(shape) != ndim:
        raise ProfileFileError(f"{path}: key {key!r} has shape {shape}; expected {ndim} dimensions")
    return shape, dtype


def _int_scalar(path: Path, c, key: str) -> int:
    shape, dtype = c.info(key)
    if shape != () or dtype.kind not in "iu" or dtype.itemsize > 8:
        raise ProfileFileError(
            f"{path}: key {key!r} has dtype {dtype}, shape {shape}; expected an integer scalar"
        )
    return int(c.read(key))


def _check_kind(path: Path, key: str, dtype: np.dtype) -> None:
    if key in _TEXT:
        ok, want = dtype.kind == "S" and dtype.itemsize <= MAX_TEXT_BYTES, "UTF-8 bytes (|S)"
    elif key in _INT_SCALARS or key in _INT_ARRAYS:
        ok = dtype.kind in "iu" and dtype.itemsize <= 8
        want = "an integer scalar" if key in _INT_SCALARS else "an integer dtype"
    else:
        ok, want = dtype.kind == "f" and dtype.itemsize == 8, "float64"
    if not ok:
        raise ProfileFileError(f"{path}: key {key!r} has dtype {dtype}; expected {want}")


def _text(path: Path, key: str, v: np.ndarray) -> str:
    try:
        return bytes(v.item()).decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ProfileFileError(f"{path}: key {key!r} is not UTF-8 text: {exc}") from exc


def _read_checked(path: Path, c) -> dict[str, Any]:
    """Every key read with its kind, declared shape and values checked; the digest verified."""
    keys = c.keys()
    unknown = sorted(keys - _KNOWN)
    if unknown:
        raise ProfileFileError(f"{path}: unknown key {unknown[0]!r} (not a profile file key)")
    for k in ("format", "format_version"):
        if k not in keys:
            raise ProfileFileError(f"{path}: missing key {k!r}: not an {FORMAT} file")
    _check_kind(path, "format", c.info("format")[1])
    fmt = _text(path, "format", c.read("format"))
    if fmt != FORMAT:
        raise ProfileFileError(f"{path}: key 'format' is {fmt!r}, not {FORMAT!r}")
    version = _int_scalar(path, c, "format_version")
    if version not in SUPPORTED_VERSIONS:
        old = " (version 1 files carry no content checksum)" if version == 1 else ""
        raise ProfileFileError(
            f"{path}: format_version {version} is not supported{old}; this build reads "
            f"{list(SUPPORTED_VERSIONS)}"
        )
    missing = [k for k in _REQUIRED if k not in keys]
    if missing:
        raise ProfileFileError(f"{path}: missing key {missing[0]!r} (and {len(missing) - 1} more)")
    est = [k for k in _ESTIMATE if k in keys]
    if est and len(est) != len(_ESTIMATE):
        absent = next(k for k in _ESTIMATE if k not in keys)
        raise ProfileFileError(f"{path}: key {est[0]!r} is present but {absent!r} is missing")
    for k in sorted(keys):
        _check_kind(path, k, c.info(k)[1])
    shapes = _expected_shapes(path, c)
    for k in sorted(keys):
        shape = c.info(k)[0]
        if shape not in shapes[k]:
            want = " or ".join(str(s) for s in shapes[k])
            raise ProfileFileError(f"{path}: key {k!r} has shape {shape}; expected {want}")
    values: dict[str, Any] = {}
    for k in sorted(keys):
        v = c.read(k)
        if k in _TEXT:
            values[k] = _text(path, k, v)
            continue
        if v.dtype.kind == "f":
            bad = ~np.isfinite(v.ravel())
            if bad.any():
                i = int(np.flatnonzero(bad)[0])
                where = "" if v.ndim == 0 else f" at flat index {i}"
                raise ProfileFileError(
                    f"{path}: key {k!r} holds a non-finite value {float(v.ravel()[i])}{where}"
                )
        values[k] = v
    for key, allowed in (("mesh/kind", MESH_KINDS), ("consistency/rc_scaling", RC_SCALINGS),
                         ("consistency/trend", TREND_KINDS)):
        if key in values and values[key] not in allowed:
            raise ProfileFileError(
                f"{path}: key {key!r} is {values[key]!r}; expected one of {list(allowed)}"
            )
    if "estimate/var" in values and (values["estimate/var"] < 0).any():
        v = values["estimate/var"].ravel()
        i = int(np.flatnonzero(v < 0)[0])
        raise ProfileFileError(
            f"{path}: key 'estimate/var' holds a negative variance {float(v[i])} at flat index {i}"
        )
    _check_mesh_kind(path, values)
    digest = content_digest(values)
    if values["digest"] != digest:
        raise ProfileFileError(
            f"{path}: content does not match its digest (stored {values['digest'][:16]!r}..., "
            f"content {digest[:16]}...): the file is corrupt or was altered"
        )
    return values


def _check_mesh_kind(path: Path, a: Mapping[str, Any]) -> None:
    kind, level = a["mesh/kind"], int(a["mesh/level"])
    nn, e, nf = len(a["mesh/nodes"]), len(a["mesh/edges"]), len(a["mesh/faces"])
    if kind == "icosphere":
        if not 0 <= level <= 8 or (nn, e, nf) != (10 * 4**level + 2, 30 * 4**level,
                                                 20 * 4**level):
            raise ProfileFileError(
                f"{path}: an icosphere of level {level} with N={nn}, E={e}, F={nf} is not a "
                "subdivided icosahedron (level 0..8, N = 10 4^l + 2, E = 30 4^l, F = 20 4^l)"
            )
    elif level != -1:
        raise ProfileFileError(
            f"{path}: key 'mesh/level' is {level} for a {kind} mesh; expected -1"
        )
    if kind == "ring" and (nf != 0 or e != nn):
        raise ProfileFileError(
            f"{path}: a ring mesh has no faces and one edge per node; got N={nn}, E={e}, F={nf}"
        )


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
        One line naming the file and the key, for every refusal listed in the module notes:
        not a regular file, corrupt container, links / external / virtual storage, missing or
        unknown keys, wrong dtype kind or shape, non-finite values, unknown version or kind,
        negative variances, digest mismatch, or a mesh / model that does not match the stored
        pattern and prior.
    """
    path = Path(path)
    c = None
    try:
        c = _open(path)
        a = _read_checked(path, c)
    except ProfileFileError:
        raise
    except Exception as exc:  # the container libraries raise many kinds: one line for all
        raise ProfileFileError(
            f"{path}: cannot read profile file (truncated or corrupt?): {_one_line(exc)}"
        ) from exc
    finally:
        if c is not None:
            try:
                c.close()
            except Exception:  # closing a corrupt container may fail too
                pass
    return _build(path, a)


def _build(path: Path, a: Mapping[str, Any]) -> tuple[AngularProfile, Estimate | None]:
    try:
        faces = np.asarray(a["mesh/faces"])
        level = int(a["mesh/level"])
        mesh = Mesh.from_arrays(
            a["mesh/nodes"],
            faces=faces if len(faces) else None,
            edges=a["mesh/edges"],
            kind=a["mesh/kind"],
            level=None if level < 0 else level,
        )
        metadata = json.loads(a["metadata"])
        if not isinstance(metadata, dict):
            raise ProfileFileError(f"{path}: key 'metadata' is not a JSON object")
        profile = AngularProfile(
            mesh,
            n=int(a["n"]),
            rc=np.asarray(a["consistency/rc"]),
            F=a.get("consistency/F"),
            rc_scaling=a["consistency/rc_scaling"],
            metadata=metadata,
            trend=a.get("consistency/trend", "none"),
        )
    except ProfileFileError:
        raise
    except (FusionError, ValueError, TypeError, RecursionError) as exc:
        raise ProfileFileError(f"{path}: invalid mesh or model: {_one_line(exc)}") from exc
    for key, ref in (("Y/indptr", profile.indptr), ("Y/indices", profile.indices)):
        if not np.array_equal(np.asarray(a[key]), ref):
            raise ProfileFileError(f"{path}: key {key!r} does not match the mesh's pattern")
    if not np.allclose(a["prior/data"], profile.prior_data, rtol=1e-12, atol=1e-12):
        raise ProfileFileError(f"{path}: key 'prior/data' disagrees with consistency/rc and F")
    profile.data[:] = a["Y/data"]
    profile.y[:] = a["y"]
    profile.mark_modified()  # the file's information: its observation statistics are unknown
    estimate = None
    if "estimate/mean" in a:
        estimate = Estimate(
            mean=np.asarray(a["estimate/mean"], dtype=np.float64),
            var=np.asarray(a["estimate/var"], dtype=np.float64),
            logdet=float(a["estimate/logdet"]),
        )
    return profile, estimate
