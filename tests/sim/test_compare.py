"""``angprof compare`` and :mod:`sim.regression.compare` against hand-computed numbers."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from fusion import AngularProfile, icosphere, ring
from fusion.io import save_profile
from fusion.profile import Estimate
from sim.cli import main
from sim.regression.compare import Tolerance, compare_paths, compare_profiles, compare_runs
from sim.regression.errors import CompareError

REF_MEAN = [1.0, 2.0, 3.0, 4.0]
REF_VAR = [0.04, 0.04, 0.09, 0.16]
NEW_MEAN = [1.0, 2.1, 3.0, 4.5]
NEW_VAR = [0.04, 0.05, 0.09, 0.09]
# by hand: z = |dm| / sqrt(var_new + var_ref)
Z = [0.0, 0.1 / 0.3, 0.0, 0.5 / 0.5]
INFO = [1.0, 0.04 / 0.05, 1.0, 0.16 / 0.09]
LOGDET_NEW, LOGDET_REF = 10.0, 9.6


def _file(path, mean, var, logdet, mesh=None):
    p = AngularProfile(mesh or ring(4), n=1, rc=1.0, metadata={"object": "o"})
    est = None if mean is None else Estimate(mean=np.array(mean, float)[:, None],
                                             var=np.array(var, float)[:, None], logdet=logdet)
    return save_profile(path, p, est)


@pytest.fixture
def pair(tmp_path):
    new = _file(tmp_path / "new.npz", NEW_MEAN, NEW_VAR, LOGDET_NEW)
    ref = _file(tmp_path / "ref.h5", REF_MEAN, REF_VAR, LOGDET_REF)
    return new, ref


def test_figures_match_hand_computation(pair):
    c = compare_profiles(*pair)
    np.testing.assert_allclose(c.z[:, 0], Z, rtol=1e-12)
    np.testing.assert_allclose(c.info_ratio[:, 0], INFO, rtol=1e-12)
    assert c.logdet_diff == pytest.approx(0.4)
    assert c.info_change == pytest.approx(math.exp(0.1) - 1)
    assert c.max_z == pytest.approx(1.0)
    assert c.max_info_dev == pytest.approx(0.16 / 0.09 - 1)
    worst = c.worst(2)
    assert [w.node for w in worst] == [3, 1]
    w = worst[0]
    assert (w.azimuth_deg, w.elevation_deg) == pytest.approx((270.0, 0.0))
    assert (w.new, w.ref, w.sigma_new, w.sigma_ref) == pytest.approx((4.5, 4.0, 0.3, 0.4))


def test_tolerance_edges(pair):
    # every figure within: z 1.0 <= 1, info 0.778 <= 0.8, geometric-mean 0.105 <= 0.8
    assert compare_profiles(*pair, Tolerance(sigma=1.0, rtol=0.8)).passed
    c = compare_profiles(*pair, Tolerance(sigma=0.99, rtol=0.8))
    assert not c.passed and c.failures == ["mean differs by 1 sigma > 0.99"]
    c = compare_profiles(*pair, Tolerance(sigma=1.0, rtol=0.5))
    assert len(c.failures) == 1 and "information ratio" in c.failures[0]
    # only the log det: equal marginals, different log det
    a = _file(pair[0].parent / "a.npz", REF_MEAN, REF_VAR, 10.0)
    b = _file(pair[0].parent / "b.npz", REF_MEAN, REF_VAR, 9.6)
    c = compare_profiles(a, b, Tolerance(sigma=0.0, rtol=0.1))
    assert len(c.failures) == 1 and "log det" in c.failures[0]
    assert compare_profiles(a, b, Tolerance(sigma=0.0, rtol=0.106)).passed


def test_estimate_recovered_when_not_stored(tmp_path):
    """Without a stored estimate the information form is solved: equal to a dense solve."""
    rng = np.random.default_rng(3)
    p = AngularProfile(icosphere(1), n=1, rc=0.5)
    d = rng.normal(size=(40, 3))
    d[:, 2] = np.abs(d[:, 2])
    p.observe(d / np.linalg.norm(d, axis=1, keepdims=True), z=rng.uniform(1, 2, 40), R=0.01)
    Y = p.Y.toarray()
    cov = np.linalg.inv(Y)
    dense = Estimate(mean=np.linalg.solve(Y, p.y)[:, None], var=np.diag(cov)[:, None],
                     logdet=float(np.linalg.slogdet(Y)[1]))
    bare = save_profile(tmp_path / "bare.npz", p)
    c = compare_profiles(bare, (p, dense), Tolerance(sigma=1e-9, rtol=1e-9))
    assert c.passed, c.report()
    assert c.max_z < 1e-9


def test_different_mesh_or_dimension_refused(tmp_path, capsys):
    a = _file(tmp_path / "a.npz", REF_MEAN, REF_VAR, 1.0)
    b = _file(tmp_path / "b.npz", [1.0] * 5, [1.0] * 5, 1.0, mesh=ring(5))
    with pytest.raises(CompareError, match="different meshes.*4 nodes.*5 nodes"):
        compare_profiles(a, b)
    assert main(["compare", str(a), str(b)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("angprof compare: error:") and "different meshes" in err
    p2 = AngularProfile(ring(4), n=2, rc=1.0)
    c = save_profile(tmp_path / "c.npz", p2, Estimate(np.ones((4, 2)), np.ones((4, 2)), 0.0))
    with pytest.raises(CompareError, match="state dimensions: n = 1 vs n = 2"):
        compare_profiles(a, c)
    with pytest.raises(CompareError, match="file .* with directory"):
        compare_paths(a, tmp_path)
    assert main(["compare", str(tmp_path / "missing.npz"), str(a)]) == 2


def test_cli_exit_codes_and_report(pair, capsys):
    new, ref = pair
    assert main(["compare", str(new), str(ref)]) == 1
    out = capsys.readouterr().out
    assert "DIFFERENT" in out and "270.0" in out  # the worst node's azimuth
    assert main(["compare", str(new), str(ref), "--sigma", "1", "--rtol", "0.8"]) == 0
    capsys.readouterr()
    assert main(["compare", str(new), str(ref), "--json", "--worst", "1"]) == 1
    d = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert d["passed"] is False and d["max_z"] == pytest.approx(1.0)
    assert d["logdet_diff"] == pytest.approx(0.4) and len(d["worst"]) == 1
    assert main(["compare", str(new), str(ref), "--sigma", "nan"]) == 2
    assert "--sigma" in capsys.readouterr().err


def test_run_directories_object_by_object(tmp_path, capsys):
    for run, mean in (("new", NEW_MEAN), ("ref", REF_MEAN)):
        prof = tmp_path / run / "profiles"
        _file(prof / "cyl_fused.h5", mean, REF_VAR, 1.0)
        _file(prof / "sq_fused.h5", REF_MEAN, REF_VAR, 1.0)
    _file(tmp_path / "ref" / "profiles" / "cyl_ugv1.h5", REF_MEAN, REF_VAR, 1.0)
    r = compare_runs(tmp_path / "new", tmp_path / "ref", Tolerance(sigma=0.5))
    assert set(r.profiles) == {"cyl_fused", "sq_fused"}
    assert r.profiles["sq_fused"].passed and not r.profiles["cyl_fused"].passed
    assert r.only_ref == ("cyl_ugv1",) and not r.only_new
    assert len(r.failures) == 2
    assert main(["compare", str(tmp_path / "new"), str(tmp_path / "new")]) == 0
    assert main(["compare", str(tmp_path / "new"), str(tmp_path / "ref"), "--json"]) == 1
    d = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert d["only_ref"] == ["cyl_ugv1"] and d["profiles"]["sq_fused"]["passed"]
    (tmp_path / "empty").mkdir()
    with pytest.raises(CompareError, match="no profile files"):
        compare_runs(tmp_path / "empty", tmp_path / "ref")
