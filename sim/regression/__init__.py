"""Regression checks on estimated angular profiles: ``compare``, golden references, a pytest plugin.

* :mod:`sim.regression.compare`: two profile files or two run directories, node by node, in
  units of the combined sigma, with information ratios and log det differences;
* :mod:`sim.regression.golden`: rerun scenarios and check or update their stored references;
* :mod:`sim.regression.pytest_plugin`: the ``profile_regression`` fixture.
"""

from sim.regression.compare import (
    ProfileComparison,
    RunComparison,
    Tolerance,
    compare_paths,
    compare_profiles,
    compare_runs,
)
from sim.regression.errors import CompareError, GoldenError

__all__ = [
    "CompareError",
    "GoldenError",
    "ProfileComparison",
    "RunComparison",
    "Tolerance",
    "compare_paths",
    "compare_profiles",
    "compare_runs",
]
