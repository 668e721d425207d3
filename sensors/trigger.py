"""Hardware trigger: a periodic pulse on the simulation clock that starts and timestamps frames.

The paper's camera is triggered from a parallel-port line driven by a Linux kernel module that
also timestamps each pulse. Modelled here:

* pulses at ``t_k = start_s + k / rate_hz`` (computed by multiplication, no drift);
* trigger mode 0: the exposure equals the camera's shutter setting; mode 1: the exposure equals
  the pulse width;
* the exposure starts ``latency_s`` after the pulse;
* the recorded timestamp is taken at the pulse: ``t_stamp = t_k + j``, with ``j`` Gaussian of
  standard deviation ``jitter_std_s`` truncated at 3 sigma (redrawn beyond), drawn from the
  passed Generator. ``6 * jitter_std_s`` must be below the period, so timestamps are strictly
  increasing;
* a pulse arriving while the camera is still busy (less than ``1 / max_frame_rate`` after the
  previous accepted exposure start, see :meth:`CameraSettings.max_frame_rate`) is dropped: it
  gets no frame and no sequence number, and is counted in :attr:`HardwareTrigger.stats`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from sensors.camera import SHUTTER_RANGE_S, CameraSettings
from sensors.errors import SensorValueError

__all__ = ["HardwareTrigger", "TriggerConfig", "TriggerEvent", "TriggerStats", "frame_exposure_s"]


@dataclass(frozen=True)
class TriggerConfig:
    """Trigger generator settings.

    Parameters
    ----------
    rate_hz : float
        Pulse rate, Hz (> 0).
    mode : int
        0: exposure = shutter; 1: exposure = pulse width.
    pulse_width_s : float
        Pulse width, seconds (in the shutter range, below the period).
    latency_s : float
        Trigger-to-exposure-start latency, seconds (>= 0).
    jitter_std_s : float
        Timestamp jitter standard deviation, seconds (>= 0, ``6 * jitter < period``).
    start_s : float
        Time of the first pulse on the simulation clock.
    """

    rate_hz: float = 15.0
    mode: int = 0
    pulse_width_s: float = 1.0e-3
    latency_s: float = 40.0e-6
    jitter_std_s: float = 20.0e-6
    start_s: float = 0.0

    def __post_init__(self) -> None:
        for key in ("rate_hz", "pulse_width_s", "latency_s", "jitter_std_s", "start_s"):
            v = getattr(self, key)
            if not isinstance(v, int | float) or not math.isfinite(v):
                raise SensorValueError(f"TriggerConfig.{key}={v!r}, expected a finite number")
        if self.rate_hz <= 0:
            raise SensorValueError(f"TriggerConfig.rate_hz={self.rate_hz!r}, expected > 0 Hz")
        if self.mode not in (0, 1):
            raise SensorValueError(f"TriggerConfig.mode={self.mode!r}, expected 0 or 1")
        period = 1.0 / self.rate_hz
        lo, hi = SHUTTER_RANGE_S
        if not lo <= self.pulse_width_s <= min(hi, period):
            raise SensorValueError(
                f"TriggerConfig.pulse_width_s={self.pulse_width_s!r}, expected {lo:g} .. "
                f"{min(hi, period):g} s (shutter range, at most the period {period:g} s)"
            )
        if self.latency_s < 0:
            raise SensorValueError(f"TriggerConfig.latency_s={self.latency_s!r}, expected >= 0")
        if self.jitter_std_s < 0 or 6.0 * self.jitter_std_s >= period:
            raise SensorValueError(
                f"TriggerConfig.jitter_std_s={self.jitter_std_s!r}, expected >= 0 and "
                f"< period / 6 = {period / 6:g} s (so timestamps stay monotonic)"
            )

    @property
    def period_s(self) -> float:
        """Pulse period, seconds."""
        return 1.0 / self.rate_hz


@dataclass(frozen=True)
class TriggerEvent:
    """One accepted pulse, i.e. one frame.

    Attributes
    ----------
    seq : int
        Frame sequence number (0, 1, 2, ... over delivered frames only).
    pulse_index : int
        Index ``k`` of the pulse (counts dropped pulses too).
    t_trigger : float
        True pulse time on the simulation clock, seconds.
    t_stamp : float
        Timestamp recorded at the pulse (with jitter): the frame's time.
    t_exposure_start : float
        ``t_trigger + latency``.
    exposure_s : float
        Exposure duration.
    """

    seq: int
    pulse_index: int
    t_trigger: float
    t_stamp: float
    t_exposure_start: float
    exposure_s: float

    @property
    def t_mid_exposure(self) -> float:
        """Middle of the exposure (when to sample the vehicle pose for rendering)."""
        return self.t_exposure_start + 0.5 * self.exposure_s


@dataclass
class TriggerStats:
    """Counts so far: pulses, frames delivered, pulses dropped (and which)."""

    n_pulses: int = 0
    n_frames: int = 0
    n_dropped: int = 0
    dropped_pulses: list[int] = field(default_factory=list)

    @property
    def drop_fraction(self) -> float:
        """Dropped / pulses (0 before any pulse)."""
        return self.n_dropped / self.n_pulses if self.n_pulses else 0.0


def frame_exposure_s(config: TriggerConfig, settings: CameraSettings) -> float:
    """Exposure of every frame of a trigger: the shutter in mode 0, the pulse width in mode 1."""
    return settings.shutter_s if config.mode == 0 else config.pulse_width_s


class HardwareTrigger:
    """Periodic trigger feeding one camera.

    Parameters
    ----------
    config : TriggerConfig
    settings : CameraSettings
        Shutter (mode 0) and sensor mode (frame-rate limit).
    rng : numpy.random.Generator
        Timestamp jitter source.

    Examples
    --------
    >>> trig = HardwareTrigger(TriggerConfig(rate_hz=10), CameraSettings(), rng)
    >>> events = trig.advance(1.0)   # pulses at t <= 1.0 s not yet emitted
    """

    def __init__(self, config: TriggerConfig, settings: CameraSettings,
                 rng: np.random.Generator) -> None:
        if not isinstance(rng, np.random.Generator):
            raise SensorValueError(f"rng={rng!r}, expected a numpy.random.Generator")
        self.config = config
        self.settings = settings
        self._rng = rng
        self._k = 0
        self._seq = 0
        self._busy_until = -math.inf
        self.stats = TriggerStats()

    @property
    def exposure_s(self) -> float:
        """Exposure of every frame (:func:`frame_exposure_s`)."""
        return frame_exposure_s(self.config, self.settings)

    @property
    def max_rate_hz(self) -> float:
        """Camera's maximum frame rate for this exposure and sensor mode."""
        return self.settings.max_frame_rate(self.exposure_s)

    def next_pulse_time(self) -> float:
        """Time of the next pulse not yet processed."""
        return self.config.start_s + self._k * self.config.period_s

    def _jitter(self) -> float:
        s = self.config.jitter_std_s
        if s == 0:
            return 0.0
        while True:
            j = float(self._rng.standard_normal())
            if abs(j) <= 3.0:
                return j * s

    def advance(self, t_until: float) -> list[TriggerEvent]:
        """Process all pulses with ``t_trigger <= t_until``; return the accepted ones, in order.

        Raises
        ------
        SensorValueError
            If ``t_until`` is not finite.
        """
        if not math.isfinite(t_until):
            raise SensorValueError(f"t_until={t_until!r}, expected a finite time")
        cfg = self.config
        min_period = 1.0 / self.max_rate_hz
        out = []
        while True:
            t = cfg.start_s + self._k * cfg.period_s
            if t > t_until:
                break
            k = self._k
            self._k += 1
            self.stats.n_pulses += 1
            t_exp = t + cfg.latency_s
            stamp = t + self._jitter()
            if t_exp < self._busy_until - 1e-9:
                self.stats.n_dropped += 1
                self.stats.dropped_pulses.append(k)
                continue
            self._busy_until = t_exp + min_period
            out.append(TriggerEvent(self._seq, k, t, stamp, t_exp, self.exposure_s))
            self._seq += 1
            self.stats.n_frames += 1
        return out
