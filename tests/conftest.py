"""Fixtures shared by the whole suite."""

import pytest


@pytest.fixture
def fusion_strict():
    """Strict mode of :mod:`fusion` for one test (after trimesh's ``tol.strict``).

    Every profile update (``observe``, ``fuse``, ``add_information`` ...) and every
    ``FusionNode.observe`` / ``receive`` inside the test is followed by a check of the profile
    invariants (pattern, finiteness, symmetry, non-negative diagonal, PSD where cheap); a
    broken invariant fails the test with :class:`fusion.strict.StrictModeError`. Yields the
    :class:`fusion.strict.StrictStats` counters.
    """
    from fusion.strict import strict_mode

    with strict_mode() as stats:
        yield stats
