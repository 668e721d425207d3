"""Golden profiles of a quick scenario, ``angprof golden`` and the ``profile_regression`` plugin.

The golden references in ``tests/sim/golden/quick_short/`` were written by
``angprof golden update tests/sim/golden/quick_short.toml --dir tests/sim/golden``. Deliberate
changes of the estimator must fail the comparison: doubling Rc, dropping one vehicle's
observations, a 1 % bias in the area.
"""

from __future__ import annotations

import csv
import shutil
import textwrap
from pathlib import Path

import numpy as np
import pytest

from fusion import AngularProfile
from fusion.io import load_profile
from sim.batch.keys import package_version, scenario_hash
from sim.batch.resolve import apply_overrides, load_base, scenario_toml
from sim.batch.runone import run_scenario_file
from sim.cli import main
from sim.regression.compare import Tolerance, compare_profiles, compare_runs
from sim.regression.golden import read_info

pytest_plugins = ["pytester"]

HERE = Path(__file__).resolve().parent
SCENARIO = HERE / "golden" / "quick_short.toml"
GOLDEN = HERE / "golden" / "quick_short"


@pytest.fixture(scope="module")
def golden_run(tmp_path_factory) -> Path:
    """One fresh run of the golden scenario."""
    out = tmp_path_factory.mktemp("golden") / "run"
    summary = run_scenario_file(SCENARIO, out)
    assert summary["complete"]
    return out


def _observations(run: Path, obj: str) -> dict[str, np.ndarray]:
    with (run / "observations.csv").open() as fh:
        rows = [r for r in csv.DictReader(fh) if r["object"] == obj and r["fused"] == "1"]
    return {
        "vehicle": np.array([r["vehicle"] for r in rows]),
        "d": np.array([[float(r[k]) for k in ("dir_x", "dir_y", "dir_z")] for r in rows]),
        "z": np.array([float(r["area_m2"]) for r in rows]),
        "R": np.array([float(r["variance_m4"]) for r in rows]),
    }


def _refuse(obs, mesh, rc: float, *, scale: float = 1.0, drop: str | None = None):
    """Fuse recorded observations again with the estimator's public API."""
    keep = obs["vehicle"] != drop
    p = AngularProfile(mesh, n=1, rc=rc)
    p.observe(obs["d"][keep], z=scale * obs["z"][keep], R=obs["R"][keep], method="barycentric")
    return p, p.estimate()


@pytest.mark.slow
def test_golden_profiles_reproduced(golden_run):
    scenario = load_base(SCENARIO)
    for f in GOLDEN.glob("*.npz"):
        info = read_info(f)
        assert info.scenario == "quick_short"
        assert info.scenario_hash == scenario_hash(scenario)
        assert info.package_version == package_version()
    result = compare_runs(golden_run, GOLDEN)
    assert result.passed, result.report()
    assert set(result.profiles) == {"cylinder_1_fused", "cylinder_1_uav1", "cylinder_1_ugv1",
                                    "square_1_fused", "square_1_uav1"}


@pytest.mark.slow
def test_deliberate_estimator_changes_fail(golden_run):
    """Re-fusing the run's observations reproduces the golden; each deliberate change fails."""
    scenario = load_base(SCENARIO)
    ref_profile, _ = load_profile(GOLDEN / "cylinder_1_fused.npz")
    obs = _observations(golden_run, "cylinder_1")
    assert set(obs["vehicle"]) == {"uav1", "ugv1"}
    rc = scenario.fusion.rc
    ref = GOLDEN / "cylinder_1_fused.npz"
    tol = Tolerance()

    same = compare_profiles(_refuse(obs, ref_profile.mesh, rc), ref, tol)
    assert same.passed, same.report()

    doubled = compare_profiles(_refuse(obs, ref_profile.mesh, 2 * rc), ref, tol)
    assert not doubled.passed
    assert doubled.max_info_dev > 10 * tol.rtol

    dropped = compare_profiles(_refuse(obs, ref_profile.mesh, rc, drop="ugv1"), ref, tol)
    assert not dropped.passed
    assert dropped.info_ratio.min() < 0.5  # the ground views lost their information

    biased = compare_profiles(_refuse(obs, ref_profile.mesh, rc, scale=1.01), ref, tol)
    assert not biased.passed
    assert biased.max_z > tol.sigma
    # a bias moves the means only: the information is the same
    np.testing.assert_allclose(biased.info_ratio, 1.0, rtol=1e-9)


@pytest.mark.slow
def test_scenario_changes_fail_the_golden(tmp_path):
    """Doubling fusion.rc, or cutting the DDF link (loss 1: the fused profile of the first
    vehicle lacks the UGV's observations), through the scenario's own parameters."""
    base = load_base(SCENARIO)
    results = {}
    for name, overrides in (("rc", {"fusion.rc": 2 * base.fusion.rc}),
                            ("cut", {"network.loss": 1.0})):
        path = tmp_path / f"{name}.toml"
        path.write_text(scenario_toml(apply_overrides(base, overrides)))
        run_scenario_file(path, tmp_path / name)
        results[name] = compare_runs(tmp_path / name, GOLDEN)
    rc = results["rc"]
    assert not any(c.passed for c in rc.profiles.values()), rc.report()
    cut = results["cut"]
    assert not cut.profiles["cylinder_1_fused"].passed
    # each vehicle's own contribution, and the square only the UAV sees, are unchanged
    for stem in ("cylinder_1_uav1", "cylinder_1_ugv1", "square_1_fused", "square_1_uav1"):
        assert cut.profiles[stem].passed, cut.profiles[stem].report()


