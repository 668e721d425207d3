"""The camera chain's sensing modes: windows around the known objects versus whole frames.

The windowed chain renders, exposes and segments only windows, with pixels and noise draws
equal to the whole frame's, so the known objects' observations must agree with the full-frame
chain's: identical, and in any case within sigma / 10 (a larger move would be a change of the
sensor model). The full-frame mode must see what the windows do not.
"""

import math

import numpy as np
import pytest

from sensors.camera import CameraModel, CameraSettings, look_at
from sensors.trigger import HardwareTrigger, TriggerConfig
from sim.chain import CameraChain
from sim.errors import SimError
from sim.plan import plan_run
from sim.runner import NullObserver, Runner
from sim.scenario import load_scenario

from .test_runner import SCENARIOS


class _Frames(NullObserver):
    def __init__(self) -> None:
        self.frames = []

    def on_frame(self, frame) -> None:
        self.frames.append(frame)


def _run(name: str, sensing: str, duration: float):
    sc = load_scenario(next(p for p in SCENARIOS if p.stem == name))
    col = _Frames()
    r = Runner(plan_run(sc), [col], sensing=sensing)
    try:
        res = r.run(duration=duration)
    finally:
        r.close()
    return res, col.frames


def _compare(frames_a, frames_b):
    """(observations compared, identical, max |d area| / sigma, unassociated a, b)."""
    n = same = 0
    worst = 0.0
    un = [0, 0]
    assert len(frames_a) == len(frames_b)
    for fa, fb in zip(frames_a, frames_b, strict=True):
        assert (fa.vehicle, fa.event.seq) == (fb.vehicle, fb.event.seq)
        a = {o.object_id: o for o in fa.observations.observations}
        b = {o.object_id: o for o in fb.observations.observations}
        assert a.keys() == b.keys(), (fa.vehicle, fa.event.seq)
        assert fa.observations.expected_ids == fb.observations.expected_ids
        un[0] += len(fa.observations.unassociated)
        un[1] += len(fb.observations.unassociated)
        for oid, x in a.items():
            y = b[oid]
            n += 1
            flags = (x.fusable, x.occluded, x.cut_by_border, x.ambiguous)
            assert flags == (y.fusable, y.occluded, y.cut_by_border, y.ambiguous)
            same += (x.area_m2, x.variance_m4) == (y.area_m2, y.variance_m4)
            worst = max(worst, abs(x.area_m2 - y.area_m2) / math.sqrt(x.variance_m4))
    return n, same, worst, un


@pytest.mark.slow
@pytest.mark.parametrize("name,duration,n_min", [("quick", 4.0, 30), ("paper_field", 3.0, 10)])
def test_windowed_and_full_frame_runs_observe_the_known_objects_alike(name, duration, n_min):
    res_w, win = _run(name, "windows", duration)
    res_f, full = _run(name, "full_frame", duration)
    n, same, worst, (un_w, un_f) = _compare(win, full)
    assert n >= n_min
    assert worst < 0.1  # never a change of the sensor model
    assert same == n  # pixels and noise draws are the whole frame's: identical observations
    assert un_w <= un_f  # windows count only the blobs inside them
    assert res_w.observations == res_f.observations
    for k in res_f.fused:
        np.testing.assert_array_equal(res_w.fused[k].y, res_f.fused[k].y)


def _chain(field, scene, known_ids, **kw):
    cam = CameraModel.xcd_x710cr()
    settings = CameraSettings()
    trig = HardwareTrigger(TriggerConfig(rate_hz=10.0), settings, np.random.default_rng(1))
    known = [field.by_id(i).known_object() for i in known_ids]
    return CameraChain("uav1", cam, settings, trig, scene, known, np.random.default_rng(2), **kw)


def _frames(chain, n=5):
    events = chain.trigger.advance(n / 10.0 - 1e-6)
    out = []
    for k, ev in enumerate(events):
        a = 2 * math.pi * k / 16
        pose = look_at(np.array([120 * math.cos(a), 120 * math.sin(a), 90.0]),
                       np.array([10.0, 0.0, 0.5]))
        out.append(chain.process(ev, pose, keep_images=chain.keep_images))
    return out


def test_full_frame_mode_sees_the_blobs_outside_every_window(paper):
    field, scene = paper
    # the observer knows only the cylinder: the squares and the vehicle are "unexpected"
    full = _frames(_chain(field, scene, [10], sensing="full_frame"), 3)
    win = _frames(_chain(field, scene, [10], sensing="windows"), 3)
    for f, w in zip(full, win, strict=True):
        kinds_f = {b.kind for b in f.observations.unassociated}
        kinds_w = {b.kind for b in w.observations.unassociated}
        assert {"square", "vehicle"} <= kinds_f
        assert not {"square", "vehicle"} & kinds_w
        assert [o.area_m2 for o in f.observations.observations] == [
            o.area_m2 for o in w.observations.observations]


def test_kept_images_are_full_frames_and_do_not_change_the_observations(paper):
    field, scene = paper
    ids = [10, 11, 12, 13, 14, 15]  # cylinder, vehicle, squares
    kept = _frames(_chain(field, scene, ids, keep_images=True, frames_every=2,
                          image_every_s=100.0), 5)
    plain = _frames(_chain(field, scene, ids), 5)
    assert [f.rgb is not None for f in kept] == [True, False, True, False, True]
    assert all(f.rgb is None and f.raw is None for f in plain)
    assert kept[0].rgb.shape == (768, 1024, 3) and kept[0].raw.shape == (768, 1024)
    for a, b in zip(kept, plain, strict=True):
        assert [(o.object_id, o.area_m2, o.variance_m4) for o in a.observations.observations] == [
            (o.object_id, o.area_m2, o.variance_m4) for o in b.observations.observations]
    timed = _frames(_chain(field, scene, ids, keep_images=True, image_every_s=0.25), 5)
    assert sum(f.rgb is not None for f in timed) == 2  # t = 0 and 0.3 of 0, 0.1 .. 0.4


def test_bad_chain_settings_are_named():
    with pytest.raises(SimError, match="sensing='pixels'"):
        CameraChain("uav1", None, None, None, None, [], np.random.default_rng(0),
                    sensing="pixels")
    with pytest.raises(SimError, match="image_every_s"):
        CameraChain("uav1", None, None, None, None, [], np.random.default_rng(0),
                    image_every_s=0.0)
