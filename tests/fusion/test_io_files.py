"""Profile files that must not load wrong: each refusal of issue 15 (section 2), and a fuzz run."""

import os
from pathlib import Path

import h5py
import numpy as np
import pytest

from fusion import AngularProfile, ProfileFileError, ring
from fusion.io import _stored, _values, content_digest, load_profile, save_profile


def _profile():
    rng = np.random.default_rng(4)
    p = AngularProfile(ring(12), n=2, rc=0.3, F=[[0.9, 0.1], [0.0, 0.8]],
                       metadata={"object": "cyl1", "observable": "area_m2"})
    d = rng.normal(size=(20, 3))
    p.observe(d / np.linalg.norm(d, axis=1, keepdims=True), rng.normal(size=(20, 2)), 0.5)
    return p, p.estimate()


P, EST = _profile()


def _write(path: Path, values: dict, *, redigest: bool = False) -> Path:
    """A file holding ``values`` as given (digest recomputed only when asked: a forger)."""
    values = dict(values)
    if redigest:
        values["digest"] = content_digest({k: v for k, v in values.items() if k != "digest"})
    arrays = {k: _stored(v) if isinstance(v, str) else np.asarray(v) for k, v in values.items()}
    if path.suffix == ".npz":
        with open(path, "wb") as fh:
            np.savez_compressed(fh, **arrays)
    else:
        with h5py.File(path, "w") as h:
            for k, v in arrays.items():
                h.create_dataset(k, data=v)
    return path


def _same(q, e) -> bool:
    return (
        q.mesh.fingerprint == P.mesh.fingerprint and q.n == P.n
        and np.array_equal(q.data, P.data) and np.array_equal(q.y, P.y)
        and np.array_equal(q.prior_data, P.prior_data) and q.metadata == P.metadata
        and np.array_equal(np.asarray(q.model.F), np.asarray(P.model.F))
        and np.array_equal(np.asarray(q.model.rc), np.asarray(P.model.rc))
        and q.model.rc_scaling == P.model.rc_scaling
        and e is not None and np.array_equal(e.mean, EST.mean)
        and np.array_equal(e.var, EST.var) and e.logdet == EST.logdet
    )


@pytest.mark.parametrize("suffix", [".h5", ".npz"])
@pytest.mark.parametrize(
    ("key", "value", "redigest", "msg"),
    [
        ("Y/data", lambda v: v.astype(complex) + 1j * np.nan, False,
         r"'Y/data' has dtype complex128; expected float64"),
        ("y", lambda v: v.astype(complex), False, r"'y' has dtype complex128"),
        ("estimate/mean", lambda v: v.astype(complex), False, "'estimate/mean' has dtype complex"),
        ("estimate/logdet", lambda v: np.nan, False,
         r"'estimate/logdet' holds a non-finite value nan$"),
        ("format_version", lambda v: 1.9, False,
         "'format_version' has dtype float64, shape \\(\\); expected an integer scalar"),
        ("format_version", lambda v: "two", False,
         r"'format_version' has dtype \|S3.*expected an integer scalar"),
        ("format_version", lambda v: 1, False, r"format_version 1 is not supported \(version 1 "),
        ("format_version", lambda v: 3, False, "format_version 3 is not supported"),
        ("n", lambda v: 1.5, False, "'n' has dtype float64.*expected an integer scalar"),
        ("n", lambda v: 10**6, False, "'n' declares size 1000000"),
        ("n", lambda v: 0, False, "'n' is 0; expected an integer >= 1"),
        ("mesh/kind", lambda v: "cube", False, r"'mesh/kind' is 'cube'; expected one of"),
        ("mesh/kind", lambda v: "icosphere", True, "is not a subdivided icosahedron"),
        ("consistency/rc_scaling", lambda v: "log", False, "'consistency/rc_scaling' is 'log'"),
        ("estimate/var", lambda v: -v, False, "negative variance"),
        ("mesh/edges", lambda v: v.astype(np.float64), False, "'mesh/edges' has dtype float64"),
        ("Y/indices", lambda v: v[:-1], False,
         r"'Y/indices' has shape \(143,\); expected \(144,\)"),
        ("y", lambda v: v[:, None], False, r"'y' has shape \(24, 1\)"),
        ("Y/indices", lambda v: np.roll(v, 1), True, "'Y/indices' does not match the mesh"),
        ("prior/data", lambda v: v * 2, True, "'prior/data' disagrees"),
        ("metadata", lambda v: "[1, 2]", True, "'metadata' is not a JSON object"),
        ("metadata", lambda v: "{", True, "invalid mesh or model: JSONDecodeError"),
        ("y", lambda v: v + 1e-9, False, "content does not match its digest"),
        ("digest", lambda v: "0" * 64, False, "content does not match its digest"),
        ("extra/key", lambda v: 1.0, False, "unknown key 'extra/key'"),
        ("estimate/var", None, False, "'estimate/mean' is present but 'estimate/var' is missing"),
        ("digest", None, False, "missing key 'digest'"),
        ("format", lambda v: "other", False, "key 'format' is 'other'"),
    ],
)
def test_each_bad_key_is_refused_with_the_key(tmp_path, suffix, key, value, redigest, msg):
    values = _values(P, EST)
    if value is None:
        del values[key]
    else:
        values[key] = value(values.get(key))
    path = _write(tmp_path / f"bad{suffix}", values, redigest=redigest)
    with pytest.raises(ProfileFileError, match=msg) as info:
        load_profile(path)
    assert str(path) in str(info.value) and "\n" not in str(info.value)