@pytest.mark.slow
def test_cli_golden_update_and_check(tmp_path, capsys):
    scenario = tmp_path / "quick_short.toml"
    shutil.copyfile(SCENARIO, scenario)
    assert main(["golden", "check", str(scenario), "--dir", str(tmp_path / "g")]) == 2
    assert "no golden profiles" in capsys.readouterr().err
    assert main(["golden", "update", str(scenario), "--dir", str(tmp_path / "g")]) == 0
    written = sorted(p.name for p in (tmp_path / "g" / "quick_short").iterdir())
    assert written == sorted(p.name for p in GOLDEN.glob("*.npz"))
    # the fresh references equal the committed ones
    assert compare_runs(tmp_path / "g" / "quick_short", GOLDEN).passed
    capsys.readouterr()
    assert main(["golden", "check", str(SCENARIO), "--dir", str(HERE / "golden")]) == 0
    assert "ok:" in capsys.readouterr().out
    # a golden made from other scenario values is refused before running
    scenario.write_text(scenario.read_text().replace("seed = 1", "seed = 2"))
    assert main(["golden", "check", str(scenario), "--dir", str(tmp_path / "g")]) == 2
    assert "other values of scenario" in capsys.readouterr().err


@pytest.mark.slow
def test_profile_regression_fixture_on_the_run(golden_run, profile_regression):
    profile_regression.check(golden_run / "profiles" / "cylinder_1_fused.h5")


PLUGIN_TEST = """
import numpy as np
from fusion import AngularProfile, icosphere

def make(scale):
    rng = np.random.default_rng(7)
    d = rng.normal(size=(60, 3))
    d[:, 2] = np.abs(d[:, 2])
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    p = AngularProfile(icosphere(1), n=1, rc=0.5)
    p.observe(d, z=scale * rng.uniform(1.0, 2.0, 60), R=0.01)
    return p

def test_profile(profile_regression):
    profile_regression.check(make(SCALE))
"""


@pytest.mark.slow
def test_plugin_workflow(pytester):
    """First run writes the reference and fails; same profile passes; a 1 % bias fails with
    the worst nodes; --profile-update rewrites it and passes."""
    pytester.makepyfile(test_user=PLUGIN_TEST.replace("SCALE", "1.0"))
    args = ["-p", "sim.regression.pytest_plugin", "-q"]
    r = pytester.runpytest(*args)
    r.assert_outcomes(failed=1)
    ref = pytester.path / "test_user" / "test_profile.npz"
    assert ref.is_file()
    pytester.runpytest(*args).assert_outcomes(passed=1)
    pytester.makepyfile(test_user=PLUGIN_TEST.replace("SCALE", "1.01"))
    r = pytester.runpytest(*args)
    r.assert_outcomes(failed=1)
    r.stdout.fnmatch_lines(["*profile differs from its reference*", "*az deg*el deg*"])
    pytester.runpytest(*args, "--profile-update").assert_outcomes(passed=1)
    # the reference is now the biased profile: the original fails against it, unless a looser
    # tolerance is given on the command line
    pytester.makepyfile(test_user=PLUGIN_TEST.replace("SCALE", "1.0"))
    pytester.runpytest(*args).assert_outcomes(failed=1)
    pytester.runpytest(*args, "--profile-sigma", "100").assert_outcomes(passed=1)


def test_plugin_refuses_other_things(pytester):
    pytester.makepyfile(test_bad=textwrap.dedent("""
        def test_bad(profile_regression):
            profile_regression.check([1, 2, 3])
    """))
    r = pytester.runpytest("-p", "sim.regression.pytest_plugin", "-q")
    r.assert_outcomes(failed=1)
    r.stdout.fnmatch_lines(["*expected an AngularProfile*"])


RUN_TEST = """
import numpy as np
from pathlib import Path
from fusion import AngularProfile, ring
from fusion.io import save_profile

def test_run(profile_regression, tmp_path):
    for name, scale in (("cyl_fused", 1.0), ("sq_fused", SCALE)):
        p = AngularProfile(ring(8), n=1, rc=0.5)
        p.observe_nodes(np.arange(8), z=scale * np.linspace(1.0, 2.0, 8), R=0.01)
        save_profile(tmp_path / "run" / "profiles" / f"{name}.npz", p)  # no h5py in-process
    profile_regression.check_run(tmp_path / "run")
"""


@pytest.mark.slow
def test_plugin_check_run(pytester):
    """check_run: one reference per profile of a run directory; a changed one is named."""
    args = ["-p", "sim.regression.pytest_plugin", "-q"]
    pytester.makepyfile(test_user=RUN_TEST.replace("SCALE", "1.0"))
    r = pytester.runpytest(*args)
    r.assert_outcomes(failed=1)
    refs = sorted(p.name for p in (pytester.path / "test_user").iterdir())
    assert refs == ["test_run-cyl_fused.npz", "test_run-sq_fused.npz"]
    pytester.runpytest(*args).assert_outcomes(passed=1)
    pytester.makepyfile(test_user=RUN_TEST.replace("SCALE", "1.05"))
    r = pytester.runpytest(*args)
    r.assert_outcomes(failed=1)
    r.stdout.fnmatch_lines(["*sq_fused: profile differs from its reference*"])
    assert "cyl_fused: profile differs" not in r.stdout.str()
