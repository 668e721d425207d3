"""pytest plugin: the ``profile_regression`` fixture (registered through the ``pytest11`` entry
point of the angprof distribution).

::

    def test_my_estimator(profile_regression, tmp_path):
        profile = build_my_profile()                 # an AngularProfile
        profile_regression.check(profile)            # or a profile file, or (profile, estimate)
        profile_regression.check_run("runs/x")       # every profile of a run directory

The first run writes the reference (``tests/test_module/test_my_estimator.npz``, the
pytest-regressions data folder beside the test module) and fails, asking to commit it; later
runs compare with it as ``angprof compare`` does (mean difference in combined sigmas,
information ratio, log det) and fail beyond the tolerance with the worst nodes in the message.
``pytest --profile-update`` rewrites the references and passes. pytest-regressions gives the
storage and update workflow (its ``--force-regen`` also rewrites a differing reference, and
fails); the comparison is :mod:`sim.regression.compare`'s, which knows the sigmas.
"""

from __future__ import annotations

import os
import re
from pathlib import Path
from typing import Any

import pytest

#: The pytest option that rewrites references.
UPDATE_OPTION = "--profile-update"


def pytest_addoption(parser: pytest.Parser) -> None:
    """Add ``--profile-update``, ``--profile-sigma`` and ``--profile-rtol``."""
    from sim.regression.tolerance import Tolerance

    d = Tolerance()
    group = parser.getgroup("angprof", "angular-profile regression (angprof)")
    group.addoption(UPDATE_OPTION, action="store_true", default=False,
                    help="rewrite the reference profiles of profile_regression and pass")
    group.addoption("--profile-sigma", type=float, default=d.sigma,
                    help=f"default mean tolerance in combined sigmas ({d.sigma:g})")
    group.addoption("--profile-rtol", type=float, default=d.rtol,
                    help=f"default relative information tolerance ({d.rtol:g})")


class ProfileRegression:
    """Compare profiles with stored references (the ``profile_regression`` fixture).

    Parameters
    ----------
    datadir, original_datadir, request
        The pytest-regressions / pytest-datadir fixtures and the test's request.
    """

    def __init__(self, datadir: Any, original_datadir: Path, request: Any) -> None:
        from sim.regression.tolerance import Tolerance

        self.datadir = datadir
        self.original_datadir = original_datadir
        self.request = request
        cfg = request.config
        self.update = bool(cfg.getoption("profile_update"))
        self.tolerance = Tolerance(sigma=cfg.getoption("profile_sigma"),
                                   rtol=cfg.getoption("profile_rtol"))

    def _as_pair(self, source: Any):
        from fusion import AngularProfile
        from fusion.io import load_profile

        if isinstance(source, AngularProfile):
            return source, source.estimate()
        if isinstance(source, tuple):
            profile, est = source
            return profile, est if est is not None else profile.estimate()
        if isinstance(source, str | os.PathLike):
            profile, est = load_profile(source)
            return profile, est if est is not None else profile.estimate()
        raise TypeError("profile_regression.check: expected an AngularProfile, a (profile, "
                        f"estimate) tuple or a profile file; got {type(source).__name__}")

    def check(self, source: Any, basename: str | None = None, *, sigma: float | None = None,
              rtol: float | None = None) -> None:
        """Compare one profile with its reference ``BASENAME.npz`` (default: the test's name).

        Parameters
        ----------
        source : AngularProfile, (AngularProfile, Estimate or None) or path-like
        basename : str, optional
        sigma, rtol : float, optional
            Tolerances for this check (default: ``--profile-sigma`` / ``--profile-rtol``).
        """
        from pytest_regressions.common import perform_regression_check, resolve_check_paths

        from fusion.io import save_profile
        from sim.regression.compare import Tolerance, compare_profiles

        __tracebackhide__ = True
        profile, estimate = self._as_pair(source)
        tol = Tolerance(sigma=self.tolerance.sigma if sigma is None else sigma,
                        rtol=self.tolerance.rtol if rtol is None else rtol)

        def dump(path: Path) -> None:
            save_profile(path, profile, estimate)

        def compare(obtained: Path, expected: Path) -> None:
            __tracebackhide__ = True
            result = compare_profiles(obtained, expected, tol)
            if not result.passed:
                raise AssertionError("profile differs from its reference:\n" + result.report())

        if self.update:
            paths = resolve_check_paths(self.datadir, self.original_datadir, self.request,
                                        ".npz", basename)
            paths.source.parent.mkdir(parents=True, exist_ok=True)
            dump(paths.source)
            return
        perform_regression_check(datadir=self.datadir, original_datadir=self.original_datadir,
                                 request=self.request, check_fn=compare, dump_fn=dump,
                                 extension=".npz", basename=basename)

    def check_run(self, run_dir: str | os.PathLike, basename: str | None = None,
                  **tolerance: float) -> None:
        """Check every profile of a run directory: references ``BASENAME-STEM.npz``."""
        from sim.regression.compare import profile_files

        __tracebackhide__ = True
        base = basename or re.sub(r"[\W]", "_", self.request.node.name)
        failures = []
        for stem, path in profile_files(run_dir).items():
            try:
                self.check(path, f"{base}-{stem}", **tolerance)
            except (AssertionError, pytest.fail.Exception) as exc:
                failures.append(f"{stem}: {exc}")
        if failures:
            raise AssertionError("\n".join(failures))


@pytest.fixture
def profile_regression(lazy_datadir: Any, original_datadir: Path,
                       request: pytest.FixtureRequest) -> ProfileRegression:
    """Compare angular profiles with stored references (``--profile-update`` rewrites them)."""
    return ProfileRegression(lazy_datadir, original_datadir, request)
