"""Every fusion test runs in strict mode (see ``fusion_strict`` in ``tests/conftest.py``)."""

import pytest


@pytest.fixture(autouse=True)
def _strict(fusion_strict):
    return fusion_strict