def test_forged_but_valid_file_loads(tmp_path):
    # the digest is a checksum against corruption, not a signature: a consistent file loads
    values = _values(P, EST)
    path = _write(tmp_path / "ok.h5", values)
    assert _same(*load_profile(path))


def test_hdf5_links_external_and_virtual_storage_are_refused(tmp_path):
    values = _values(P, EST)
    other = tmp_path / "other.bin"
    np.asarray(values["y"], dtype="<f8").tofile(other)

    def variant(name, make):
        path = _write(tmp_path / f"{name}.h5", {k: v for k, v in values.items() if k != "y"})
        with h5py.File(path, "r+") as h:
            make(h)
        return path

    cases = {
        "external storage": variant("ext", lambda h: h.create_dataset(
            "y", shape=(24,), dtype="<f8", external=[(str(other), 0, 24 * 8)])),
        "ExternalLink": variant("elink", lambda h: h.__setitem__(
            "y", h5py.ExternalLink(str(tmp_path / "ok.h5"), "/y"))),
        "SoftLink": variant("slink", lambda h: h.__setitem__("y", h5py.SoftLink("/prior/data"))),
    }
    src = _write(tmp_path / "src.h5", {"y": values["y"]})
    layout = h5py.VirtualLayout(shape=(24,), dtype="<f8")
    layout[:] = h5py.VirtualSource(str(src), "y", shape=(24,))
    cases["virtual dataset"] = variant("virt", lambda h: h.create_virtual_dataset("y", layout))
    _write(tmp_path / "ok.h5", values)
    for what, path in cases.items():
        with pytest.raises(ProfileFileError, match=what):
            load_profile(path)


def test_huge_declared_shapes_are_refused_before_reading(tmp_path):
    values = _values(P, EST)
    path = _write(tmp_path / "huge.h5", {k: v for k, v in values.items() if k != "Y/data"})
    with h5py.File(path, "r+") as h:  # 8e12 bytes declared, a few bytes on disk
        h.create_dataset("Y/data", shape=(10**12,), dtype="<f8", chunks=(1 << 16,),
                         compression="gzip")
    with pytest.raises(ProfileFileError, match=r"'Y/data' has shape \(1000000000000,\)"):
        load_profile(path)
    path = _write(tmp_path / "nodes.h5", {k: v for k, v in values.items() if k != "mesh/nodes"})
    with h5py.File(path, "r+") as h:
        h.create_dataset("mesh/nodes", shape=(10**9, 3), dtype="<f8", chunks=(1 << 14, 3),
                         compression="gzip")
    with pytest.raises(ProfileFileError, match="'mesh/nodes' declares size 1000000000"):
        load_profile(path)


