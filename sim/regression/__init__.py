"""Regression checks on estimated angular profiles: ``compare``, golden references, a pytest plugin.

* :mod:`sim.regression.compare`: two profile files or two run directories, node by node, in
  units of the combined sigma, with information ratios and log det differences;
* :mod:`sim.regression.golden`: rerun scenarios and check or update their stored references;
* :mod:`sim.regression.pytest_plugin`: the ``profile_regression`` fixture.

Nothing is imported here: the pytest plugin loads in every test session and must stay light.
"""
