"""Profile files (round trip, bad files) and the pictures / ``angprof profile show``."""

import h5py
import numpy as np
import pytest

from fusion import AngularProfile, ProfileFileError, icosphere, ring
from fusion.io import FORMAT_VERSION, load_profile, save_profile
from sim.cli import main


def _profile(mesh, n=1, seed=0, m=60):
    rng = np.random.default_rng(seed)
    p = AngularProfile(mesh, n=n, rc=0.2, metadata={"object": "cyl1", "observable": "area_m2"})
    d = rng.normal(size=(m, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    p.observe(d, rng.normal(size=(m, n)) if n > 1 else rng.normal(size=m), 0.5)
    return p


@pytest.mark.parametrize("suffix", [".h5", ".npz"])
@pytest.mark.parametrize("mesh_n", [(icosphere(2), 1), (ring(24), 2)])
def test_round_trip_is_exact(tmp_path, suffix, mesh_n):
    mesh, n = mesh_n
    p = _profile(mesh, n)
    est = p.estimate()
    path = save_profile(tmp_path / f"p{suffix}", p, est)
    q, est2 = load_profile(path)
    assert q.mesh.fingerprint == p.mesh.fingerprint and q.n == p.n
    np.testing.assert_array_equal(q.data, p.data)
    np.testing.assert_array_equal(q.y, p.y)
    np.testing.assert_array_equal(q.prior_data, p.prior_data)
    assert q.metadata == p.metadata
    np.testing.assert_array_equal(est2.mean, est.mean)
    np.testing.assert_array_equal(est2.var, est.var)
    assert est2.logdet == est.logdet


def test_hdf5_file_is_readable_with_h5py_alone(tmp_path):
    p = _profile(icosphere(1))
    path = save_profile(tmp_path / "p.h5", p)
    with h5py.File(path, "r") as h:
        assert h["format"][()].decode() == "angprof-profile"
        assert int(h["format_version"][()]) == FORMAT_VERSION
        import scipy.sparse as sp

        y = sp.csc_matrix((h["Y/data"][()], h["Y/indices"][()], h["Y/indptr"][()]))
        np.testing.assert_array_equal(y.toarray(), p.Y.toarray())
        np.testing.assert_array_equal(h["mesh/nodes"][()], p.mesh.nodes)


def test_bad_files_give_clear_errors(tmp_path):
    p = _profile(icosphere(1))
    good = save_profile(tmp_path / "good.npz", p)
    raw = good.read_bytes()
    trunc = tmp_path / "trunc.npz"
    trunc.write_bytes(raw[: len(raw) // 2])
    with pytest.raises(ProfileFileError, match="trunc.npz: cannot read"):
        load_profile(trunc)
    h5 = save_profile(tmp_path / "good.h5", p)
    cut = tmp_path / "cut.h5"
    cut.write_bytes(h5.read_bytes()[:1000])
    with pytest.raises(ProfileFileError, match="cut.h5"):
        load_profile(cut)
    with pytest.raises(ProfileFileError, match=r"cannot read the profile file \(No such file"):
        load_profile(tmp_path / "absent.h5")
    with pytest.raises(ProfileFileError, match="suffix"):
        save_profile(tmp_path / "p.txt", p)
    # wrong version
    v2 = tmp_path / "v2.h5"
    v2.write_bytes(h5.read_bytes())
    with h5py.File(v2, "r+") as h:
        del h["format_version"]
        h["format_version"] = 99
    with pytest.raises(ProfileFileError, match="format_version 99 is not supported"):
        load_profile(v2)
    # corrupt values / keys
    nan = tmp_path / "nan.h5"
    nan.write_bytes(h5.read_bytes())
    with h5py.File(nan, "r+") as h:
        h["y"][3] = np.nan
    with pytest.raises(ProfileFileError, match="'y' holds a non-finite value nan at flat index 3"):
        load_profile(nan)
    miss = tmp_path / "miss.h5"
    miss.write_bytes(h5.read_bytes())
    with h5py.File(miss, "r+") as h:
        del h["prior/data"]
    with pytest.raises(ProfileFileError, match="missing key 'prior/data'"):
        load_profile(miss)
    pat = tmp_path / "pat.h5"
    pat.write_bytes(h5.read_bytes())
    with h5py.File(pat, "r+") as h:
        h["Y/indices"][0] = 5
    with pytest.raises(ProfileFileError, match="does not match its digest"):
        load_profile(pat)


def test_unobservable_profile_saved_without_estimate(tmp_path):
    p = AngularProfile(ring(8))
    q, est = load_profile(save_profile(tmp_path / "prior.npz", p))
    assert est is None
    np.testing.assert_array_equal(q.data, p.data)


def test_profile_show_writes_pngs(tmp_path, capsys):
    ring_file = save_profile(tmp_path / "ring.h5", _profile(ring(36)))
    sph_file = save_profile(tmp_path / "sph.npz", _profile(icosphere(2)))
    assert main(["profile", "show", str(ring_file), "--out", str(tmp_path / "png")]) == 0
    assert main(["profile", "show", str(sph_file), "--out", str(tmp_path / "png")]) == 0
    out = capsys.readouterr().out.split()
    assert len(out) == 2
    for f in out:
        data = open(f, "rb").read()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 10_000


def test_profile_show_bad_input_is_one_line_error(tmp_path, capsys):
    bad = tmp_path / "bad.h5"
    bad.write_bytes(b"not a profile")
    assert main(["profile", "show", str(bad)]) == 2
    err = capsys.readouterr().err
    assert "bad.h5" in err and "Traceback" not in err
    prior = save_profile(tmp_path / "prior.h5", AngularProfile(ring(8)))
    assert main(["profile", "show", str(prior)]) == 2
    assert "not" in capsys.readouterr().err.lower()


def test_sphere_maps_keep_the_truths_colour_scale_when_a_row_extrapolates(tmp_path, monkeypatch):
    """A contribution far off the truth (a ground vehicle's own profile away from the horizon)
    saturates; the mean maps keep the truth's range (+-10 %) so the others stay readable."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from fusion.plots import plot_sphere_maps

    mesh = icosphere(2)
    truth = lambda d: 2.0 + np.asarray(d)[:, 2]  # noqa: E731  (values 1 .. 3)
    good = AngularProfile(mesh, rc=0.1)
    good.observe(mesh.nodes, truth(mesh.nodes), 0.01)
    wild = AngularProfile(mesh, rc=0.1)
    wild.observe(mesh.nodes, 800.0 * mesh.nodes[:, 2], 0.01)
    lims = []
    orig = plt.Axes.imshow

    def spy(self, img, *a, **kw):
        lims.append((kw.get("vmin"), kw.get("vmax")))
        return orig(self, img, *a, **kw)

    monkeypatch.setattr(plt.Axes, "imshow", spy)
    out = plot_sphere_maps({"fused": (good, good.estimate()), "ugv": (wild, wild.estimate())},
                           tmp_path / "m.png", truth=truth)
    assert out.stat().st_size > 10_000
    means = [(lo, hi) for lo, hi in lims if lo is not None and hi is not None]
    assert len(means) == 4  # mean and truth of each row; sigma and information scale freely
    for lo, hi in means:  # the truth's 1 .. 3 with 10 %, not the wild row's -800 .. 800
        assert lo == pytest.approx(0.7, abs=0.02) and hi == pytest.approx(3.3, abs=0.02)
