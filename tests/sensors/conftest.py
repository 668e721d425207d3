"""Fixtures shared by the sensor tests."""
from __future__ import annotations

from pathlib import Path

import pytest


@pytest.fixture(scope="module")
def paper(ctx):
    """The paper field (scenarios/paper_field.toml) and a scene of it on the module's context."""
    from sensors.render import Scene
    from sim.scenario import load_scenario
    from sim.world import build_field

    field, _ = build_field(load_scenario(Path(__file__).parents[2] / "scenarios"
                                         / "paper_field.toml"))
    scene = Scene(field.render_items(), ctx=ctx)
    yield field, scene
    scene.release()
