"""Fixtures of the sensor tests."""

import pytest


@pytest.fixture(scope="module")
def ctx():
    """One off-screen OpenGL context (EGL) per test module, released after it; the module's
    tests are skipped where EGL is missing (:class:`sensors.errors.DependencyNotInstalled`
    says what to install)."""
    from sensors.errors import DependencyNotInstalled
    from sensors.render import create_context

    try:
        context = create_context()
    except DependencyNotInstalled as exc:  # pragma: no cover - machines without EGL
        pytest.skip(str(exc))
    yield context
    context.release()
