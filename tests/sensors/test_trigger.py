"""Hardware trigger: periodic pulses, modes, jitter, latency, sequence numbers, drops."""

import numpy as np
import pytest

from sensors.camera import CameraSettings
from sensors.errors import SensorValueError
from sensors.trigger import HardwareTrigger, TriggerConfig


def _run(cfg, settings=None, t_end=20.0, seed=0, step=0.37):
    trig = HardwareTrigger(cfg, settings or CameraSettings(), np.random.default_rng(seed))
    events = []
    t = 0.0
    while t < t_end:  # advance in uneven steps, as a runner would
        t = min(t_end, t + step)
        events += trig.advance(t)
    return trig, events


def test_periodic_monotonic_and_jitter_statistics():
    cfg = TriggerConfig(rate_hz=25.0, jitter_std_s=200e-6, latency_s=50e-6)
    trig, ev = _run(cfg, t_end=100.0)
    t_trig = np.array([e.t_trigger for e in ev])
    stamps = np.array([e.t_stamp for e in ev])
    assert len(ev) == 2501  # pulses at 0, 0.04, ..., 100.0 inclusive
    np.testing.assert_allclose(t_trig, np.arange(2501) / 25.0, atol=1e-12)
    assert np.all(np.diff(stamps) > 0)
    j = stamps - t_trig
    # truncated (3 sigma) normal: std = 0.9866 sigma; tolerance ~ 5 standard errors
    assert abs(j.mean()) < 5 * 200e-6 / np.sqrt(len(j))
    assert j.std() == pytest.approx(0.9866 * 200e-6, rel=0.08)
    assert np.max(np.abs(j)) <= 3 * 200e-6 + 1e-15
    assert [e.seq for e in ev] == list(range(len(ev)))
    np.testing.assert_allclose([e.t_exposure_start - e.t_trigger for e in ev], 50e-6, atol=1e-12)
    assert trig.stats.n_dropped == 0 and trig.stats.n_frames == len(ev)


def test_same_seed_same_stamps_and_zero_jitter():
    _, a = _run(TriggerConfig(rate_hz=10, jitter_std_s=1e-4), seed=5)
    _, b = _run(TriggerConfig(rate_hz=10, jitter_std_s=1e-4), seed=5)
    assert [e.t_stamp for e in a] == [e.t_stamp for e in b]
    _, c = _run(TriggerConfig(rate_hz=10, jitter_std_s=0.0))
    assert all(e.t_stamp == e.t_trigger for e in c)


def test_modes_set_exposure():
    s = CameraSettings(shutter_s=2e-3)
    _, ev0 = _run(TriggerConfig(mode=0, pulse_width_s=5e-3), s, t_end=1)
    _, ev1 = _run(TriggerConfig(mode=1, pulse_width_s=5e-3), s, t_end=1)
    assert {e.exposure_s for e in ev0} == {2e-3}
    assert {e.exposure_s for e in ev1} == {5e-3}
    assert ev1[0].t_mid_exposure == pytest.approx(ev1[0].t_exposure_start + 2.5e-3)


def test_at_rate_limit_no_drops_over_it_drops_counted():
    trig, ev = _run(TriggerConfig(rate_hz=30.0), t_end=10.0)
    assert trig.stats.n_dropped == 0 and len(ev) == 301
    # 40 Hz into a 30 fps camera: every second pulse is refused (25 ms < 33.3 ms)
    trig, ev = _run(TriggerConfig(rate_hz=40.0), t_end=10.0)
    st = trig.stats
    assert st.n_pulses == 401
    assert st.n_frames == len(ev) == 201
    assert st.n_dropped == 200 and st.dropped_pulses[:3] == [1, 3, 5]
    assert np.all(np.diff([e.t_trigger for e in ev]) >= 1 / 30)
    assert [e.seq for e in ev] == list(range(201))
    # a long shutter lowers the limit: 10 Hz with a 150 ms exposure -> 1 frame per 2 pulses
    trig, ev = _run(TriggerConfig(rate_hz=10.0), CameraSettings(shutter_s=0.15), t_end=10.0)
    assert trig.stats.n_dropped == 50 and trig.stats.drop_fraction == pytest.approx(50 / 101)
    # faster mode lifts the limit
    trig, _ = _run(TriggerConfig(rate_hz=50.0), CameraSettings(mode="binning2x2"), t_end=2.0)
    assert trig.stats.n_dropped == 0


@pytest.mark.parametrize(
    ("kw", "match"),
    [({"rate_hz": 0.0}, "rate_hz"), ({"mode": 2}, "mode"), ({"pulse_width_s": 1e-6}, "pulse"),
     ({"rate_hz": 100.0, "pulse_width_s": 0.02}, "pulse"), ({"latency_s": -1e-3}, "latency"),
     ({"rate_hz": 30.0, "jitter_std_s": 6e-3}, "jitter"), ({"rate_hz": float("inf")}, "rate")],
)
def test_bad_trigger_configs(kw, match):
    with pytest.raises(SensorValueError, match=match):
        TriggerConfig(**kw)


def test_bad_rng_and_time():
    with pytest.raises(SensorValueError, match="Generator"):
        HardwareTrigger(TriggerConfig(), CameraSettings(), rng=0)
    trig = HardwareTrigger(TriggerConfig(), CameraSettings(), np.random.default_rng(0))
    with pytest.raises(SensorValueError, match="t_until"):
        trig.advance(float("nan"))
