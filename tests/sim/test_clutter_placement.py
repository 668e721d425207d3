"""Clutter placement: every seed of the shipped field places, the layout keeps its spacing,
and an impossible density is refused naming the key and the value (placement only, no run)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from sim.scenario import ScenarioValidationError, load_scenario, validate_scenario
from sim.world import placement
from sim.world.placement import build_field, clutter_layout

ROOT = Path(__file__).resolve().parents[2]
PAPER = load_scenario(ROOT / "scenarios" / "paper_field.toml")


def _check_layout(scenario, items) -> None:
    """Independent check of the constraints: footprint gaps and the keep-clear distance."""
    cl = scenario.world.clutter
    pos = scenario.object_positions()
    declared = [(pos[s.id][:2], s.footprint_radius) for s in scenario.world.objects]
    profiled = [pos[s.id][:2] for s in scenario.world.objects
                if s.kind in ("square", "cylinder", "vehicle")]
    want = {k: v for k, v in cl.counts.model_dump().items() if v}
    got: dict[str, int] = {}
    for i, it in enumerate(items):
        got[it.kind] = got.get(it.kind, 0) + 1
        x, y = it.xy
        lo_x, hi_x = cl.x_range or (-scenario.world.half_extent[0], scenario.world.half_extent[0])
        lo_y, hi_y = cl.y_range or (-scenario.world.half_extent[1], scenario.world.half_extent[1])
        assert lo_x <= x <= hi_x and lo_y <= y <= hi_y
        others = declared + [(o.xy, o.radius) for o in items[:i]]
        for c, r in others:
            assert math.dist(c, it.xy) >= cl.min_spacing + r + it.radius - 1e-9
        for c in profiled:
            assert math.dist(c, it.xy) >= cl.keep_clear - 1e-9
    assert got == want


def test_every_seed_of_the_paper_field_places_its_clutter():
    failed = []
    for seed in range(100):
        s = PAPER.replaced(seed=seed)
        try:
            items = clutter_layout(s)
        except ScenarioValidationError as exc:
            failed.append((seed, str(exc)))
            continue
        _check_layout(s, items)
    assert not failed
    # seed 27 was refused before the free-area fallback; it is placed and deterministic
    s = PAPER.replaced(seed=27)
    a, b = clutter_layout(s), clutter_layout(s)
    assert a == b
    _field, ids = build_field(s)
    assert sum(n.startswith("clutter_") for n in ids.objects) == 40


def test_a_crowded_field_is_placed_from_the_free_area(monkeypatch):
    # 30 tanks 34 m apart in a 200 m square: the random tries miss before the area is full
    data = {"name": "crowded", "world": {"size": [400.0, 400.0], "clutter": {
        "counts": {"tank": 30}, "x_range": [-100.0, 100.0], "y_range": [-100.0, 100.0],
        "min_spacing": 30.0, "keep_clear": 0.0, "size_jitter": 0.0}},
        "vehicles": [{"type": "uav", "id": "uav1"}]}
    calls = []
    spot = placement._FreeArea.spot

    def spy(self, *args):
        calls.append(p := spot(self, *args))
        return p

    monkeypatch.setattr(placement._FreeArea, "spot", spy)
    s = validate_scenario(data)
    items = clutter_layout(s)
    _check_layout(s, items)
    assert calls and all(p is not None for p in calls)  # the fallback placed some


def test_a_dead_end_layout_is_drawn_again_from_a_derived_seed(monkeypatch):
    # 31 tanks 34.5 m apart: the first layout leaves no room for the last ones, the second fits
    data = {"name": "crowded", "world": {"size": [400.0, 400.0], "clutter": {
        "counts": {"tank": 31}, "x_range": [-100.0, 100.0], "y_range": [-100.0, 100.0],
        "min_spacing": 30.5, "keep_clear": 0.0, "size_jitter": 0.0}},
        "vehicles": [{"type": "uav", "id": "uav1"}]}
    seeds = []
    place = placement.place_clutter

    def spy(scenario, rng, *args):
        seeds.append(rng.bit_generator.seed_seq.entropy)
        return place(scenario, rng, *args)

    monkeypatch.setattr(placement, "place_clutter", spy)
    s = validate_scenario(data)
    items = clutter_layout(s)
    _check_layout(s, items)
    assert seeds == [[0, 1], [0, 1, 1]]


def test_an_impossible_density_is_refused_naming_the_key_and_value():
    # 120 sheds 20 m apart cannot fit 200 m x 200 m by area alone: refused before any layout
    data = {"name": "dense", "world": {"size": [400.0, 400.0], "clutter": {
        "counts": {"tree": 3, "shed": 120}, "x_range": [-100.0, 100.0],
        "y_range": [-100.0, 100.0], "min_spacing": 20.0}},
        "vehicles": [{"type": "uav", "id": "uav1"}]}
    with pytest.raises(ScenarioValidationError) as err:
        build_field(validate_scenario(data))
    msg = str(err.value)
    assert "world.clutter.counts.shed = 120" in msg
    assert "more clutter than the area holds" in msg and "lower the count or spacing" in msg
    # 32 tanks 34 m apart fit by area but no layout holds them (random packing jams first)
    data["world"]["clutter"] = {"counts": {"tank": 32}, "x_range": [-100.0, 100.0],
                                "y_range": [-100.0, 100.0], "min_spacing": 30.0,
                                "keep_clear": 0.0, "size_jitter": 0.0}
    with pytest.raises(ScenarioValidationError) as err:
        build_field(validate_scenario(data))
    msg = str(err.value)
    assert "world.clutter.counts.tank = 32" in msg
    assert f"no free spot left in {placement.CLUTTER_RESTARTS + 1} layouts" in msg


def test_layout_uses_the_clutter_seed():
    a = clutter_layout(PAPER)
    b = clutter_layout(PAPER.replaced(world={**PAPER.world.model_dump(),
                                            "clutter": {**PAPER.world.clutter.model_dump(),
                                                        "seed_offset": 2}}))
    assert not np.allclose([i.xy for i in a], [i.xy for i in b])