def test_corrupt_containers_and_special_files_give_one_line(tmp_path):
    good = save_profile(tmp_path / "good.npz", P, EST)
    raw = bytearray(good.read_bytes())
    raw[len(raw) // 3: len(raw) // 3 + 64] = bytes(64)  # inside deflate data
    bad = tmp_path / "deflate.npz"
    bad.write_bytes(bytes(raw))
    with pytest.raises(ProfileFileError, match="deflate.npz: cannot read profile file"):
        load_profile(bad)
    h5 = save_profile(tmp_path / "good.h5", P, EST)
    junk = tmp_path / "junk.h5"
    junk.write_bytes(h5.read_bytes()[:512] + bytes(4096))
    with pytest.raises(ProfileFileError, match="junk.h5"):
        load_profile(junk)
    fifo = tmp_path / "pipe.h5"
    os.mkfifo(fifo)
    with pytest.raises(ProfileFileError,
                       match="pipe.h5: cannot read the profile file: a FIFO, not a regular file"):
        load_profile(fifo)  # would block forever if opened
    with pytest.raises(ProfileFileError, match="not a regular file"):
        load_profile(tmp_path)


def test_hdf5_datasets_carry_fletcher32(tmp_path):
    path = save_profile(tmp_path / "p.h5", P, EST)
    with h5py.File(path, "r") as h:
        arrays = [k for k in ("Y/data", "y", "mesh/nodes", "prior/data", "estimate/var")]
        assert all(h[k].fletcher32 for k in arrays)
        assert isinstance(h["digest"][()], bytes) and len(h["digest"][()]) == 64


# --------------------------------------------------------------------------------- fuzz
def _mutate_bytes(raw: bytes, rng: np.random.Generator) -> bytes:
    b = bytearray(raw)
    op = rng.integers(0, 10)
    if op < 6:  # bit flips
        for _ in range(int(rng.integers(1, 5))):
            pos = int(rng.integers(0, len(b)))
            b[pos] ^= 1 << int(rng.integers(0, 8))
        return bytes(b)
    if op < 8:  # truncation
        return bytes(b[: int(rng.integers(0, len(b)))])
    start = int(rng.integers(0, len(b)))  # overwrite a run with zeros or noise
    run = rng.integers(0, 256, size=int(rng.integers(1, 64)), dtype=np.uint8).tobytes()
    if op == 8:
        run = bytes(len(run))
    b[start: start + len(run)] = run[: len(b) - start]
    return bytes(b)


def _mutate_keys(values: dict, rng: np.random.Generator) -> dict:
    out = dict(values)
    keys = sorted(out)
    k = keys[int(rng.integers(0, len(keys)))]
    op = int(rng.integers(0, 8))
    v = out[k]
    a = np.asarray(v)
    if op == 0:
        del out[k]
    elif op == 1 and a.dtype.kind in "iuf" and a.size:
        a = a.astype(np.float64).copy()
        a.flat[int(rng.integers(0, a.size))] = [np.nan, np.inf, -1.0, 1e300][int(rng.integers(4))]
        out[k] = a
    elif op == 2:
        out[k] = a.astype(complex) if a.dtype.kind in "iuf" else 1.5
    elif op == 3 and a.ndim:
        out[k] = a[:-1] if len(a) else np.zeros((1, *a.shape[1:]))
    elif op == 4 and a.dtype.kind in "iuf":
        out[k] = a.astype(np.float32) if a.dtype.kind == "f" else a.astype(np.float64)
    elif op == 5:
        out[k + "x"] = out.pop(k)
    elif op == 6 and a.dtype.kind in "iu" and a.size:
        a = a.copy()
        a.flat[int(rng.integers(0, a.size))] += int(rng.integers(1, 10**6))
        out[k] = a
    else:
        out[k] = "garbage" if not isinstance(v, str) else v + "!"
    return out


def test_fuzz_corrupted_profile_files_never_load_wrong(tmp_path):
    rng = np.random.default_rng(2006)
    values = _values(P, EST)
    counts = {"cases": 0, "refused": 0, "same": 0, "altered": 0, "traceback": 0}
    tracebacks: list[str] = []
    for suffix, n_bytes, n_keys in ((".h5", 550, 200), (".npz", 550, 200)):
        base = save_profile(tmp_path / f"base{suffix}", P, EST)
        raw = base.read_bytes()
        target = tmp_path / f"case{suffix}"
        for case in range(n_bytes + n_keys):
            if case < n_bytes:
                target.write_bytes(_mutate_bytes(raw, rng))
            else:
                _write(target, _mutate_keys(values, rng))
            counts["cases"] += 1
            try:
                q, e = load_profile(target)
            except ProfileFileError as exc:
                counts["refused"] += 1
                assert "\n" not in str(exc)
                continue
            except Exception as exc:  # what the fuzz counts
                counts["traceback"] += 1
                tracebacks.append(f"{suffix} case {case}: {type(exc).__name__}: {exc}")
                continue
            counts["same" if _same(q, e) else "altered"] += 1
    print(counts)
    assert counts["cases"] >= 1500
    assert counts["traceback"] == 0, tracebacks[:5]
    assert counts["altered"] == 0, counts
    assert counts["refused"] > counts["cases"] // 2  # the fuzz does reach the checks


@pytest.mark.slow  # two fresh interpreters importing numpy, scipy and numba
def test_a_full_disk_is_one_error_and_leaves_no_temporary_file(tmp_path):
    import resource
    import subprocess
    import sys

    script = (
        "import sys\n"
        "from fusion import AngularProfile, ProfileFileError, icosphere\n"
        "from fusion.io import save_profile\n"
        "try:\n"
        "    save_profile(sys.argv[1], AngularProfile(icosphere(4)))\n"
        "except ProfileFileError as e:\n"
        "    print(e); sys.exit(2)\n"
    )

    def limit():  # 64 kB of file size, as `ulimit -f 64`
        resource.setrlimit(resource.RLIMIT_FSIZE, (64 * 1024, 64 * 1024))

    for name in ("p.h5", "p.npz"):
        out = subprocess.run(
            [sys.executable, "-c", script, str(tmp_path / name)], preexec_fn=limit,
            capture_output=True, text=True, timeout=120, cwd=Path(__file__).parents[2],
        )
        assert out.returncode == 2, out.stderr
        assert f"{name}: cannot write profile file: File too large" in out.stdout
        assert "Traceback" not in out.stderr
    assert list(tmp_path.iterdir()) == []


def test_profile_files_follow_the_umask(tmp_path):
    old = os.umask(0o027)
    try:
        path = save_profile(tmp_path / "p.npz", P, EST)
    finally:
        os.umask(old)
    assert (path.stat().st_mode & 0o777) == 0o640
    assert [p.name for p in tmp_path.iterdir()] == ["p.npz"]
