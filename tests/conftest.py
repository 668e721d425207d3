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


@pytest.fixture(scope="module")
def ctx():
    """One off-screen OpenGL context (EGL) per test module, released after it (the sensor
    tests' and the camera-chain tests'); the module's tests are skipped where EGL is missing
    (:class:`sensors.errors.DependencyNotInstalled` says what to install)."""
    from sensors.errors import DependencyNotInstalled
    from sensors.render import create_context

    try:
        context = create_context()
    except DependencyNotInstalled as exc:  # pragma: no cover - machines without EGL
        pytest.skip(str(exc))
    yield context
    context.release()


@pytest.fixture(scope="module")
def paper(ctx):
    """The paper field (``scenarios/paper_field.toml``) and a scene of it on the module's
    context, as ``(field, scene)`` (the sensor and camera-chain tests')."""
    from pathlib import Path

    from sensors.render import Scene
    from sim.scenario import load_scenario
    from sim.world import build_field

    field, _ = build_field(load_scenario(Path(__file__).parents[1] / "scenarios"
                                         / "paper_field.toml"))
    scene = Scene(field.render_items(), ctx=ctx)
    yield field, scene
    scene.release()
