"""The counter-based ISP noise is the same sensor model as the generator-drawn noise it replaced.

Before the windowed chain, :func:`sensors.isp.expose` drew the frame's 16-bit noise uniforms
from the camera's generator (``rng.bytes``, one pair of bytes per pixel in raster order) and
mapped them through the inverse-normal table; now each pixel's 16 bits are a SplitMix64 hash of
its counter under a per-frame key. A single observation moves as under a re-seed of the camera
noise (README, *The ISP's noise in windows*); what must not move is the distribution of the
observations. Here one rendered view of the paper field (seven known objects) is exposed many
times with each noise, through the chain's own exposure, segmentation and association, and per
object the distributions of ``z = (area - reference) / sigma`` (``reference`` the mean area under
the old noise, a constant per object and view like the true area, ``sigma`` the observation's
model sigma) are compared: two-sample Kolmogorov-Smirnov (p > 0.001), the means within 4.5
standard errors (about sigma / 18 here), the spreads within 20 %. The same checks accept a
re-seed of the old noise and reject a change of the model of the size the sigma / 10 rule is
about (a bias of sigma / 10, and 1.5 times the noise).
"""

import math

import numpy as np
import pytest
from scipy import stats

import sim.chain
from sensors.camera import CameraModel, CameraSettings, look_at
from sensors.isp import SensorResponse, _normal_table, mosaic
from sensors.trigger import HardwareTrigger, TriggerConfig
from sim.chain import CameraChain, Radiance

N = 240  # realisations per noise


def _old_expose(gain=1.0):
    """The exposure with the generator-drawn noise, as it was (an independent numpy version):
    the whole frame's uniforms from ``rng.bytes`` in raster order, ``gain`` scaling the noise
    (1: the model)."""

    def expose_patches(patches, windows, shape, settings, rng, exposure_s=None):
        resp = SensorResponse()
        t = settings.shutter_s if exposure_s is None else exposure_s
        h, w = shape
        u = np.frombuffer(rng.bytes(2 * h * w), np.uint16).reshape(h, w)
        n = _normal_table()[u]
        out = []
        for p, (x0, y0, x1, y1) in zip(patches, windows, strict=True):
            x = mosaic(p).astype(np.float32)
            e = x * np.float32(resp.signal_e_per_s * t / 255.0) + np.float32(resp.dark_e_per_s * t)
            noise = n[y0:y1, x0:x1] * np.float32(gain)
            e = e + np.sqrt(e + np.float32(resp.read_noise_e**2)) * noise
            e = np.minimum(e, np.float32(resp.full_well_e))
            v = e * np.float32(settings.gain_linear * 255.0 / resp.full_scale_e) + np.float32(0.5)
            out.append(np.clip(v, 0.0, 255.5).astype(np.uint8))
        return out

    return expose_patches


def _areas(chain, radiance, pose, events, monkeypatch, expose_windows=None):
    """Per object id: (areas (N,), sigmas (N,)) of its fusable observations."""
    if expose_windows is not None:
        monkeypatch.setattr(sim.chain, "expose_windows", expose_windows)
    out: dict[int, list] = {}
    for ev in events:
        fr = chain.develop(ev, pose, radiance, False)
        for o in fr.observations.observations:
            if o.fusable:
                out.setdefault(o.object_id, []).append((o.area_m2, math.sqrt(o.variance_m4)))
    monkeypatch.undo()
    return {k: (np.array(v)[:, 0], np.array(v)[:, 1]) for k, v in out.items()}


def _same_model(ref, other, shift=0.0):
    """Per object: does ``other`` (areas + shift * sigma) look drawn from the model of ``ref``?
    Returns {object: (KS p-value, mean difference / sigma, its standard error, spread ratio)}."""
    res = {}
    for oid, (a, s) in ref.items():
        b, sb = other[oid]
        b = b + shift * sb
        c = a.mean()
        za, zb = (a - c) / s, (b - c) / sb
        se = math.sqrt(za.var(ddof=1) / za.size + zb.var(ddof=1) / zb.size)
        res[oid] = (stats.ks_2samp(za, zb).pvalue, zb.mean() - za.mean(), se,
                    zb.std(ddof=1) / za.std(ddof=1))
    return res


def _accepts(r) -> bool:
    p, d, se, ratio = r
    return p > 1e-3 and abs(d) < 4.5 * se and 0.8 < ratio < 1.25


@pytest.mark.slow
def test_counter_based_noise_gives_the_old_noise_s_distribution_of_observations(paper,
                                                                                monkeypatch):
    field, scene = paper
    cam = CameraModel.xcd_x710cr()
    settings = CameraSettings()
    trig = HardwareTrigger(TriggerConfig(rate_hz=15.0), settings, np.random.default_rng(1))
    a = 2 * math.pi * 3 / 8  # bench_camera's view 3 (its --windows picture): seven objects
    pose = look_at(np.array([150.0 * math.cos(a), 150.0 * math.sin(a), 100.0]),
                   np.array([0.0, -5.0, 0.0]))

    def chain(seed):
        return CameraChain("bench", cam, settings, trig, scene, field.known_objects(),
                           np.random.default_rng(seed))

    c = chain(0)
    wins = c.windows(pose)
    radiance = Radiance(wins, patches=tuple(scene.render_windows(pose, cam, wins)))
    events = [trig.advance(1e-3)[0]] * N  # one trigger event: the view is the same
    new = _areas(chain(10), radiance, pose, events, monkeypatch)
    old = _areas(chain(11), radiance, pose, events, monkeypatch, _old_expose())
    assert len(old) >= 5 and old.keys() == new.keys()
    assert all(v[0].size == N for v in old.values()) and all(v[0].size == N for v in new.values())
    for oid, r in _same_model(old, new).items():
        assert _accepts(r), (oid, r)
    # single observations do move (a new noise realisation), like a re-seed of the old noise
    assert all(not np.array_equal(old[k][0], new[k][0]) for k in old)
    # what a re-seed of the old noise does passes the same checks
    reseeded = _areas(chain(13), radiance, pose, events, monkeypatch, _old_expose())
    for oid, r in _same_model(old, reseeded).items():
        assert _accepts(r), (oid, r)
    # the checks can fail: a bias of sigma / 10, or 1.5 times the noise, is rejected
    for oid, r in _same_model(old, old, shift=0.1).items():
        assert not _accepts(r), (oid, r)
    louder = _areas(chain(12), radiance, pose, events, monkeypatch, _old_expose(gain=1.5))
    assert sum(not _accepts(r) for r in _same_model(old, louder).values()) >= len(old) - 1
