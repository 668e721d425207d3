"""The central reference collects the frames' observations and fuses them when first read."""

from pathlib import Path
from types import SimpleNamespace

import numpy as np

from sim.plan import plan_run
from sim.reference import CentralFusion
from sim.scenario import load_scenario

QUICK = Path(__file__).resolve().parents[2] / "scenarios" / "quick.toml"


def _frame(vehicle, obs):
    return SimpleNamespace(vehicle=vehicle, observations=SimpleNamespace(observations=obs))


def _obs(oid, d, z, r, fusable=True, px=100.0):
    return SimpleNamespace(object_id=oid, direction=d, area_m2=z, variance_m4=r, fusable=fusable,
                           pixel_area=px)


def test_batched_reference_equals_frame_by_frame_fusion():
    plan = plan_run(load_scenario(QUICK))
    oids = sorted(plan.profiled)
    vehicles = [v.name for v in plan.vehicles]
    rng = np.random.default_rng(4)
    ref = CentralFusion()
    ref.on_start(plan)
    fz = plan.fusion
    seq: dict = {}
    pixels: dict = {}
    for k in range(60):
        v = vehicles[k % len(vehicles)]
        obs = []
        for oid in oids:
            d = rng.normal(size=3)
            d[2] = abs(d[2])
            obs.append(_obs(oid, d / np.linalg.norm(d), float(rng.uniform(1, 3)),
                            float(rng.uniform(0.01, 0.1)), fusable=bool(k % 7),
                            px=float(rng.uniform(50, 5000))))
        ref.on_frame(_frame(v, obs))
        for o in obs:  # the reference's definition: every fusable observation, frame by frame
            if not o.fusable:
                continue
            pixels.setdefault((v, o.object_id), []).append(o.pixel_area)
            for key in (o.object_id, (v, o.object_id)):
                if key not in seq:
                    seq[key] = ref._template.copy()
                seq[key].observe(o.direction[None], np.array([o.area_m2]),
                                 np.array([o.variance_m4]), method=fz.observation)
        if k == 30:  # reading in the middle fuses what came so far; later frames still count
            assert set(ref.central) == set(oids)
    assert set(ref.central) | set(ref.own) == set(seq)
    for key, prof in seq.items():
        got = ref.central[key] if key in ref.central else ref.own[key]
        np.testing.assert_allclose(got.y, prof.y, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(got.data, prof.data, rtol=1e-12, atol=1e-12)
    # each source's median pixel area: of its fusable observations only
    assert ref.pixel_area == {k: float(np.median(v)) for k, v in pixels.items()}
